"""The MOCAP system's clock and the sync box that reports it to the host (thesis §6.4.1, Temporal Synchronization).

Model (all times are *true* times; the host clock is the reference, in ns):

- The recorder triggers the MOCAP system at host time ``t_trig``. The MOCAP clock
  does not start at once: frame ``first_frame`` is exposed at
  ``t_start = t_trig + start_latency_ns``.
- The MOCAP clock runs ``(1 + drift_ppm·1e-6)`` times as fast as the host clock, so
  frame ``n`` is exposed at host time
  ``t_trig + start_latency_ns + (n - first_frame) / rate_hz · 1e9 / (1 + drift_ppm·1e-6)``.
  Its MOCAP-clock time (what the TRC/C3D ``Time`` column says) is ``(n - first_frame) / rate_hz``.
- The sync box has its own microsecond counter (``box_time_us``), a free-running crystal:
  ``box_us = box_offset_us + t_host_true_us · (1 + box_drift_ppm·1e-6)``.
  It timestamps the trigger it forwards and every ``report_every``-th frame pulse.
- The host receives each report after a one-sided latency
  ``receive_latency_min_ns + Exponential(receive_latency_mean_extra_ns)`` (serial/USB
  transfer and scheduling), never negative.

API
---
``MocapClock`` (frozen dataclass, the parameters above) with
``frame_host_ns(t_trig, frames)``, ``frame_mocap_s(frames)``, ``frames_between(t_trig, t0, t1)``.
``MocapClock.random(rng, rate_hz=200.0)`` draws a realistic clock (latency 20–80 ms,
drift ±10–60 ppm, box offset arbitrary).
``link_events(clock, t_trig, t0, t1, rng) -> list[LinkEvent]`` the sync-box reports whose
*host receive time* lies in ``[t0, t1)``, sorted by receive time; the trigger event is
included when it falls in the window.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from labsim.errors import LabsimError


@dataclass(frozen=True)
class LinkEvent:
    """One report of the sync box as the host receives it.

    Attributes
    ----------
    kind : 'trigger' or 'frame'.
    host_time_ns : host clock when the report arrived (true time + receive latency).
    mocap_frame : MOCAP frame number (0 for the trigger event).
    box_time_us : the sync box's own counter at the event (trigger edge or frame pulse).
    """

    kind: str
    host_time_ns: int
    mocap_frame: int
    box_time_us: int

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> LinkEvent:
        return cls(str(d["kind"]), int(d["host_time_ns"]), int(d["mocap_frame"]), int(d["box_time_us"]))


@dataclass(frozen=True)
class MocapClock:
    """Parameters of the MOCAP clock relative to the host clock (see module docstring)."""

    rate_hz: float = 200.0
    start_latency_ns: int = 45_000_000
    drift_ppm: float = 25.0
    first_frame: int = 1
    box_offset_us: int = 1_234_567_890
    box_drift_ppm: float = -8.0
    receive_latency_min_ns: int = 1_000_000
    receive_latency_mean_extra_ns: int = 1_500_000
    report_every: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise LabsimError(f"mocap clock: rate_hz must be > 0, got {self.rate_hz}")
        if self.start_latency_ns < 0:
            raise LabsimError(f"mocap clock: start_latency_ns must be >= 0, got {self.start_latency_ns}")
        if not (abs(self.drift_ppm) < 1000 and abs(self.box_drift_ppm) < 1000):
            raise LabsimError(
                f"mocap clock: drift must be within ±1000 ppm, got {self.drift_ppm}, {self.box_drift_ppm}"
            )
        if self.receive_latency_min_ns < 0 or self.receive_latency_mean_extra_ns < 0:
            raise LabsimError("mocap clock: receive latencies must be >= 0")
        if self.report_every < 1:
            raise LabsimError(f"mocap clock: report_every must be >= 1, got {self.report_every}")
        if self.first_frame < 1:
            raise LabsimError(f"mocap clock: first_frame must be >= 1, got {self.first_frame}")

    @classmethod
    def random(cls, rng: np.random.Generator, rate_hz: float = 200.0) -> MocapClock:
        """A realistic clock: start latency 20–80 ms, |drift| 10–60 ppm, arbitrary box offset."""
        sign = 1.0 if rng.random() < 0.5 else -1.0
        return cls(
            rate_hz=float(rate_hz),
            start_latency_ns=int(rng.uniform(20e6, 80e6)),
            drift_ppm=float(sign * rng.uniform(10.0, 60.0)),
            box_offset_us=int(rng.integers(0, 2**40)),
            box_drift_ppm=float(rng.uniform(-20.0, 20.0)),
            receive_latency_min_ns=int(rng.uniform(0.5e6, 2.0e6)),
            receive_latency_mean_extra_ns=int(rng.uniform(0.5e6, 2.5e6)),
            seed=int(rng.integers(0, 2**31)),
        )

    def frame_host_ns(self, t_trig_ns: int, frames: np.ndarray) -> np.ndarray:
        """(N,) true host times (ns, float64) at which MOCAP ``frames`` (N,) were exposed."""
        n = np.asarray(frames, dtype=np.float64) - self.first_frame
        return t_trig_ns + self.start_latency_ns + n / self.rate_hz * 1e9 / (1.0 + self.drift_ppm * 1e-6)

    def frame_mocap_s(self, frames: np.ndarray) -> np.ndarray:
        """(N,) MOCAP-clock times in seconds of ``frames`` (the vendor file's Time column)."""
        return (np.asarray(frames, dtype=np.float64) - self.first_frame) / self.rate_hz

    def frames_between(self, t_trig_ns: int, t0_ns: float, t1_ns: float) -> np.ndarray:
        """(N,) int frame numbers exposed at host times in ``[t0, t1)`` (empty before the start)."""
        scale = self.rate_hz * (1.0 + self.drift_ppm * 1e-6) / 1e9
        t_start = t_trig_ns + self.start_latency_ns
        a = max(0, math.ceil((t0_ns - t_start) * scale - 1e-9))
        b = math.ceil((t1_ns - t_start) * scale - 1e-9)
        if b <= a:
            return np.zeros(0, dtype=np.int64)
        return np.arange(a, b, dtype=np.int64) + self.first_frame

    def box_us(self, t_host_ns: np.ndarray) -> np.ndarray:
        """Sync-box counter (int64 µs) at true host times (ns)."""
        t = np.asarray(t_host_ns, dtype=np.float64)
        return (self.box_offset_us + np.floor(t * 1e-3 * (1.0 + self.box_drift_ppm * 1e-6))).astype(np.int64)


def _latency_ns(clock: MocapClock, key: np.ndarray) -> np.ndarray:
    """Deterministic per-event receive latency: a function of (clock.seed, event key) only,
    so that any window of events gives the same latency for the same event."""
    out = np.empty(len(key), dtype=np.float64)
    for i, k in enumerate(np.asarray(key, dtype=np.int64)):
        r = np.random.default_rng([clock.seed, int(k) + 1])
        out[i] = clock.receive_latency_min_ns + r.exponential(clock.receive_latency_mean_extra_ns)
    return out


def link_events(clock: MocapClock, t_trig_ns: int, t0_ns: int, t1_ns: int) -> list[LinkEvent]:
    """Sync-box reports received by the host in ``[t0_ns, t1_ns)``, sorted by host receive time.

    Deterministic: the same (clock, trigger) gives the same events for any split of
    the time axis into windows (each event's latency depends only on its identity).
    """
    if t1_ns < t0_ns:
        raise LabsimError(f"link events: window end {t1_ns} before start {t0_ns}")
    max_lat = clock.receive_latency_min_ns + 40 * clock.receive_latency_mean_extra_ns + 1
    frames = clock.frames_between(t_trig_ns, t0_ns - max_lat, t1_ns)
    frames = frames[(frames - clock.first_frame) % clock.report_every == 0]
    ev: list[LinkEvent] = []
    # trigger: reported by the box, then received after a latency (key 0 is the trigger)
    trig_rx = t_trig_ns + _latency_ns(clock, np.array([-1]))[0]
    if t0_ns <= trig_rx < t1_ns:
        ev.append(LinkEvent("trigger", int(round(trig_rx)), 0, int(clock.box_us(np.array([t_trig_ns]))[0])))
    if len(frames):
        t_true = clock.frame_host_ns(t_trig_ns, frames)
        rx = t_true + _latency_ns(clock, frames)
        box = clock.box_us(t_true)
        for f, r, b in zip(frames, rx, box):
            if t0_ns <= r < t1_ns:
                ev.append(LinkEvent("frame", int(round(r)), int(f), int(b)))
    ev.sort(key=lambda e: (e.host_time_ns, e.mocap_frame))
    return ev
