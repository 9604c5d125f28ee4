"""Mapping device timestamps to host time.

A frame's host receive time is its exposure time on the host clock plus a
transfer/scheduling latency that is never negative and often small. So the
offset ``host_receive_ns - device_ts_ns`` is the true clock offset plus a
non-negative delay, and its running minimum (the lower envelope) is the best
estimate of the clock offset seen so far: one late wake-up of the grab thread
raises a single sample but never the estimate. ``stamp = device_ts + offset``.

Clock drift between device and host (tens of ppm) is not modelled: over a
trial of minutes it is well below a frame period, and the raw device timestamp
is always kept beside the mapped stamp (FrameStamp) for a later, better fit.
"""

from __future__ import annotations

from dataclasses import dataclass

from capture.errors import CaptureError


class ClockMap:
    """Running lower-envelope offset of one device clock (all streams of a device share it)."""

    def __init__(self) -> None:
        self.offset_ns: int | None = None
        self.samples = 0

    def update(self, device_timestamp_us: int, host_receive_ns: int) -> int:
        """Feed one frame; return its mapped host-clock stamp (ns), never later than its receive time."""
        dev_ns = int(device_timestamp_us) * 1000
        off = int(host_receive_ns) - dev_ns
        if self.offset_ns is None or off < self.offset_ns:
            self.offset_ns = off
        self.samples += 1
        return dev_ns + self.offset_ns


# ---------------------------------------------------------------------------------------------------------
# A better fit after the recording: the whole trial's lower envelope, with drift.
#
# The running minimum above is causal (it has only the frames seen so far) and has no drift: where the
# device's crystal runs slow against the host's, ``host_receive - device`` grows along the trial and the
# running minimum stays at its early value, so the stamps fall behind by drift × time (30 ppm: 2.7 ms
# after 90 s). The straight line under all (device time, receive time) points of the trial — the lower
# envelope, a linear programme — follows the drift; its distance to the true exposure times is the
# device's minimum transfer latency on this host, a constant of the device and host (what
# calibration/latency.py measures and postproc applies).


def lower_envelope(x, y) -> tuple[float, float]:
    """(a, b) of the line ``a + b·x`` that lies under every point (x_i, y_i) and as high as possible
    (maximises Σ(a + b x_i); scipy HiGHS). x, y: (N,) float arrays, N ≥ 2, in well-scaled units."""
    import numpy as np
    from scipy.optimize import linprog

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.size < 2 or x.size != y.size:
        raise CaptureError(f"lower envelope: need ≥ 2 matching points, got {x.size} and {y.size}")
    xm, ym = float(x.mean()), float(y.min())
    xc, yc = x - xm, y - ym
    res = linprog(
        c=[-x.size, -xc.sum()],
        A_ub=np.column_stack([np.ones(x.size), xc]),
        b_ub=yc,
        bounds=[(None, None), (None, None)],
        method="highs",
    )
    if not res.success:
        raise CaptureError(f"lower-envelope fit failed: {res.message}")
    a, b = res.x
    return float(a + ym - b * xm), float(b)


@dataclass(frozen=True)
class DeviceClockFit:
    """Device clock → host clock over a whole recording: ``stamp = host0_ns + offset_ns + slope·(device_us −
    device0_us)·1000`` (the lower envelope of the receive times). ``n`` frames; ``drift_ppm`` of the device
    against the host (positive: the device's crystal runs fast)."""

    device0_us: int
    host0_ns: int
    offset_ns: float
    slope: float
    n: int
    #: the slope could not be fitted (a recording too short for the drift to show): 1, the offset alone
    fixed_slope: bool = False

    @property
    def drift_ppm(self) -> float:
        return (1.0 / self.slope - 1.0) * 1e6

    def stamp_ns(self, device_us):
        """(N,) int64 host-clock stamps of device timestamps (N,) µs."""
        import numpy as np

        d = (np.asarray(device_us, dtype=np.int64) - self.device0_us).astype(float)
        return self.host0_ns + np.round(self.offset_ns + self.slope * d * 1000.0).astype(np.int64)

    def to_dict(self) -> dict:
        return {
            "device0_us": self.device0_us,
            "host0_ns": self.host0_ns,
            "offset_ns": self.offset_ns,
            "slope": self.slope,
            "n": self.n,
            "fixed_slope": self.fixed_slope,
        }

    @classmethod
    def from_dict(cls, d: dict) -> DeviceClockFit:
        return cls(
            int(d["device0_us"]),
            int(d["host0_ns"]),
            float(d["offset_ns"]),
            float(d["slope"]),
            int(d["n"]),
            bool(d.get("fixed_slope", False)),
        )


def fit_device_clock(device_us, host_receive_ns, source: str = "capture") -> DeviceClockFit:
    """Lower envelope of (device timestamp, host receive time) over every frame of one device stream.

    device_us: (N,) int device timestamps (µs); host_receive_ns: (N,) int host receive times (ns); N ≥ 2.
    A device whose timestamps go backwards (a reset) is refused, naming ``source``. A fitted drift beyond
    ±``MAX_DRIFT_PPM`` (crystals keep ±100 ppm) means the recording is too short for the drift to show above
    the receive jitter (a few seconds): then the slope is 1 and the offset the lowest point (``fixed_slope``).
    """
    import numpy as np

    dev = np.asarray(device_us, dtype=np.int64)
    host = np.asarray(host_receive_ns, dtype=np.int64)
    if dev.size < 2 or dev.size != host.size:
        raise CaptureError(f"{source}: need ≥ 2 frame stamps to fit the device clock, got {dev.size}")
    if np.any(np.diff(dev) <= 0):
        k = int(np.argmax(np.diff(dev) <= 0))
        raise CaptureError(
            f"{source}: device timestamps do not increase at frame stamp {k + 1} "
            f"({int(dev[k])} → {int(dev[k + 1])} µs); the device clock was reset"
        )
    d0, h0 = int(dev[0]), int(host[0])
    x = (dev - d0) * 1e-3  # ms of device time
    y = (host - h0) * 1e-6  # ms of host time
    a, b = lower_envelope(x, y)
    fit = DeviceClockFit(d0, h0, a * 1e6, b, int(dev.size))
    if not abs(fit.drift_ppm) <= MAX_DRIFT_PPM:
        fit = DeviceClockFit(d0, h0, float(np.min(y - x)) * 1e6, 1.0, int(dev.size), True)
    return fit


MAX_DRIFT_PPM = 200.0
