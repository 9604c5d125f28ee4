"""What ``kinlab track`` writes beside the capture: tracking.mcap, report/metrics.json, PNGs, overlay video.

tracking.mcap topics (camera frame, metres):

- ``/tracker/joints`` ``kinlab_msgs/msg/JointSet``: the 14 evaluation joints per depth frame
  (flags 0 tracked, 2 no estimate; ``mocap_frame`` NaN);
- ``/tracker/detections`` ``kinlab_msgs/msg/Detections``: Tier-2 points and identified endpoints;
- ``/tracker/skeleton`` ``visualization_msgs/msg/MarkerArray``: bones and joints for Foxglove;
- metadata ``tracker``: configuration, seed, inputs.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from capture import sessionfiles, topics
from tracker import skeleton as sk

if TYPE_CHECKING:
    import cv2

TRACK_FILE = sessionfiles.TRACKING
T_JOINTS = topics.TRACK_JOINTS
T_DET = topics.TRACK_DETECTIONS
T_VIZ = topics.TRACK_SKELETON


def write_tracking(path: Path, res, meta: dict) -> Path:
    """Write tracking.mcap atomically (temporary name, fsync, rename: capture.atomic). res: runner.TrackResult."""
    from capture import msgs, topics
    from capture.atomic import atomic_output
    from capture.sessionwriter import SessionWriter

    ts = msgs.typestore().types
    JS, DET = ts["kinlab_msgs/msg/JointSet"], ts["kinlab_msgs/msg/Detections"]
    names = list(sk.EVAL_JOINTS)
    J = res.joints
    with atomic_output(path, force=True) as tmp, SessionWriter(tmp, compression="zstd", fsync=False) as w:
        w.add_metadata("tracker", {k: (v if isinstance(v, str) else json.dumps(v)) for k, v in meta.items()})
        for i, (k, st) in enumerate(zip(res.frames, res.stamps)):
            st, k = int(st), int(k)
            ok = np.all(np.isfinite(J[i]), axis=1)
            w.write(
                T_JOINTS,
                "kinlab_msgs/msg/JointSet",
                JS(
                    stamp_ns=st,
                    kinect_frame=k,
                    mocap_frame=float("nan"),
                    frame_id=topics.COLOR_FRAME,
                    names=names,
                    x=np.ascontiguousarray(J[i, :, 0]),
                    y=np.ascontiguousarray(J[i, :, 1]),
                    z=np.ascontiguousarray(J[i, :, 2]),
                    flags=np.where(ok, 0, 2).astype(np.uint8),
                ),
                log_time_ns=st,
                sequence=k,
            )
            C, px, E = res.candidates[i], res.candidates_px[i], res.endpoints[i]
            src = np.full(5, -1, np.int32)
            for e in range(5):
                if np.all(np.isfinite(E[e])) and len(C):
                    src[e] = int(np.argmin(np.linalg.norm(C - E[e], axis=1)))
            w.write(
                T_DET,
                "kinlab_msgs/msg/Detections",
                DET(
                    stamp_ns=st,
                    kinect_frame=k,
                    frame_id=topics.COLOR_FRAME,
                    empty=bool(res.status[i] == 1),
                    cand_x=np.ascontiguousarray(C[:, 0], float),
                    cand_y=np.ascontiguousarray(C[:, 1], float),
                    cand_z=np.ascontiguousarray(C[:, 2], float),
                    cand_u=np.ascontiguousarray(px[:, 0], np.float32),
                    cand_v=np.ascontiguousarray(px[:, 1], np.float32),
                    names=list(sk.ENDPOINTS),
                    x=np.ascontiguousarray(E[:, 0]),
                    y=np.ascontiguousarray(E[:, 1]),
                    z=np.ascontiguousarray(E[:, 2]),
                    source=src,
                ),
                log_time_ns=st,
                sequence=k,
            )
            w.write(
                T_VIZ,
                "visualization_msgs/msg/MarkerArray",
                _skeleton_markers(res.points[i], st),
                log_time_ns=st,
                sequence=k,
            )
    return path


def _skeleton_markers(P: np.ndarray, stamp_ns: int) -> dict:
    from capture import topics

    hdr = {
        "stamp": {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000},
        "frame_id": topics.COLOR_FRAME,
    }
    ok = np.all(np.isfinite(P), axis=1)
    joints = [{"x": float(p[0]), "y": float(p[1]), "z": float(p[2])} for p in P[ok]]
    lines = []
    for _, a, c, _, _ in sk.BONES:
        pa, pc = P[sk.PT[a]], P[sk.PT[c]]
        if np.all(np.isfinite(pa)) and np.all(np.isfinite(pc)):
            lines += [
                {"x": float(pa[0]), "y": float(pa[1]), "z": float(pa[2])},
                {"x": float(pc[0]), "y": float(pc[1]), "z": float(pc[2])},
            ]
    return {
        "markers": [
            {
                "header": hdr,
                "ns": "tracker_joints",
                "id": 0,
                "type": 7,
                "action": 0,
                "pose": {"orientation": {"w": 1.0}},
                "scale": {"x": 0.04, "y": 0.04, "z": 0.04},
                "color": {"r": 0.2, "g": 0.5, "b": 1.0, "a": 1.0},
                "points": joints,
            },
            {
                "header": hdr,
                "ns": "tracker_bones",
                "id": 1,
                "type": 5,
                "action": 0,
                "pose": {"orientation": {"w": 1.0}},
                "scale": {"x": 0.015},
                "color": {"r": 0.2, "g": 0.6, "b": 1.0, "a": 1.0},
                "points": lines,
            },
        ]
    }


def read_tracked_joints(session: Path) -> tuple[np.ndarray, np.ndarray]:
    """(frames (T,), joints (T, 14, 3) metres, NaN where untracked) from a session's tracking.mcap."""
    from capture.integrity import integrity_of, warn
    from capture.sessionreader import SessionReader
    from tracker.errors import TrackerError

    frames, J = [], []
    with SessionReader(session, TRACK_FILE) as r:
        it = integrity_of(r, T_JOINTS)
        if it.problem:
            warn(f"scoring an incomplete tracking file: {it.problem}")
        for m in r.iter_messages([T_JOINTS]):
            js = m.msg
            n = {len(js.x), len(js.y), len(js.z), len(js.flags)}
            if n != {14}:
                raise TrackerError(
                    f"{r.path}: frame {js.kinect_frame} on {T_JOINTS} holds {sorted(n)} joint values, "
                    "not 14; the file is damaged or not a kinlab tracking file — run `kinlab track "
                    "--force` again"
                )
            P = np.stack([np.asarray(js.x, float), np.asarray(js.y, float), np.asarray(js.z, float)], axis=1)
            P[np.asarray(js.flags) == 2] = np.nan
            frames.append(int(js.kinect_frame))
            J.append(P)
    return np.array(frames, np.int64), np.array(J).reshape(-1, 14, 3)


class Overlay:
    """Overlay video (mp4v): depth image, tracked skeleton (blue), ground truth (red), detections (yellow)."""

    def __init__(self, path: Path, K: np.ndarray, dist: np.ndarray, fps: float = 30.0) -> None:
        self.path, self.K, self.dist, self.fps = Path(path), K, dist, fps
        self._w: cv2.VideoWriter | None = None
        self.last: np.ndarray | None = None

    def frame(self, depth: np.ndarray, P: np.ndarray, gt: np.ndarray | None, det_px: np.ndarray, status: int) -> None:
        import cv2

        from tracker.detect import project

        d = depth.astype(np.float32)
        img: np.ndarray = np.clip(255 - (d - 500) / 4000 * 255, 0, 255).astype(np.uint8)
        img[depth == 0] = 0
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)

        def pt(p):
            return int(round(p[0])), int(round(p[1]))

        if gt is not None:
            G = project(gt, self.K, self.dist)
            for g in G[np.all(np.isfinite(G), axis=1)]:
                cv2.circle(img, pt(g), 5, (0, 0, 255), 2)
        for q in det_px:
            if np.all(np.isfinite(q)):
                cv2.drawMarker(img, pt(q), (0, 220, 255), cv2.MARKER_CROSS, 14, 2)
        if np.all(np.isfinite(P)):
            U = project(P, self.K, self.dist)  # NaN for a point behind the camera: not drawn
            ok = np.all(np.isfinite(U), axis=1)
            for _, a, c, _, _ in sk.BONES:
                if ok[sk.PT[a]] and ok[sk.PT[c]]:
                    cv2.line(img, pt(U[sk.PT[a]]), pt(U[sk.PT[c]]), (255, 140, 40), 2)
            for u in U[ok]:
                cv2.circle(img, pt(u), 3, (255, 200, 0), -1)
        from tracker.runner import STATUS

        cv2.putText(img, STATUS[status], (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        if self._w is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._w = cv2.VideoWriter(
                str(self.path), cv2.VideoWriter.fourcc(*"mp4v"), self.fps, (img.shape[1], img.shape[0])
            )
        self._w.write(img)
        self.last = img

    def close(self) -> None:
        if self._w is not None:
            self._w.release()


def write_metrics(path: Path, doc: dict) -> Path:
    from capture.atomic import write_text

    return write_text(path, json.dumps(doc, indent=1, default=_default), mkdir=True)


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if hasattr(o, "__dataclass_fields__"):
        return asdict(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))
