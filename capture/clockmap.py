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
