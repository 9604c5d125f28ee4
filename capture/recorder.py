"""The multithreaded recorder: grab thread → bounded buffer → writer thread.

The thesis recorder (§6.4.1) kept every depth map in RAM and saved them from a
second thread, which capped a trial at ~1.5 min and lost everything on a crash.
Here memory is bounded and the file grows as it records:

* one **grab thread** per device reads frames, stamps each with the host
  receive time (MCAP ``log_time``) and the device timestamp mapped to host time
  (:mod:`capture.clockmap`, header stamp), checks the device frame index for
  gaps, and queues the frame in a bounded :class:`capture.framebuffer.FrameBuffer`;
* one **writer thread** serialises (ROS 2 CDR), compresses and writes through
  :class:`capture.sessionwriter.SessionWriter` (fsync at chunk boundaries);
* a **link thread** polls a real MOCAP link (serial sync box) and queues its
  sync events; a virtual-clock link is polled from the grab thread instead;
* every frame lost or late goes into the drop ledger (:mod:`capture.ledger`).

Backpressure (buffer full): ``block`` (default) makes the grab thread wait —
the frame is written late and counted; the device's own queue may then skip
frames, which show up as device index gaps — or ``drop-oldest`` discards the
oldest queued frames, each logged as dropped.

Virtual-clock devices (the virtual lab, ``replay:...,virtual=1``) carry the host
time in each frame; then nothing written comes from the wall clock, the link is
polled right after each frame, and no 'late' marks are made (a virtual device
loses nothing by waiting), so the file depends only on the data.
"""

from __future__ import annotations

import signal
import socket
import threading
import time
from array import array
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from capture import topics
from capture.clockmap import ClockMap
from capture.devices.base import DeviceInfo, DeviceStopped
from capture.errors import CaptureError
from capture.framebuffer import FrameBuffer
from capture.ledger import DropLedger
from capture.pairing import pair_stats
from capture.records import DropRecord, SessionEvent, SyncEvent

if TYPE_CHECKING:
    from capture.sessionwriter import SessionWriter

ENCODING = {"depth": "16UC1", "color": "rgb8"}
STOP_REASONS = (
    "duration",
    "interrupted",
    "device_end",
    "device_stopped",
    "device_stalled",
    "disk_full",
    "write_error",
    "grab_error",
)


class RecordingIncomplete(CaptureError):
    """The recording stopped before its end (device fault): the file is closed and readable."""


@dataclass(frozen=True)
class RecordOptions:
    """How to record.

    seconds: trial length (None = until Ctrl-C/SIGTERM or the device ends);
    background_s: empty-scene clip recorded first to the background topics;
    buffer_mb: bounded buffer size (image bytes); policy: 'block' | 'drop-oldest';
    stall_timeout_s: no frame for this long = the device stopped delivering.
    """

    seconds: float | None = None
    background_s: float = 0.0
    buffer_mb: float = 192.0
    policy: str = "block"
    compression: str = "zstd"
    chunk_size: int = 4 * 2**20
    fsync: bool = True
    stall_timeout_s: float = 2.0
    status: bool = True
    session: tuple[tuple[str, str], ...] = ()

    def validate(self) -> None:
        if self.seconds is not None and self.seconds <= 0:
            raise CaptureError(f"--seconds {self.seconds}: must be > 0")
        if self.background_s < 0:
            raise CaptureError(f"--background {self.background_s}: must be >= 0")
        if self.buffer_mb <= 0:
            raise CaptureError(f"--buffer-mb {self.buffer_mb}: must be > 0")
        if self.policy not in ("block", "drop-oldest"):
            raise CaptureError(f"--policy {self.policy!r}: use block or drop-oldest")
        from capture.compression import parse_compression

        try:
            parse_compression(self.compression)
        except CaptureError as exc:
            raise CaptureError(f"--compression: {exc}") from None


@dataclass(frozen=True)
class RecordResult:
    """What a recording produced (also written as the ``recording`` metadata record)."""

    path: str
    stop_reason: str
    stop_text: str
    frames_written: dict[str, int]
    ledger: dict[str, dict[str, int]]
    pairing: dict[str, float]
    sync_events: int
    bytes_written: int
    duration_s: float
    peak_buffer_mb: float
    grab_blocked_s: float
    wall_s: float
    mocap_lost: str = ""  # text of the 'lost' sync event if the MOCAP link vanished

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RecordResult:
        return cls(**d)

    @property
    def dropped(self) -> int:
        return sum(
            v.get("n_buffer_full", 0) + v.get("n_device_gap", 0) + v.get("n_write_failed", 0)
            for v in self.ledger.values()
        )

    @property
    def late(self) -> int:
        return sum(v.get("n_late", 0) for v in self.ledger.values())


@dataclass
class _Frame:
    topic: str
    stream: str  # ledger / frame-stamp stream name ('depth', 'background_color', ...)
    index: int
    device_ts_us: int
    host_ns: int
    stamp_ns: int
    image: Any


@dataclass
class _Counters:
    delivered: dict[str, int] = field(default_factory=dict)
    written: dict[str, int] = field(default_factory=dict)
    dropped: int = 0
    late: int = 0
    sync: int = 0


def _iso(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=timezone.utc).isoformat(timespec="microseconds")


class Recorder:
    """Record one session file from ``device`` (built, not yet opened) and an optional MOCAP link."""

    def __init__(
        self,
        device,
        out_file: str | Path,
        *,
        link=None,
        options: RecordOptions = RecordOptions(),
        device_spec: str = "",
        mocap_spec: str = "none",
        tap=None,
    ) -> None:
        options.validate()
        # tap(stream, image): called by the grab thread with every trial and background frame; it must
        # return at once (capture.preview.Preview.offer stores a reference). If it raises it is dropped.
        self.tap = tap
        self.device = device
        self.out_file = Path(out_file)
        self.link = link
        self.opts = options
        self.device_spec = device_spec
        self.mocap_spec = mocap_spec
        self.virtual = bool(getattr(device, "virtual_clock", False))
        self.stop_event = threading.Event()
        self.buffer = FrameBuffer(int(options.buffer_mb * 2**20), options.policy)
        self.ledger = DropLedger()
        self._lk = threading.Lock()  # the ledger is shared by the grab and writer threads
        self.clock = ClockMap()
        self.c = _Counters()
        self.phase = "starting"
        self.stop_reason = ""
        self.stop_text = ""
        self._fault: BaseException | None = None
        self._writer: SessionWriter | None = None
        self._camera_info_written = False  # reset by each recording
        self._info: DeviceInfo | None = None
        self._last_host: int | None = None
        self._first_host: int | None = None
        self._pending_events: list[tuple[str, str, str]] = []
        self._stamps: dict[str, array] = {"depth": array("q"), "color": array("q")}
        self._prev_index: dict[str, int] = {}
        self._t_wall0 = 0.0
        self._link_thread: threading.Thread | None = None
        self._link_info: dict[str, str] = {}
        self.mocap_lost = ""
        self.threads: dict[str, threading.Thread] = {}  # name -> thread, for benchmarks (CPU per thread)

    # ------------------------------------------------------------------ helpers
    def _now(self) -> int | None:
        """Host time for an event: wall clock, or (virtual clock) the last frame's time."""
        return self._last_host if self.virtual else time.time_ns()

    def _event(self, level: str, code: str, text: str) -> None:
        t = self._now()
        if t is None:
            self._pending_events.append((level, code, text))
        else:
            self.buffer.put_control("event", SessionEvent(t, level, code, text))

    def _sync(self, ev: SyncEvent) -> None:
        self.buffer.put_control("sync", ev)
        self.c.sync += 1
        if ev.kind == "lost" and not self.mocap_lost:
            self.mocap_lost = ev.text or "link lost"
            self.buffer.put_control(
                "event",
                SessionEvent(
                    ev.host_time_ns,
                    "warning",
                    "mocap_lost",
                    f"MOCAP link lost ({ev.text}); the Kinect recording continues without sync events",
                ),
            )

    def _drops(self, recs: list[DropRecord]) -> None:
        for r in recs:
            self.buffer.put_control("drop", r)

    def _stop(self, reason: str, text: str = "") -> None:
        if not self.stop_reason:
            self.stop_reason, self.stop_text = reason, text
        self.stop_event.set()

    @property
    def device_info(self):
        """The opened device's DeviceInfo (None before :meth:`run` opened it)."""
        return getattr(self, "_info", None)

    def sample(self) -> dict:
        """Counters for the status line."""
        w = self._writer
        return {
            "phase": self.phase,
            "elapsed_s": time.monotonic() - self._t_wall0 if self._t_wall0 else 0.0,
            "delivered": {
                "depth": self.c.delivered.get("depth", 0) + self.c.delivered.get("background_depth", 0),
                "color": self.c.delivered.get("color", 0) + self.c.delivered.get("background_color", 0),
            },
            "fill": self.buffer.fill,
            "fill_mb": self.buffer.fill_bytes / 2**20,
            "capacity_mb": self.buffer.capacity / 2**20,
            "dropped": self.c.dropped,
            "late": self.c.late,
            "mb_written": (w.bytes_written / 1e6) if w is not None else 0.0,
        }

    # ------------------------------------------------------------------ grab side
    def _begin_trial(self) -> None:
        msg = self.device.begin_trial()
        self.phase = "trial"
        self._event("info", "trial_start", msg or "trial started")
        if self.link is not None:
            self._sync(self.link.trigger())

    def _handle(self, f, host_ns: int) -> None:
        bg = self.phase == "background"
        stream = ("background_" if bg else "") + f.stream
        topic = topics.STREAM_TOPICS[stream]
        stamp = self.clock.update(f.device_timestamp_us, host_ns)
        with self._lk:
            gaps = self.ledger.delivered(stream, f.frame_index, host_ns, self._prev_index.get(f.stream))
        self.c.dropped += sum(g.count for g in gaps)  # frames the device skipped count as dropped
        self._drops(gaps)
        self._prev_index[f.stream] = f.frame_index
        self.c.delivered[stream] = self.c.delivered.get(stream, 0) + 1
        if not bg and f.stream in self._stamps:  # pairing on the device clock (shared by both streams)
            self._stamps[f.stream].append(int(f.device_timestamp_us) * 1000)
        item = _Frame(topic, stream, f.frame_index, f.device_timestamp_us, host_ns, stamp, f.image)
        if self.tap is not None:
            try:
                self.tap(f.stream, f.image)
            except Exception:
                self.tap = None  # a broken preview never stops the recording
        waited, dropped = self.buffer.put_frame(item, f.image.nbytes, self.stop_event)
        if waited and not self.virtual:
            self.c.late += 1
            with self._lk:
                self._drops(self.ledger.mark(stream, f.frame_index, "late", host_ns))
        for it in dropped:
            d = it.payload
            self.c.dropped += 1
            with self._lk:
                self._drops(self.ledger.mark(d.stream, d.index, "buffer_full", host_ns))

    def _grab(self) -> None:
        dev, o = self.device, self.opts
        bg_ns = int(o.background_s * 1e9)
        dur_ns = None if o.seconds is None else int(o.seconds * 1e9)
        trial_t0: int | None = None
        last_frame_wall = time.monotonic()
        try:
            if bg_ns > 0:
                self.phase = "background"
                self._event("info", "background_start", f"background clip of {o.background_s:g} s")
            else:
                self._begin_trial()
            while not self.stop_event.is_set():
                try:
                    frames = dev.read(0.1)
                except DeviceStopped as exc:
                    if exc.expected:
                        self._event("info", "device_end", str(exc))
                        self._stop("device_end", str(exc))
                    else:
                        self._event("error", "device_stopped", str(exc))
                        self._stop("device_stopped", str(exc))
                    break
                wall_ns = time.time_ns()
                if not frames:
                    if time.monotonic() - last_frame_wall > o.stall_timeout_s:
                        text = (
                            f"device '{self.device_spec}' delivered no frame for {o.stall_timeout_s:g} s"
                            f" (last frame at {self._last_host}); the session was closed"
                        )
                        self._event("error", "device_stalled", text)
                        self._stop("device_stalled", text)
                        break
                    continue
                last_frame_wall = time.monotonic()
                done = False
                for f in frames:
                    host = f.host_time_ns if self.virtual else wall_ns
                    if host is None:
                        raise CaptureError(f"virtual-clock device '{self.device_spec}' gave a frame without host time")
                    if self._first_host is None:
                        self._first_host = host
                        self._last_host = host
                        self.buffer.put_control("start", host)
                        for lv, code, text in self._pending_events:
                            self.buffer.put_control("event", SessionEvent(host, lv, code, text))
                        self._pending_events.clear()
                    if self.phase == "trial":
                        if trial_t0 is None:
                            trial_t0 = host
                        if dur_ns is not None and host >= trial_t0 + dur_ns:
                            done = True
                            break
                    self._last_host = host
                    self._handle(f, host)
                    if self.virtual and self.link is not None:
                        for ev in self.link.poll(until_host_ns=host):
                            self._sync(ev)
                if done:
                    self._stop("duration", f"{o.seconds:g} s recorded")
                    break
                if self._first_host is None or self._last_host is None:  # the frames above set both
                    raise CaptureError(f"device '{self.device_spec}': frames arrived but no host time was kept")
                if self.phase == "background" and self._last_host >= self._first_host + bg_ns:
                    self._begin_trial()
        except BaseException as exc:  # never leave the writer waiting
            self._fault = self._fault or exc
            self._stop("grab_error", f"{type(exc).__name__}: {exc}")
        finally:
            if not self.stop_reason:
                self._stop("interrupted", "stopped by the operator (Ctrl-C / SIGTERM)")

    # ------------------------------------------------------------------ link side
    def _link_loop(self) -> None:
        link = self.link
        lost = False
        while not self.stop_event.is_set():
            try:
                evs = link.poll()
            except Exception as exc:  # a link must not stop the recording
                evs = [SyncEvent("lost", time.time_ns(), -1, -1, f"MOCAP link failed: {exc}")]
                lost = True
            for ev in evs:
                self._sync(ev)
                lost = lost or ev.kind == "lost"
            if lost:
                return
        try:
            for ev in link.stop():
                self._sync(ev)
        except Exception as exc:
            self.buffer.put_control(
                "event", SessionEvent(time.time_ns(), "warning", "mocap_stop", f"MOCAP link stop failed: {exc}")
            )

    # ------------------------------------------------------------------ writer side
    def _write_item(self, w, it) -> None:
        k = it.kind
        if k == "frame":
            f: _Frame = it.payload
            if not self._camera_info_written and self._info is not None and self._info.K is not None:
                for t in (topics.COLOR_INFO, topics.DEPTH_INFO):  # depth is registered to colour
                    w.write_camera_info(
                        t,
                        K=self._info.K,
                        D=self._info.D or (0.0,) * 5,
                        width=self._info.width,
                        height=self._info.height,
                        stamp_ns=f.stamp_ns,
                        log_time_ns=f.host_ns,
                    )
                self._camera_info_written = True
            w.write_image(
                f.topic,
                f.image,
                encoding=ENCODING[f.stream.rsplit("_", 1)[-1]],
                stamp_ns=f.stamp_ns,
                log_time_ns=f.host_ns,
                sequence=f.index,
                frame_id=topics.COLOR_FRAME,
            )
            w.write_frame_stamp(
                stream=f.stream,
                frame_index=f.index,
                device_timestamp_us=f.device_ts_us,
                stamp_ns=f.stamp_ns,
                host_receive_ns=f.host_ns,
            )
            self.c.written[f.stream] = self.c.written.get(f.stream, 0) + 1
            with self._lk:
                self.ledger.written(f.stream)
        elif k == "sync":
            w.write_sync_event(it.payload)
        elif k == "drop":
            w.write_drop(it.payload)
        elif k == "event":
            w.write_event(it.payload)
        elif k == "metadata":
            name, data = it.payload
            w.add_metadata(name, data)
        elif k == "start":
            w.add_metadata("session", self._session_meta(it.payload))

    def _writer_loop(self, w) -> None:
        from capture.errors import DiskFullError

        try:
            while True:
                it = self.buffer.get(0.1)
                if it is None:
                    continue
                if it.kind == "end":
                    return
                self._write_item(w, it)
        except DiskFullError as exc:
            self._fault = exc
            self._stop("disk_full", str(exc))
        except BaseException as exc:
            self._fault = exc
            self._stop("write_error", f"{type(exc).__name__}: {exc}")
        # writing failed: count what was still queued as lost, then let the grab side finish
        self.buffer.close()
        while self._grab_thread.is_alive() or len(self.buffer):
            for it in self.buffer.drain():
                if it.kind == "frame":
                    self.c.dropped += 1
                    f = it.payload
                    with self._lk:
                        self.ledger.mark(f.stream, f.index, "write_failed", f.host_ns)
                elif it.kind == "end":
                    return
            time.sleep(0.02)

    # ------------------------------------------------------------------ metadata
    def _session_meta(self, first_host_ns: int) -> dict[str, str]:
        from capture.version import version

        info = self._info
        meta = dict(self.opts.session)
        meta.update(
            {
                "device": self.device_spec,
                "device_serial": info.serial if info else "",
                # the recording host (the Kinect's stamp latency belongs to the device on this host's USB/driver)
                "host": str(getattr(self.device, "host_id", "") or socket.gethostname()),
                "software_version": version(),
                "started_at": _iso(first_host_ns),
                "clock": "virtual (device host times)" if self.virtual else "host wall clock",
            }
        )
        return meta

    # ------------------------------------------------------------------ run
    def run(self, *, handle_signals: bool = True, status_stream=None) -> RecordResult:
        """Record until --seconds, the device's end, a fault, or SIGINT/SIGTERM; returns the result.

        Errors opening the device or the link are raised before any file is created.
        """
        from capture.sessionwriter import SessionWriter

        self._camera_info_written = False
        if self.out_file.exists():
            raise CaptureError(f"{self.out_file} already exists; kinlab never overwrites a recording")
        self._info = self.device.open()
        w = None
        try:
            if self.link is not None:
                self._link_info = self.link.open() or {}
            w = SessionWriter(  # image topics in chunks of their own: a reader skips the streams it does not want
                self.out_file,
                compression=self.opts.compression,
                chunk_size=self.opts.chunk_size,
                fsync=self.opts.fsync,
                split_images=True,
            )
            w.add_metadata("device", {"spec": self.device_spec, **self._info.metadata()})
            w.add_metadata("mocap", {"spec": self.mocap_spec, **self._link_info})
            w.add_metadata(
                "recorder",
                {
                    "buffer_mb": repr(self.opts.buffer_mb),
                    "policy": self.opts.policy,
                    "compression": self.opts.compression,
                    "chunk_size": str(self.opts.chunk_size),
                    "background_s": repr(self.opts.background_s),
                    "seconds": "" if self.opts.seconds is None else repr(self.opts.seconds),
                },
            )
        except BaseException:
            if w is not None:
                w.abandon()
            if self.link is not None:
                self.link.close()
            self.device.close()
            raise
        self._writer = w
        old_handlers = {}
        if handle_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                old_handlers[sig] = signal.signal(
                    sig, lambda *_: self._stop("interrupted", "stopped by the operator (Ctrl-C / SIGTERM)")
                )
        status = None
        self._t_wall0 = time.monotonic()
        try:
            self.device.start()
            self._grab_thread = threading.Thread(target=self._grab, name="kinlab-grab", daemon=True)
            writer_thread = threading.Thread(target=self._writer_loop, args=(w,), name="kinlab-writer", daemon=True)
            self.threads = {"grab": self._grab_thread, "writer": writer_thread}
            if self.link is not None and not self.virtual:
                self._link_thread = threading.Thread(target=self._link_loop, name="kinlab-mocap", daemon=True)
            if self.opts.status:
                from capture.statusline import StatusLine

                status = StatusLine(self.sample, status_stream)
                status.start()
            writer_thread.start()
            self._grab_thread.start()
            if self._link_thread is not None:
                self.threads["mocap"] = self._link_thread
                self._link_thread.start()
            while self._grab_thread.is_alive():
                self._grab_thread.join(0.1)
            if self._link_thread is not None:
                self._link_thread.join(5)
            elif self.link is not None:  # virtual link: its stop events, at the device clock
                for ev in self.link.stop():
                    self._sync(ev)
            result = self._finish()
            self.buffer.put_control("end", None)
            while writer_thread.is_alive():
                writer_thread.join(0.1)
        except BaseException:  # e.g. the device failed to start: leave a closed, readable file
            self._stop("grab_error", "recording aborted")
            self.buffer.close()
            self.buffer.put_control("end", None)
            wt = self.threads.get("writer")
            if wt is not None and wt.is_alive():
                wt.join(10)
            try:
                w.close()
            except CaptureError:
                w.abandon()
            raise
        finally:
            for sig, h in old_handlers.items():
                signal.signal(sig, h)
            if status is not None:
                status.emit(final=True)
                status.stop()
            try:
                self.device.stop()
            finally:
                self.device.close()
                if self.link is not None:
                    self.link.close()
        from capture.errors import DiskFullError

        if isinstance(self._fault, DiskFullError):
            w.abandon()
        else:
            try:
                w.close()
            except DiskFullError as exc:
                self._fault = exc
                self.stop_reason, self.stop_text = "disk_full", str(exc)
                w.abandon()
        result = RecordResult(
            **{
                **result.to_dict(),
                "stop_reason": self.stop_reason,
                "stop_text": self.stop_text,
                "bytes_written": self.out_file.stat().st_size,
                "frames_written": dict(self.c.written),
                "ledger": self.ledger.summary(),
                "mocap_lost": self.mocap_lost,
            }
        )
        return result

    def _finish(self) -> RecordResult:
        """Queue the closing records (ledger runs, pairing, summary metadata); returns the result so far."""
        with self._lk:
            self._drops(self.ledger.flush())
        period = 1e9 / (self._info.fps if self._info and self._info.fps > 0 else 30.0)
        pairing = pair_stats(self._stamps["depth"], self._stamps["color"], period)
        t_end = self._last_host
        duration = 0.0 if t_end is None or self._first_host is None else (t_end - self._first_host) / 1e9
        wall = time.monotonic() - self._t_wall0
        result = RecordResult(
            path=str(self.out_file),
            stop_reason=self.stop_reason,
            stop_text=self.stop_text,
            frames_written=dict(self.c.written),
            ledger=self.ledger.summary(),
            pairing=pairing,
            sync_events=self.c.sync,
            bytes_written=0,
            duration_s=duration,
            peak_buffer_mb=self.buffer.peak_bytes / 2**20,
            grab_blocked_s=0.0 if self.virtual else self.buffer.blocked_s,
            wall_s=0.0 if self.virtual else wall,
        )
        level = "info" if self.stop_reason in ("duration", "interrupted", "device_end") else "error"
        if t_end is not None:
            self.buffer.put_control(
                "event",
                SessionEvent(self._now() or t_end, level, "recording_stop", f"{self.stop_reason}: {self.stop_text}"),
            )
        meta = {
            "stop_reason": self.stop_reason,
            "stop_text": self.stop_text,
            "ended_at": "" if t_end is None else _iso(t_end),
            "duration_s": f"{duration:.6f}",
            "sync_events": str(self.c.sync),
            "pairing": " ".join(f"{k}={v}" for k, v in pairing.items()),
            "peak_buffer_mb": "" if self.virtual else f"{result.peak_buffer_mb:.1f}",
        }
        # ledger summary at the end of the grab side (the writer adds 'written' as it goes)
        for stream, row in self.ledger.summary().items():
            for k, v in row.items():
                if k not in ("written", "missing"):
                    meta[f"{stream}.{k}"] = str(v)
        self.buffer.put_control("metadata", ("recording", meta))
        return result
