"""The one small device interface every capture source implements.

A device delivers depth and colour frames with the device's own frame index and
timestamp (µs). Devices with a *virtual clock* (the virtual lab, deterministic
replays) also stamp each frame with the host time it "arrived"; the recorder then
takes no time from the wall clock at all, so a recording depends only on its data.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from capture.errors import CaptureError

STREAMS = ("depth", "color")


class DeviceError(CaptureError):
    """A device could not be opened or configured (the message says which and what to do)."""


class DeviceNotFoundError(DeviceError):
    """No device answers to the spec / URI / file given."""


class DeviceBusyError(DeviceError):
    """The device exists but another program holds it."""


class DeviceStopped(CaptureError):
    """The device delivers no more frames (end of a recording, unplugged, stream lost).

    ``expected`` is True for a normal end (a playback file or replay reached its
    last frame, a pattern with a frame limit), False for a fault mid-trial.
    """

    def __init__(self, message: str, *, expected: bool = False) -> None:
        super().__init__(message)
        self.expected = expected


@dataclass(frozen=True)
class DeviceFrame:
    """One image from one stream.

    image: depth (H, W) uint16 millimetres, 0 = no reading; colour (H, W, 3) uint8 RGB.
    frame_index: the device's own frame counter (gaps mean the device skipped frames).
    device_timestamp_us: the device clock at exposure, µs.
    host_time_ns: set only by virtual-clock devices (the host receive time to record).
    """

    stream: str
    frame_index: int
    device_timestamp_us: int
    image: np.ndarray
    host_time_ns: int | None = None


@dataclass(frozen=True)
class DeviceInfo:
    """What an opened device says about itself (goes into the session metadata).

    K: (3, 3) colour intrinsics in pixels, D: distortion (plumb_bob k1 k2 p1 p2 k3),
    both None when the device does not know them. ``notes`` are facts worth
    keeping in the session (e.g. "depth_registration": "unsupported by playback file").
    """

    uri: str
    vendor: str
    name: str
    serial: str
    width: int
    height: int
    fps: float
    K: tuple[tuple[float, ...], ...] | None = None
    D: tuple[float, ...] | None = None
    notes: tuple[tuple[str, str], ...] = field(default_factory=tuple)

    def metadata(self) -> dict[str, str]:
        """Flat str->str form for an MCAP Metadata record."""
        out = {
            "uri": self.uri,
            "vendor": self.vendor,
            "name": self.name,
            "serial": self.serial,
            "width": str(self.width),
            "height": str(self.height),
            "fps": repr(float(self.fps)),
        }
        if self.K is not None:
            out["K"] = " ".join(repr(float(v)) for row in self.K for v in row)
        if self.D is not None:
            out["D"] = " ".join(repr(float(v)) for v in self.D)
        for k, v in self.notes:
            out[k] = v
        return out


@runtime_checkable
class Device(Protocol):
    """Life cycle: open() -> start() -> read()* [begin_trial() -> read()*] -> stop() -> close()."""

    virtual_clock: bool

    def open(self) -> DeviceInfo: ...

    def start(self) -> None: ...

    def read(self, timeout_s: float) -> list[DeviceFrame]:
        """Frames that arrived (possibly both streams); [] on timeout; raises DeviceStopped."""
        ...

    def begin_trial(self) -> str | None:
        """Called after the background clip; returns an operator message or None."""
        ...

    def stop(self) -> None: ...

    def close(self) -> None: ...
