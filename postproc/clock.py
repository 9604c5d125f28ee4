"""MOCAP clock → host clock from the MOCAP link's sync events (thesis §6.4.1, Temporal Synchronization).

Model: MOCAP frame ``n`` (numbered as in the MOCAP file) has MOCAP time
``x = (n - first_frame) / rate`` s; it was exposed at host time

    h(n) = offset_ns + slope · x · 1e9,      slope = 1 / (1 + drift_ppm · 1e-6)

(the MOCAP clock runs ``1 + drift`` times as fast as the host's). The host logs each
reported frame after a one-sided latency (serial transfer, scheduling): every logged
``host_time_ns`` lies *above* the line. The fit is therefore the **lower envelope**,
solved as a linear programme (maximise the line under all points; scipy HiGHS), after a
robust pass that drops points far below a low quantile line (impossible negative
latencies: corrupted events). The link's minimum latency itself cannot be seen from the
events; it is left in ``offset_ns`` and removed by the depth-consistency refinement
(:mod:`postproc.refine`).

``first_frame_fit`` is the thesis' method beside it: the first frame the host retrieved
gives the offset, no drift.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import linprog

from postproc.errors import ClockFitError, SyncError

MAX_DRIFT_PPM = 1000.0


@dataclass(frozen=True)
class ClockFit:
    """MOCAP → host mapping. offset_ns: host time of MOCAP time 0 (frame ``first_frame``)."""

    method: str
    offset_ns: float
    drift_ppm: float
    rate_hz: float
    first_frame: int
    n_events: int
    n_outliers: int = 0
    latency_median_ms: float = float("nan")
    latency_p95_ms: float = float("nan")
    refinement_ns: float = 0.0
    refinement_sigma_ns: float = float("nan")

    @property
    def slope(self) -> float:
        return 1.0 / (1.0 + self.drift_ppm * 1e-6)

    def host_ns(self, frames: np.ndarray) -> np.ndarray:
        """(N,) host time (ns, float64) of MOCAP frames (N,), refinement included."""
        x = (np.asarray(frames, dtype=np.float64) - self.first_frame) / self.rate_hz
        return self.offset_ns + self.refinement_ns + self.slope * x * 1e9

    def mocap_frame(self, host_ns: np.ndarray) -> np.ndarray:
        """(N,) fractional MOCAP frame numbers at host times (N,) ns — the inverse of :meth:`host_ns`."""
        x = (np.asarray(host_ns, dtype=np.float64) - self.offset_ns - self.refinement_ns) / (self.slope * 1e9)
        return self.first_frame + x * self.rate_hz

    def to_dict(self) -> dict:
        d = asdict(self)
        d["slope"] = self.slope
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ClockFit:
        return cls(**{k: v for k, v in d.items() if k != "slope"})


def _events(sync_events: list, source: str) -> tuple[np.ndarray, np.ndarray]:
    fr = [(e.mocap_frame, e.host_time_ns) for e in sync_events if e.kind == "frame" and e.mocap_frame >= 0]
    if not fr:
        kinds = sorted({e.kind for e in sync_events})
        raise SyncError(
            f"{source}: no MOCAP frame sync events (topic /mocap/sync has "
            f"{len(sync_events)} events{', kinds ' + str(kinds) if kinds else ''}); the trial was "
            "recorded without the MOCAP link — re-record with the link connected"
        )
    a = np.array(fr, dtype=np.int64)
    return a[:, 0], a[:, 1]


def _lower_line(x: np.ndarray, y: np.ndarray, q: float | None = None) -> tuple[float, float]:
    """Line a + b x: lower envelope of (x, y) (q None), or the q-quantile regression line."""
    xm, ym = x.mean(), y.min()
    xc, yc = x - xm, y - ym
    n = x.size
    if q is None:
        # max  n a + b Σx   s.t.  a + b x_i <= y_i
        res = linprog(
            c=[-n, -xc.sum()],
            A_ub=np.column_stack([np.ones(n), xc]),
            b_ub=yc,
            bounds=[(None, None), (None, None)],
            method="highs",
        )
        if not res.success:
            raise ClockFitError(f"lower-envelope fit failed: {res.message}")
        a, b = res.x
    else:
        # quantile regression: min Σ q u+ + (1-q) u-  with y - a - b x = u+ - u-
        A_eq = np.hstack([np.ones((n, 1)), xc[:, None], np.eye(n), -np.eye(n)]) if n <= 400 else None
        if A_eq is None:
            sel = np.linspace(0, n - 1, 400).astype(int)
            return _lower_line(x[sel], y[sel], q)
        c = np.concatenate([[0, 0], np.full(n, q), np.full(n, 1 - q)])
        res = linprog(
            c=c, A_eq=A_eq, b_eq=yc, bounds=[(None, None), (None, None)] + [(0, None)] * (2 * n), method="highs"
        )
        if not res.success:
            raise ClockFitError(f"quantile fit failed: {res.message}")
        a, b = res.x[:2]
    return float(a + ym - b * xm), float(b)


def fit_clock(sync_events: list, rate_hz: float, first_frame: int, source: str = "capture") -> ClockFit:
    """Lower-envelope fit of host time vs MOCAP time over every frame event (see module docstring)."""
    frames, host = _events(sync_events, source)
    if frames.size < 3:
        raise SyncError(f"{source}: only {frames.size} MOCAP frame events; at least 3 are needed for a drift fit")
    x = (frames - first_frame) / rate_hz  # s
    h0 = int(host.min())
    y = (host - h0) * 1e-6  # ms
    xs = x * 1e3  # ms of MOCAP time
    a_q, b_q = _lower_line(xs, y, q=0.1)
    r_q = y - (a_q + b_q * xs)
    spread = max(float(np.median(np.abs(r_q - np.median(r_q)))), 0.05)
    inl = r_q > -20 * spread - 1.0
    n_out = int((~inl).sum())
    a, b = _lower_line(xs[inl], y[inl])
    resid = y - (a + b * xs)
    drift_ppm = (1.0 / b - 1.0) * 1e6
    fit = ClockFit(
        "lower-envelope",
        h0 + a * 1e6,
        drift_ppm,
        rate_hz,
        first_frame,
        int(frames.size),
        n_out,
        float(np.median(resid[inl])),
        float(np.percentile(resid[inl], 95)),
    )
    check_fit(fit, source)
    return fit


def first_frame_fit(sync_events: list, rate_hz: float, first_frame: int, source: str = "capture") -> ClockFit:
    """The thesis' alignment: the first retrieved MOCAP frame's host time and frame number, no drift."""
    frames, host = _events(sync_events, source)
    i = int(np.argmin(host))
    off = host[i] - (frames[i] - first_frame) / rate_hz * 1e9
    return ClockFit("first-frame", float(off), 0.0, rate_hz, first_frame, 1)


def check_fit(fit: ClockFit, source: str) -> None:
    """Refuse physically absurd fits (drift beyond ±1000 ppm, latencies beyond 1 s, too many outliers)."""
    if not np.isfinite(fit.drift_ppm) or abs(fit.drift_ppm) > MAX_DRIFT_PPM:
        raise ClockFitError(
            f"{source}: clock fit gives a drift of {fit.drift_ppm:.0f} ppm (limit ±{MAX_DRIFT_PPM:.0f}); "
            "the sync events' frame numbers do not match the MOCAP rate "
            f"({fit.rate_hz:g} Hz) — check that the MOCAP file belongs to this capture"
        )
    if fit.latency_p95_ms > 1000:
        raise ClockFitError(
            f"{source}: MOCAP link latencies above the fitted clock reach {fit.latency_p95_ms:.0f} ms "
            "(95th percentile); the events are not a clean clock — check the link"
        )
    if fit.n_outliers > 0.2 * fit.n_events:
        raise ClockFitError(
            f"{source}: {fit.n_outliers} of {fit.n_events} sync events lie far below the fitted clock; "
            "their frame numbers are inconsistent — check the MOCAP link log"
        )


def box_fit(sync_events: list, rate_hz: float, first_frame: int, source: str = "capture") -> ClockFit | None:
    """Sync-box-anchored clock, when the link logs box timestamps (docs/syncbox-protocol.md).

    The box stamps the trigger edge and every frame pulse on its own microsecond counter, with no
    transfer latency; the host knows when it sent the trigger ('trigger' event without a box time).
    The box-to-host rate comes from the lower envelope of (box time, host receive time) over the
    frame reports (the slope is unbiased by the one-sided latency), the offset from the trigger:
    ``host(box) = t_sent + slope · (box - box_trigger)``. Returns None when the events lack the
    trigger pair or box times. Its error is the box's trigger-edge latency (sub-ms for a DTR edge).
    """
    sent = [e for e in sync_events if e.kind == "trigger" and e.box_time_us < 0]
    ack = [e for e in sync_events if e.kind == "trigger" and e.box_time_us >= 0]
    fr = [e for e in sync_events if e.kind == "frame" and e.mocap_frame >= 0 and e.box_time_us >= 0]
    if not sent or not ack or len(fr) < 3:
        return None
    n = np.array([e.mocap_frame for e in fr], dtype=np.float64)
    box = np.array([e.box_time_us for e in fr], dtype=np.float64)
    host = np.array([e.host_time_ns for e in fr], dtype=np.float64)
    b0 = float(box.min())
    h0 = float(host.min())
    # box µs -> host ns: slope from the lower envelope (in ms units for conditioning)
    _, slope_ms = _lower_line((box - b0) * 1e-3, (host - h0) * 1e-6)
    # frame -> box µs: the pulses are regular; robust straight line (median residual)
    A = np.vstack([n - first_frame, np.ones_like(n)]).T
    (per_frame_us, box_first_us), *_ = np.linalg.lstsq(A, box, rcond=None)
    t_sent = float(sent[0].host_time_ns)
    box_trig = float(ack[0].box_time_us)
    offset = t_sent + slope_ms * (box_first_us - box_trig) * 1e3  # ns (slope_ms is ms host per ms box)
    host_per_frame_ns = slope_ms * per_frame_us * 1e3
    drift_ppm = (1e9 / rate_hz / host_per_frame_ns - 1.0) * 1e6
    fit = ClockFit("box-anchored", float(offset), float(drift_ppm), rate_hz, first_frame, len(fr))
    check_fit(fit, source)
    return fit
