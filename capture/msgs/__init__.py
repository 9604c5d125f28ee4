"""ROS 2 message types of kinlab sessions: standard ones and the project's own.

Standard types (``sensor_msgs/msg/Image``, ``sensor_msgs/msg/CameraInfo``,
``tf2_msgs/msg/TFMessage``, ``visualization_msgs/msg/MarkerArray``, …) come from
the rosbags ROS 2 Humble typestore, so their schema text is exactly what
rosbag2 writes. The project's own types are ``.msg`` files under
``capture/msgs/kinlab_msgs/msg/`` — the one place where every room adds its own
types; they are loaded automatically (package ``kinlab_msgs``).

Serialisation is CDR (little endian), through rosbags, never hand-written.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from capture.errors import CaptureError

MSG_DIR = Path(__file__).resolve().parent


class UnknownMessageType(CaptureError):
    """A message type name that is neither standard ROS 2 nor one of kinlab's own."""


@functools.lru_cache(maxsize=1)
def typestore():
    """The shared rosbags typestore: ROS 2 Humble plus ``kinlab_msgs``."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    add: dict = {}
    for path in sorted(MSG_DIR.glob("*/msg/*.msg")):
        pkg = path.parents[1].name
        add.update(get_types_from_msg(path.read_text(), f"{pkg}/msg/{path.stem}"))
    ts.register(add)
    return ts


def own_types() -> list[str]:
    """Names of the project's own message types, e.g. ``kinlab_msgs/msg/SyncEvent``."""
    return [f"{p.parents[1].name}/msg/{p.stem}" for p in sorted(MSG_DIR.glob("*/msg/*.msg"))]


def _check(typename: str) -> None:
    if typename not in typestore().fielddefs:
        raise UnknownMessageType(
            f"unknown message type {typename!r}: use a ROS 2 Humble standard type or add "
            f"a .msg file under {MSG_DIR}/kinlab_msgs/msg/"
        )


@functools.cache
def schema_text(typename: str) -> str:
    """The ``ros2msg`` schema text of a type (definition plus its dependencies), as rosbag2 writes it."""
    _check(typename)
    return typestore().generate_msgdef(typename, ros_version=2)[0]


def _base_default(kind: str) -> Any:
    return "" if kind == "string" else (False if kind == "bool" else 0)


def build(typename: str, value: Any) -> Any:
    """Build a rosbags message object of ``typename`` from a (nested) dict.

    Missing fields take ROS defaults (0, "", empty sequences, zero arrays).
    Values that already are message objects are passed through. Numeric arrays
    (``uint8[]`` data, ``float64[9]`` k, …) may be numpy arrays or lists.
    """
    ts = typestore()
    _check(typename)
    cls = ts.types[typename]
    if isinstance(value, cls):
        return value
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise CaptureError(f"cannot build {typename} from {type(value).__name__}; give a dict of its fields")
    _consts, fields = ts.fielddefs[typename]
    names = {name for name, _ in fields}
    unknown = set(value) - names
    if unknown:
        raise CaptureError(f"{typename} has no field(s) {sorted(unknown)}; its fields are {sorted(names)}")
    kwargs = {}
    for name, (nodetype, desc) in fields:
        kwargs[name] = _build_field(nodetype, desc, value.get(name, None))
    return cls(**kwargs)


def _build_field(nodetype: int, desc: Any, v: Any) -> Any:
    from rosbags.interfaces import Nodetype

    if nodetype == Nodetype.BASE:
        kind = desc[0]
        return _base_default(kind) if v is None else v
    if nodetype == Nodetype.NAME:
        return build(desc, v)
    # ARRAY (fixed length) or SEQUENCE
    (inner_type, inner_desc), length = desc
    if inner_type == Nodetype.BASE:
        kind = inner_desc[0]
        if kind == "string":
            return list(v) if v is not None else [""] * (length if nodetype == Nodetype.ARRAY else 0)
        dtype = np.dtype(_NUMPY[kind])
        if v is None:
            return np.zeros(length if nodetype == Nodetype.ARRAY else 0, dtype=dtype)
        arr = np.ascontiguousarray(np.asarray(v).reshape(-1), dtype=dtype)
        if nodetype == Nodetype.ARRAY and arr.size != length:
            raise CaptureError(f"array field needs {length} values, got {arr.size}")
        return arr
    items = [] if v is None else list(v)
    return [build(inner_desc, item) for item in items]


_NUMPY = {
    "bool": "bool",
    "byte": "uint8",
    "char": "uint8",
    "int8": "int8",
    "uint8": "uint8",
    "int16": "int16",
    "uint16": "uint16",
    "int32": "int32",
    "uint32": "uint32",
    "int64": "int64",
    "uint64": "uint64",
    "float32": "float32",
    "float64": "float64",
}


def serialize(typename: str, msg: Any) -> bytes | memoryview:
    """CDR bytes of ``msg`` (a message object or a dict)."""
    return typestore().serialize_cdr(build(typename, msg), typename)


def deserialize(typename: str, data: bytes | memoryview) -> Any:
    """Message object from CDR bytes."""
    _check(typename)
    return typestore().deserialize_cdr(data, typename)


def time_msg(ns: int) -> dict:
    """``builtin_interfaces/Time`` fields of an integer nanosecond time."""
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def time_ns(t: Any) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time`` message."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)
