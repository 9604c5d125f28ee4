"""``replay:SESSION`` device: re-streams a recorded session's depth and colour frames.

Frames come back with their original device frame indices and device
timestamps, paced at the original timing (host receive times of the
recording). Only the trial topics are replayed (not the background clip).

Options after ``?`` (``replay:S1_M02_T1?speed=fast&virtual=1``):
  speed=real|fast|<factor>   pacing (default real = original timing)
  virtual=1                  virtual clock: each frame carries its original host
                             receive time and nothing is paced, so re-recording a
                             session is deterministic (same input → same bytes)
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from capture import topics
from capture.devices import register_device
from capture.devices.base import DeviceError, DeviceFrame, DeviceInfo, DeviceNotFoundError, DeviceStopped
from capture.errors import CaptureError

if TYPE_CHECKING:
    from capture.records import Message
    from capture.sessionreader import SessionReader


def _floats(s: str) -> tuple[float, ...]:
    return tuple(float(v) for v in s.split())


class ReplayDevice:
    def __init__(self, rest: str, **_ignored) -> None:
        path, _, query = rest.partition("?")
        if not path:
            raise DeviceError("replay device needs a session: replay:SESSION_DIR or replay:FILE.mcap")
        self.path = Path(path)
        opts: dict[str, str] = {}
        for p in query.split("&"):
            if p:
                key, eq, value = p.partition("=")
                opts[key] = value if eq else "1"
        bad = set(opts) - {"speed", "virtual"}
        if bad:
            raise DeviceError(f"replay device: unknown option(s) {sorted(bad)}; use speed=, virtual=")
        sp = opts.get("speed", "real")
        try:
            self.speed = {"real": 1.0, "fast": 0.0}[sp] if sp in ("real", "fast") else float(sp)
        except ValueError:
            raise DeviceError(f"replay device: speed={sp!r}: use real, fast or a factor like 2") from None
        self.virtual_clock = opts.get("virtual", "0") not in ("0", "false", "")
        self._reader: SessionReader | None = None
        self._it: Iterator[Message] | None = None
        self._pending: Message | None = None
        self._t0_wall = 0.0
        self._t0_log: int | None = None
        self._dev_ts: dict[tuple[str, int], int] = {}

    def open(self) -> DeviceInfo:
        from capture.sessionreader import SessionReader

        try:
            self._reader = r = SessionReader(self.path)
        except CaptureError as exc:
            raise DeviceNotFoundError(f"replay: {exc}") from None
        have = r.topics
        if not any(have.get(t) and have[t].count for t in (topics.DEPTH, topics.COLOR)):
            raise DeviceError(f"replay: session {r.path} holds no depth or colour frames to replay")
        for s in r.frame_stamps():
            self._dev_ts[(s.stream, s.frame_index & 0xFFFFFFFF)] = s.device_timestamp_us
        md = r.metadata.get("device", {})
        K = D = None
        if md.get("K"):
            k = _floats(md["K"])
            K = (k[0:3], k[3:6], k[6:9])
        if md.get("D"):
            D = _floats(md["D"])
        return DeviceInfo(
            uri=f"replay:{r.path}",
            vendor=md.get("vendor", ""),
            name=f"replay of {md.get('name', 'session')}",
            serial=md.get("serial", ""),
            width=int(md.get("width", 640)),
            height=int(md.get("height", 480)),
            fps=float(md.get("fps", 30.0)),
            K=K,
            D=D,
            notes=(("replay_of", str(r.path)), ("replay_source_device", md.get("spec", ""))),
        )

    def start(self) -> None:
        self._it = self._frames()
        self._t0_wall = time.monotonic()

    def _frames(self) -> Iterator[Message]:
        if self._reader is None:
            raise DeviceError(f"replay of {self.path}: started before it was opened")
        yield from self._reader.iter_messages([topics.DEPTH, topics.COLOR])

    def read(self, timeout_s: float) -> list[DeviceFrame]:
        from capture.images import image_array

        if self._pending is None:
            if self._it is None:
                raise DeviceError(f"replay of {self.path}: read before it was started")
            self._pending = next(self._it, None)
            if self._pending is None:
                raise DeviceStopped(f"replay of {self.path}: end of session", expected=True)
        m = self._pending
        if self._t0_log is None:
            self._t0_log = m.log_time_ns
        if not self.virtual_clock and self.speed > 0:
            due = self._t0_wall + (m.log_time_ns - self._t0_log) / 1e9 / self.speed
            wait = due - time.monotonic()
            if wait > timeout_s:
                time.sleep(timeout_s)
                return []
            if wait > 0:
                time.sleep(wait)
        self._pending = None
        stream = topics.TOPIC_STREAMS[m.topic]
        ts = self._dev_ts.get((stream, m.sequence))
        if ts is None:  # a session without frame stamps: fall back to the header stamp
            ts = (m.publish_time_ns - self._t0_log) // 1000
        return [
            DeviceFrame(
                stream, int(m.sequence), int(ts), image_array(m.msg), int(m.log_time_ns) if self.virtual_clock else None
            )
        ]

    def begin_trial(self) -> str | None:
        return None

    def stop(self) -> None:
        pass

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None


register_device("replay", lambda rest, **opts: ReplayDevice(rest, **opts))
