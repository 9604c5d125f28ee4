"""Records that cross the capture boundary (frozen dataclasses).

Each own record has a ROS 2 message of the same name in
``capture/msgs/kinlab_msgs/msg/`` and round-trips through it
(``to_msg`` / ``from_msg``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

import numpy as np


class _MsgRecord:
    TYPENAME: ClassVar[str]

    def to_msg(self) -> dict:
        return asdict(self)  # type: ignore[call-overload]  # the subclasses are dataclasses, this mixin is not

    @classmethod
    def from_msg(cls, msg: Any):
        # the ignore: fields() of the dataclass subclass, but mypy sees only the mixin
        return cls(**{f.name: _plain(getattr(msg, f.name)) for f in fields(cls)})  # type: ignore[arg-type]


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    return v


@dataclass(frozen=True)
class SyncEvent(_MsgRecord):
    """One MOCAP-link event (thesis §6.4.1, Temporal Synchronization).

    kind: "trigger" (host told the MOCAP system to start), "frame" (the link
    reported MOCAP frame ``mocap_frame``), "stop", "error", "lost" (port vanished).
    """

    TYPENAME: ClassVar[str] = "kinlab_msgs/msg/SyncEvent"
    kind: str
    host_time_ns: int
    mocap_frame: int = -1
    box_time_us: int = -1
    text: str = ""


@dataclass(frozen=True)
class DropRecord(_MsgRecord):
    """Frames ``first_index..last_index`` (inclusive) of ``stream`` lost or late, and why."""

    TYPENAME: ClassVar[str] = "kinlab_msgs/msg/DropRecord"
    stream: str
    first_index: int
    last_index: int
    count: int
    reason: str
    host_time_ns: int


@dataclass(frozen=True)
class SessionEvent(_MsgRecord):
    """Something that happened during a recording, for a person to read."""

    TYPENAME: ClassVar[str] = "kinlab_msgs/msg/SessionEvent"
    host_time_ns: int
    level: str
    code: str
    text: str


@dataclass(frozen=True)
class FrameStamp(_MsgRecord):
    """Timing of one frame: raw device timestamp, its host-time mapping, host arrival."""

    TYPENAME: ClassVar[str] = "kinlab_msgs/msg/FrameStamp"
    stream: str
    frame_index: int
    device_timestamp_us: int
    stamp_ns: int
    host_receive_ns: int


@dataclass(frozen=True, eq=False)
class Frame:
    """One image read back from a session.

    Attributes
    ----------
    topic : str
    sequence : int
        Device frame index (MCAP sequence).
    stamp_ns : int
        Header stamp: device time mapped to host time.
    log_time_ns : int
        Host receive time (MCAP log_time).
    encoding : str
        ``16UC1`` (depth, mm) or ``rgb8`` etc.
    image : ndarray
        (H, W) uint16 for depth, (H, W, 3) uint8 for rgb8.
    frame_id : str
    """

    topic: str
    sequence: int
    stamp_ns: int
    log_time_ns: int
    encoding: str
    image: np.ndarray
    frame_id: str = ""


@dataclass(frozen=True)
class Message:
    """One decoded message: MCAP record fields plus the rosbags message object."""

    topic: str
    typename: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    msg: Any


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    typename: str
    count: int
