"""The messages of ``groundtruth.mcap``: cleaned markers per MOCAP frame (``kinlab_msgs/MarkerFrame``) and joints per
Kinect frame (``kinlab_msgs/JointSet`` + a ``visualization_msgs/MarkerArray`` of joint spheres and bones)."""

from __future__ import annotations

from typing import Any

import numpy as np

from capture import topics

TOPIC_MARKERS = topics.GT_MARKERS
TOPIC_JOINTS = topics.GT_JOINTS
TOPIC_VIZ = topics.GT_JOINTS_VIZ


class _FixedCdr:
    """CDR (little-endian, ROS 2) bytes of one message type whose layout is the same in every frame.

    ``fields`` lists the message's fields in order as ``(kind, value)``: ``"i64"``/``"f64"`` scalars, ``"str"``,
    ``"strs"`` (string[]), ``"f64s"``/``"u8s"`` (sequences of ``n`` values); ``value`` is the constant of a field
    that does not change from frame to frame, or ``n`` (the length) for a sequence filled per frame, or ``None`` for a
    scalar filled per frame. :meth:`rows` gives a ``(T, size)`` byte array, one message per row.
    """

    _ALIGN = {"i64": 8, "f64": 8, "f64s": 8, "u8s": 1}

    def __init__(self, fields: list[tuple[str, str, Any]]) -> None:
        import struct

        out = bytearray()

        def pad(n: int) -> None:
            out.extend(b"\0" * (-len(out) % n))

        def string(v: str) -> None:
            pad(4)
            b = v.encode() + b"\0"
            out.extend(struct.pack("<I", len(b)) + b)

        self.slots: dict[str, tuple[int, str, int]] = {}
        for name, kind, value in fields:
            if kind in ("i64", "f64"):
                pad(8)
                self.slots[name] = (len(out), "<i8" if kind == "i64" else "<f8", 1)
                out.extend(b"\0" * 8)
            elif kind == "str":
                string(str(value))
            elif kind == "strs":
                pad(4)
                out.extend(struct.pack("<I", len(value)))
                for v in value:
                    string(v)
            else:
                n = int(value)
                pad(4)
                out.extend(struct.pack("<I", n))
                if n:
                    pad(self._ALIGN[kind])
                self.slots[name] = (len(out), "<f8" if kind == "f64s" else "u1", n)
                out.extend(b"\0" * (n * (8 if kind == "f64s" else 1)))
        self.template = np.frombuffer(b"\x00\x01\x00\x00" + bytes(out), dtype=np.uint8)

    def rows(self, T: int, values: dict[str, np.ndarray]) -> np.ndarray:
        buf = np.tile(self.template, (T, 1))
        for name, (off, dt, n) in self.slots.items():
            v = np.ascontiguousarray(np.asarray(values[name]).reshape(T, n), dtype=dt)
            buf[:, 4 + off : 4 + off + v.dtype.itemsize * n] = v.view(np.uint8).reshape(T, -1)
        return buf


def _same_as_rosbags(typename: str, rows: np.ndarray, msg_of) -> bool:
    """Whether the pre-built rows equal rosbags' serialisation (checked on the first and the last frame)."""
    from capture import msgs

    return all(bytes(msgs.serialize(typename, msg_of(i))) == rows[i].tobytes() for i in {0, len(rows) - 1})


class _Cdr:
    """A little-endian CDR body (alignment counted from the body's start, as after ROS 2's 4-byte header)."""

    def __init__(self) -> None:
        self.b = bytearray()

    def pad(self, n: int) -> None:
        self.b += b"\0" * (-len(self.b) % n)

    def pack(self, fmt: str, *v: Any) -> None:
        import struct

        self.pad(struct.calcsize(fmt.lstrip("0123456789")[0]))
        self.b += struct.pack("<" + fmt, *v)

    def string(self, v: str) -> None:
        e = v.encode() + b"\0"
        self.pack("I", len(e))
        self.b += e

    def array(self, a: np.ndarray, dtype: str) -> None:
        """A sequence of ``len(a)`` fixed-size records of one float type (Point: 3 float64, ColorRGBA: 4 float32)."""
        self.pack("I", len(a))
        if len(a):
            self.pad(np.dtype(dtype).itemsize)
            self.b += np.ascontiguousarray(a, dtype=dtype).tobytes()

    def header(self, sec: int, nanosec: int, frame_id: str) -> None:
        self.pack("iI", sec, nanosec)
        self.string(frame_id)

    def marker(self, m: Any, sec: int, nanosec: int, frame_id: str, points: np.ndarray, colors: np.ndarray) -> None:
        """visualization_msgs/Marker: the template ``m``'s fields with this header, points (n, 3) and colors (n, 4)."""
        self.header(sec, nanosec, frame_id)
        self.string(m.ns)
        self.pack("iii", m.id, m.type, m.action)
        o, q = m.pose.position, m.pose.orientation
        self.pack("7d", o.x, o.y, o.z, q.x, q.y, q.z, q.w)
        self.pack("3d", m.scale.x, m.scale.y, m.scale.z)
        self.pack("4f", m.color.r, m.color.g, m.color.b, m.color.a)
        self.pack("iI", m.lifetime.sec, m.lifetime.nanosec)
        self.pack("?", m.frame_locked)
        self.array(points, "<f8")
        self.array(colors, "<f4")
        self.string(m.texture_resource)
        t = m.texture
        self.header(t.header.stamp.sec, t.header.stamp.nanosec, t.header.frame_id)
        self.string(t.format)
        self.pack("I", len(t.data))
        self.b += bytes(np.asarray(t.data, dtype=np.uint8))
        self.array(np.array([(u.u, u.v) for u in m.uv_coordinates], dtype=np.float64).reshape(-1, 2), "<f4")
        self.string(m.text)
        self.string(m.mesh_resource)
        self.string(m.mesh_file.filename)
        self.pack("I", len(m.mesh_file.data))
        self.b += bytes(np.asarray(m.mesh_file.data, dtype=np.uint8))
        self.pack("?", m.mesh_use_embedded_materials)

    def message(self) -> bytes:
        return b"\x00\x01\x00\x00" + bytes(self.b)


def _joint_viz_cdr(sphere: Any, bones: Any, st: int, frame_id: str, pts, pcol, lines) -> bytes:
    """CDR of the MarkerArray [joint spheres, bones] of one Kinect frame (what rosbags gives for the same message)."""
    c = _Cdr()
    c.pack("I", 2)
    sec, nsec = st // 1_000_000_000, st % 1_000_000_000
    c.marker(sphere, sec, nsec, frame_id, pts, pcol)
    c.marker(bones, sec, nsec, frame_id, lines, np.zeros((0, 4)))
    return c.message()


def write_markers(w, d, status: np.ndarray, host_ns: np.ndarray) -> None:
    from capture import msgs

    typename = "kinlab_msgs/msg/MarkerFrame"
    C = msgs.typestore().types[typename]
    P = d.positions / 1000.0
    names = list(d.labels)
    T, K = d.n_frames, d.n_markers

    def msg_of(i: int):
        return C(
            mocap_frame=int(d.first_frame + i),
            stamp_ns=int(host_ns[i]),
            frame_id="world",
            names=names,
            x=np.ascontiguousarray(P[i, :, 0]),
            y=np.ascontiguousarray(P[i, :, 1]),
            z=np.ascontiguousarray(P[i, :, 2]),
            status=np.ascontiguousarray(status[i], dtype=np.uint8),
        )

    if T == 0:
        return
    layout = _FixedCdr(
        [
            ("mocap_frame", "i64", None),
            ("stamp_ns", "i64", None),
            ("frame_id", "str", "world"),
            ("names", "strs", names),
            ("x", "f64s", K),
            ("y", "f64s", K),
            ("z", "f64s", K),
            ("status", "u8s", K),
        ]
    )
    seq = d.first_frame + np.arange(T, dtype=np.int64)
    rows = layout.rows(
        T,
        {
            "mocap_frame": seq,
            "stamp_ns": np.asarray(host_ns, dtype=np.int64),
            "x": P[:, :, 0],
            "y": P[:, :, 1],
            "z": P[:, :, 2],
            "status": np.asarray(status).astype(np.uint8),
        },
    )
    if not _same_as_rosbags(typename, rows, msg_of):  # a layout this builder does not know: let rosbags do it
        for i in range(T):
            w.write(TOPIC_MARKERS, typename, msg_of(i), log_time_ns=int(host_ns[i]), sequence=int(seq[i]))
        return
    for i in range(T):
        w.write_cdr(TOPIC_MARKERS, typename, rows[i].tobytes(), log_time_ns=int(host_ns[i]), sequence=int(seq[i]))


_COLORS = {0: (0.1, 0.9, 0.2, 1.0), 1: (1.0, 0.7, 0.0, 1.0)}


def write_joints(
    w,
    Jc_mm: np.ndarray,
    flags: np.ndarray,
    k_index: np.ndarray,
    k_stamp: np.ndarray,
    mocap_frame: np.ndarray,
) -> bool:
    """JointSet (own type) and a visualization_msgs/MarkerArray (joint spheres coloured by flag, bones).

    Both are built as CDR bytes here (fixed-layout rows for JointSet, :class:`_Cdr` for the MarkerArray), each
    layout checked once against rosbags' serialiser (rosbags writes the rest where one differs). Returns whether
    every message took the pre-built path."""
    from dataclasses import replace

    from capture import msgs, topics
    from postproc.markerset import BONES, JOINTS

    ts = msgs.typestore().types
    JS = ts["kinlab_msgs/msg/JointSet"]
    Pt, Col, Hdr, Time = (
        ts["geometry_msgs/msg/Point"],
        ts["std_msgs/msg/ColorRGBA"],
        ts["std_msgs/msg/Header"],
        ts["builtin_interfaces/msg/Time"],
    )
    MA = ts["visualization_msgs/msg/MarkerArray"]
    sphere = msgs.build(
        "visualization_msgs/msg/Marker",
        {
            "ns": "joints",
            "id": 0,
            "type": 7,
            "action": 0,
            "pose": {"orientation": {"w": 1.0}},
            "scale": {"x": 0.04, "y": 0.04, "z": 0.04},
            "color": {"r": 0.1, "g": 0.9, "b": 0.2, "a": 1.0},
        },
    )
    lines_t = msgs.build(
        "visualization_msgs/msg/Marker",
        {
            "ns": "bones",
            "id": 1,
            "type": 5,
            "action": 0,
            "pose": {"orientation": {"w": 1.0}},
            "scale": {"x": 0.01},
            "color": {"r": 0.9, "g": 0.9, "b": 0.9, "a": 1.0},
        },
    )
    cols = {k: Col(r=v[0], g=v[1], b=v[2], a=v[3]) for k, v in _COLORS.items()}
    J = {n: i for i, n in enumerate(JOINTS)}
    Jm = Jc_mm / 1000.0
    names = list(JOINTS)
    jtype = "kinlab_msgs/msg/JointSet"

    def js_of(f: int):
        return JS(
            stamp_ns=int(k_stamp[f]),
            kinect_frame=int(k_index[f]),
            mocap_frame=float(mocap_frame[f]),
            frame_id=topics.COLOR_FRAME,
            names=names,
            x=np.ascontiguousarray(Jm[f, :, 0]),
            y=np.ascontiguousarray(Jm[f, :, 1]),
            z=np.ascontiguousarray(Jm[f, :, 2]),
            flags=np.ascontiguousarray(flags[f], dtype=np.uint8),
        )

    vtype = "visualization_msgs/msg/MarkerArray"
    col_arr = {k: np.array(v, dtype=np.float64) for k, v in _COLORS.items()}
    viz_fast, viz_checked = True, set()

    def _viz_msg(f: int, st: int, ok: list[int], ends: list[np.ndarray]):
        hdr = Hdr(stamp=Time(sec=st // 1_000_000_000, nanosec=st % 1_000_000_000), frame_id=topics.COLOR_FRAME)
        pts = [Pt(x=float(Jm[f, j, 0]), y=float(Jm[f, j, 1]), z=float(Jm[f, j, 2])) for j in ok]
        pc = [cols[int(flags[f, j])] for j in ok]
        lines = [Pt(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in ends]
        return MA(
            markers=[replace(sphere, header=hdr, points=pts, colors=pc), replace(lines_t, header=hdr, points=lines)]
        )

    def _viz_cdr(f: int, ok: list[int], ends: list[np.ndarray]) -> bytes:
        pts = Jm[f, ok].reshape(-1, 3)
        pcol = np.array([col_arr[int(flags[f, j])] for j in ok]).reshape(-1, 4)
        lines = np.array(ends, dtype=np.float64).reshape(-1, 3)
        return _joint_viz_cdr(sphere, lines_t, int(k_stamp[f]), topics.COLOR_FRAME, pts, pcol, lines)

    F = Jm.shape[0]
    js_rows = None
    if F:
        NJ = len(names)
        js_rows = _FixedCdr(
            [
                ("stamp_ns", "i64", None),
                ("kinect_frame", "i64", None),
                ("mocap_frame", "f64", None),
                ("frame_id", "str", topics.COLOR_FRAME),
                ("names", "strs", names),
                ("x", "f64s", NJ),
                ("y", "f64s", NJ),
                ("z", "f64s", NJ),
                ("flags", "u8s", NJ),
            ]
        ).rows(
            F,
            {
                "stamp_ns": np.asarray(k_stamp).astype(np.int64),
                "kinect_frame": np.asarray(k_index).astype(np.int64),
                "mocap_frame": np.asarray(mocap_frame).astype(np.float64),
                "x": Jm[:, :, 0],
                "y": Jm[:, :, 1],
                "z": Jm[:, :, 2],
                "flags": np.asarray(flags).astype(np.uint8),
            },
        )
        if not _same_as_rosbags(jtype, js_rows, js_of):  # a layout this builder does not know: rosbags does it
            js_rows = None
    for f in range(F):
        st = int(k_stamp[f])
        if js_rows is not None:
            w.write_cdr(TOPIC_JOINTS, jtype, js_rows[f].tobytes(), log_time_ns=st, sequence=int(k_index[f]))
        else:
            w.write(TOPIC_JOINTS, jtype, js_of(f), log_time_ns=st, sequence=int(k_index[f]))
        ok = [j for j in range(len(JOINTS)) if flags[f, j] != 2]
        P = 0.5 * (Jm[f, J["RH"]] + Jm[f, J["LH"]])
        ends = []
        for a, b in BONES:
            pa = P if a == "P" else Jm[f, J[a]]
            pb = Jm[f, J[b]]
            if np.isfinite(pa).all() and np.isfinite(pb).all():
                ends += [pa, pb]
        shape = (len(ok), len(ends))
        if viz_fast and shape not in viz_checked:  # each new (points, bone ends) shape checked against rosbags once
            viz_checked.add(shape)
            viz_fast = _viz_cdr(f, ok, ends) == bytes(msgs.serialize(vtype, _viz_msg(f, st, ok, ends)))
        data = _viz_cdr(f, ok, ends) if viz_fast else msgs.serialize(vtype, _viz_msg(f, st, ok, ends))
        w.write_cdr(TOPIC_VIZ, vtype, data, log_time_ns=st, sequence=int(k_index[f]))
    return js_rows is not None and viz_fast
