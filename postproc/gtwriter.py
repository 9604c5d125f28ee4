"""The messages of ``groundtruth.mcap``: cleaned markers per MOCAP frame (``kinlab_msgs/MarkerFrame``) and joints per
Kinect frame (``kinlab_msgs/JointSet`` + a ``visualization_msgs/MarkerArray`` of joint spheres and bones)."""

from __future__ import annotations

import numpy as np

from capture import topics

TOPIC_MARKERS = topics.GT_MARKERS
TOPIC_JOINTS = topics.GT_JOINTS
TOPIC_VIZ = topics.GT_JOINTS_VIZ


def write_markers(w, d, status: np.ndarray, host_ns: np.ndarray) -> None:
    from capture import msgs

    C = msgs.typestore().types["kinlab_msgs/msg/MarkerFrame"]
    P = d.positions / 1000.0
    names = list(d.labels)
    for i in range(d.n_frames):
        m = C(
            mocap_frame=int(d.first_frame + i),
            stamp_ns=int(host_ns[i]),
            frame_id="world",
            names=names,
            x=np.ascontiguousarray(P[i, :, 0]),
            y=np.ascontiguousarray(P[i, :, 1]),
            z=np.ascontiguousarray(P[i, :, 2]),
            status=np.ascontiguousarray(status[i], dtype=np.uint8),
        )
        w.write(
            TOPIC_MARKERS,
            "kinlab_msgs/msg/MarkerFrame",
            m,
            log_time_ns=int(host_ns[i]),
            sequence=int(d.first_frame + i),
        )


_COLORS = {0: (0.1, 0.9, 0.2, 1.0), 1: (1.0, 0.7, 0.0, 1.0)}


def write_joints(
    w,
    Jc_mm: np.ndarray,
    flags: np.ndarray,
    k_index: np.ndarray,
    k_stamp: np.ndarray,
    mocap_frame: np.ndarray,
) -> None:
    """JointSet (own type) and a visualization_msgs/MarkerArray (joint spheres coloured by flag, bones)."""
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
    for f in range(Jm.shape[0]):
        st = int(k_stamp[f])
        js = JS(
            stamp_ns=st,
            kinect_frame=int(k_index[f]),
            mocap_frame=float(mocap_frame[f]),
            frame_id=topics.COLOR_FRAME,
            names=names,
            x=np.ascontiguousarray(Jm[f, :, 0]),
            y=np.ascontiguousarray(Jm[f, :, 1]),
            z=np.ascontiguousarray(Jm[f, :, 2]),
            flags=np.ascontiguousarray(flags[f], dtype=np.uint8),
        )
        w.write(TOPIC_JOINTS, "kinlab_msgs/msg/JointSet", js, log_time_ns=st, sequence=int(k_index[f]))
        hdr = Hdr(stamp=Time(sec=st // 1_000_000_000, nanosec=st % 1_000_000_000), frame_id=topics.COLOR_FRAME)
        ok = [j for j in range(len(JOINTS)) if flags[f, j] != 2]
        pts = [Pt(x=float(Jm[f, j, 0]), y=float(Jm[f, j, 1]), z=float(Jm[f, j, 2])) for j in ok]
        pc = [cols[int(flags[f, j])] for j in ok]
        lines = []
        P = 0.5 * (Jm[f, J["RH"]] + Jm[f, J["LH"]])
        for a, b in BONES:
            pa = P if a == "P" else Jm[f, J[a]]
            pb = Jm[f, J[b]]
            if np.isfinite(pa).all() and np.isfinite(pb).all():
                lines += [
                    Pt(x=float(pa[0]), y=float(pa[1]), z=float(pa[2])),
                    Pt(x=float(pb[0]), y=float(pb[1]), z=float(pb[2])),
                ]
        arr = MA(
            markers=[replace(sphere, header=hdr, points=pts, colors=pc), replace(lines_t, header=hdr, points=lines)]
        )
        w.write(TOPIC_VIZ, "visualization_msgs/msg/MarkerArray", arr, log_time_ns=st, sequence=int(k_index[f]))
