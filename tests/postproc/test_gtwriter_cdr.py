"""groundtruth.mcap's pre-built CDR rows (postproc.gtwriter._FixedCdr) give the same file as rosbags' serialiser."""

from __future__ import annotations

import numpy as np
import pytest

from capture import msgs
from capture.mocapfile.markers import MarkerData
from capture.session import SessionWriter
from postproc import gtwriter
from postproc.markerset import JOINTS


def _markers(T: int, K: int, seed: int) -> tuple[MarkerData, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.normal(0, 800, (T, K, 3))
    pos[rng.random((T, K)) < 0.2] = np.nan
    labels = tuple(f"M{k}{'x' * (k % 5)}" for k in range(K))  # names of varied length move the alignment
    d = MarkerData(positions=pos, labels=labels, rate_hz=200.0, first_frame=int(rng.integers(-5, 50)))
    status = rng.integers(0, 8, (T, K)).astype(np.int64)
    host = (1_700_000_000_000_000_000 + np.arange(T) * 5_000_000 + rng.integers(0, 1000, T)).astype(np.int64)
    return d, status, host


def _rosbags_markers(w, d, status, host) -> None:
    C = msgs.typestore().types["kinlab_msgs/msg/MarkerFrame"]
    P = d.positions / 1000.0
    for i in range(d.n_frames):
        m = C(
            mocap_frame=int(d.first_frame + i),
            stamp_ns=int(host[i]),
            frame_id="world",
            names=list(d.labels),
            x=np.ascontiguousarray(P[i, :, 0]),
            y=np.ascontiguousarray(P[i, :, 1]),
            z=np.ascontiguousarray(P[i, :, 2]),
            status=np.ascontiguousarray(status[i], dtype=np.uint8),
        )
        w.write(
            gtwriter.TOPIC_MARKERS,
            "kinlab_msgs/msg/MarkerFrame",
            m,
            log_time_ns=int(host[i]),
            sequence=int(d.first_frame + i),
        )


@pytest.mark.parametrize("K", [1, 3, 36])
def test_marker_rows_equal_rosbags(K: int) -> None:
    d, status, host = _markers(7, K, K)
    rows = gtwriter._FixedCdr(
        [
            ("mocap_frame", "i64", None),
            ("stamp_ns", "i64", None),
            ("frame_id", "str", "world"),
            ("names", "strs", list(d.labels)),
            ("x", "f64s", K),
            ("y", "f64s", K),
            ("z", "f64s", K),
            ("status", "u8s", K),
        ]
    ).rows(
        d.n_frames,
        {
            "mocap_frame": d.first_frame + np.arange(d.n_frames),
            "stamp_ns": host,
            "x": d.positions[:, :, 0] / 1000.0,
            "y": d.positions[:, :, 1] / 1000.0,
            "z": d.positions[:, :, 2] / 1000.0,
            "status": status.astype(np.uint8),
        },
    )
    for i in range(d.n_frames):
        msg = msgs.deserialize("kinlab_msgs/msg/MarkerFrame", rows[i].tobytes())
        assert msg.mocap_frame == d.first_frame + i and msg.stamp_ns == host[i]
        assert list(msg.names) == list(d.labels)
        np.testing.assert_array_equal(msg.z, d.positions[i, :, 2] / 1000.0)
        np.testing.assert_array_equal(msg.status, status[i].astype(np.uint8))
        ref = msgs.serialize(
            "kinlab_msgs/msg/MarkerFrame",
            {
                "mocap_frame": int(d.first_frame + i),
                "stamp_ns": int(host[i]),
                "frame_id": "world",
                "names": list(d.labels),
                "x": d.positions[i, :, 0] / 1000.0,
                "y": d.positions[i, :, 1] / 1000.0,
                "z": d.positions[i, :, 2] / 1000.0,
                "status": status[i].astype(np.uint8),
            },
        )
        assert bytes(ref) == rows[i].tobytes()


@pytest.mark.parametrize("K", [0, 2, 36])
def test_write_markers_file_equals_rosbags_file(tmp_path, K: int) -> None:
    """The whole MCAP file is byte-identical to one written message by message through rosbags (K=0: the fallback)."""
    d, status, host = _markers(40, K, 100 + K)
    a, b = tmp_path / "fast.mcap", tmp_path / "rosbags.mcap"
    with SessionWriter(a, compression="zstd", fsync=False) as w:
        gtwriter.write_markers(w, d, status, host)
    with SessionWriter(b, compression="zstd", fsync=False) as w:
        _rosbags_markers(w, d, status, host)
    assert a.read_bytes() == b.read_bytes()


def test_joint_rows_equal_rosbags() -> None:
    rng = np.random.default_rng(3)
    F, NJ = 9, len(JOINTS)
    J = rng.normal(0, 0.8, (F, NJ, 3))
    J[rng.random((F, NJ)) < 0.2] = np.nan
    flags = rng.integers(0, 3, (F, NJ))
    stamp = (1_700_000_000_000_000_000 + np.arange(F) * 33_333_333).astype(np.int64)
    kidx = np.arange(F) + 33
    mf = rng.uniform(1, 1000, F)
    from capture import topics

    rows = gtwriter._FixedCdr(
        [
            ("stamp_ns", "i64", None),
            ("kinect_frame", "i64", None),
            ("mocap_frame", "f64", None),
            ("frame_id", "str", topics.COLOR_FRAME),
            ("names", "strs", list(JOINTS)),
            ("x", "f64s", NJ),
            ("y", "f64s", NJ),
            ("z", "f64s", NJ),
            ("flags", "u8s", NJ),
        ]
    ).rows(
        F,
        {
            "stamp_ns": stamp,
            "kinect_frame": kidx,
            "mocap_frame": mf,
            "x": J[:, :, 0],
            "y": J[:, :, 1],
            "z": J[:, :, 2],
            "flags": flags.astype(np.uint8),
        },
    )
    for f in range(F):
        ref = msgs.serialize(
            "kinlab_msgs/msg/JointSet",
            {
                "stamp_ns": int(stamp[f]),
                "kinect_frame": int(kidx[f]),
                "mocap_frame": float(mf[f]),
                "frame_id": topics.COLOR_FRAME,
                "names": list(JOINTS),
                "x": J[f, :, 0],
                "y": J[f, :, 1],
                "z": J[f, :, 2],
                "flags": flags[f].astype(np.uint8),
            },
        )
        assert bytes(ref) == rows[f].tobytes()


def _rosbags_joints(w, Jc_mm, flags, k_index, k_stamp, mocap_frame) -> None:
    """The former write_joints: every message through rosbags."""
    from dataclasses import replace

    from capture import topics
    from postproc.markerset import BONES

    ts = msgs.typestore().types
    Pt, Col, Hdr, Time = (
        ts["geometry_msgs/msg/Point"],
        ts["std_msgs/msg/ColorRGBA"],
        ts["std_msgs/msg/Header"],
        ts["builtin_interfaces/msg/Time"],
    )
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
    cols = {k: Col(r=v[0], g=v[1], b=v[2], a=v[3]) for k, v in gtwriter._COLORS.items()}
    J = {n: i for i, n in enumerate(JOINTS)}
    Jm = Jc_mm / 1000.0
    for f in range(Jm.shape[0]):
        st = int(k_stamp[f])
        js = {
            "stamp_ns": st,
            "kinect_frame": int(k_index[f]),
            "mocap_frame": float(mocap_frame[f]),
            "frame_id": topics.COLOR_FRAME,
            "names": list(JOINTS),
            "x": Jm[f, :, 0],
            "y": Jm[f, :, 1],
            "z": Jm[f, :, 2],
            "flags": flags[f].astype(np.uint8),
        }
        w.write(gtwriter.TOPIC_JOINTS, "kinlab_msgs/msg/JointSet", js, log_time_ns=st, sequence=int(k_index[f]))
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
        arr = ts["visualization_msgs/msg/MarkerArray"](
            markers=[replace(sphere, header=hdr, points=pts, colors=pc), replace(lines_t, header=hdr, points=lines)]
        )
        w.write(gtwriter.TOPIC_VIZ, "visualization_msgs/msg/MarkerArray", arr, log_time_ns=st, sequence=int(k_index[f]))


@pytest.mark.parametrize("F", [0, 1, 60])
def test_write_joints_file_equals_rosbags_file(tmp_path, F: int) -> None:
    """JointSet + MarkerArray (spheres, bones) byte-identical to rosbags' message by message, with missing joints,
    a frame with every joint missing (no points) and one with every joint flagged 2 (no spheres)."""
    rng = np.random.default_rng(F)
    NJ = len(JOINTS)
    J = rng.normal(0, 800, (F, NJ, 3))
    J[rng.random((F, NJ)) < 0.15] = np.nan
    flags = rng.integers(0, 3, (F, NJ))
    flags[np.isnan(J[:, :, 0])] = 2
    if F > 2:
        J[1], flags[1] = np.nan, 2
        flags[2] = 2
    stamp = (1_700_000_000_123_456_789 + np.arange(F) * 33_333_333).astype(np.int64)
    kidx, mf = np.arange(F) + 30, rng.uniform(1, 1000, F)
    a, b = tmp_path / "fast.mcap", tmp_path / "rosbags.mcap"
    with SessionWriter(a, compression="zstd", fsync=False) as w:
        fast = gtwriter.write_joints(w, J, flags, kidx, stamp, mf)
    with SessionWriter(b, compression="zstd", fsync=False) as w:
        _rosbags_joints(w, J, flags, kidx, stamp, mf)
    assert a.read_bytes() == b.read_bytes()
    assert fast or F == 0  # the pre-built CDR path, not the rosbags fallback, wrote them
