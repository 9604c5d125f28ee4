"""Real CMU motions retargeted onto a virtual subject (:class:`AmcMotion`).

Each of our body nodes takes the *global rotation* of the matching CMU bone
(:func:`labsim.asfamc.global_rotations`) relative to its rest pose, corrected by the fixed rotation
that maps our rest bone direction onto the CMU rest bone direction (``W = A·G·Aᵀ·Q``); our own
segment lengths are kept, the pelvis trajectory is scaled by the hip-height ratio, the feet are put
on the floor, and the start is turned to face the Kinect. Then the path is placed where the trial's
Kinect sees the whole body (:func:`labsim.viewplacement.place_in_view`, with the trial's optics and
camera pose); ``in_view_share`` says which share of the path fits when nothing does.

API
---
``AmcMotion(asf_path, amc_path, subject, rate_hz=120.0, optics=None, T_world_camera=None)`` with
``.duration_s`` and ``.pose(t_s) -> body.Pose`` (same interface as motions.ScriptedMotion); optics
and camera pose default to the lab's (labsim.optics).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from labsim import body
from labsim.asfamc import global_rotations, parse_amc, parse_asf
from labsim.errors import LabsimError
from labsim.subject import Subject
from labsim.viewplacement import body_extent, place_in_view, view_share_warning

# CMU (x left, y up, z forward) → body frame (x left, y back, z up)
A_CMU = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
# our node → CMU bone whose global rotation drives it
NODE_TO_BONE = {
    "root": "root",
    "waist": "lowerback",
    "chest": "thorax",
    "neck": "lowerneck",
    "headj": "head",
    "rsho": "rhumerus",
    "relb": "rradius",
    "rwri": "rhand",
    "lsho": "lhumerus",
    "lelb": "lradius",
    "lwri": "lhand",
    "rhip": "rfemur",
    "rkne": "rtibia",
    "rank": "rfoot",
    "lhip": "lfemur",
    "lkne": "ltibia",
    "lank": "lfoot",
}
# our node → (child node whose offset is the node's bone)
NODE_CHILD = {
    "waist": "chest",
    "chest": "neck",
    "neck": "headj",
    "headj": "headc",
    "rsho": "relb",
    "relb": "rwri",
    "rwri": "rhand",
    "lsho": "lelb",
    "lelb": "lwri",
    "lwri": "lhand",
    "rhip": "rkne",
    "rkne": "rank",
    "rank": "rtoe",
    "lhip": "lkne",
    "lkne": "lank",
    "lank": "ltoe",
}


def _align(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Minimal rotation taking unit vector u to unit vector v."""
    u = u / np.linalg.norm(u)
    v = v / np.linalg.norm(v)
    w = np.cross(u, v)
    c = float(np.dot(u, v))
    if np.linalg.norm(w) < 1e-9:
        if c > 0:
            return np.eye(3)
        p = np.array([1.0, 0, 0]) if abs(u[0]) < 0.9 else np.array([0, 1.0, 0])
        k = np.cross(u, p)
        k /= np.linalg.norm(k)
        return 2 * np.outer(k, k) - np.eye(3)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    return np.eye(3) + K + K @ K * (1.0 / (1.0 + c))


class AmcMotion:
    """A CMU motion retargeted onto ``subject`` (see module docstring)."""

    def __init__(
        self,
        asf_path: str | Path,
        amc_path: str | Path,
        subject: Subject,
        rate_hz: float = 120.0,
        optics=None,
        T_world_camera=None,
    ):
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise LabsimError(f"amc motion: rate_hz must be > 0, got {rate_hz}")
        self.asf = parse_asf(asf_path)
        missing = [b for b in NODE_TO_BONE.values() if b != "root" and b not in self.asf.bones]
        if missing:
            raise LabsimError(
                f"{self.asf.path}: skeleton lacks bones needed for retargeting: {', '.join(missing)} "
                "(a CMU-style ASF is expected)"
            )
        self.amc = parse_amc(amc_path, self.asf)
        self.subject = subject
        self.name = f"amc:{Path(asf_path).name}:{Path(amc_path).name}"
        self.title = f"CMU {Path(amc_path).stem}"
        self.rate_hz = float(rate_hz)
        T = len(self.amc.frames)
        self.duration_s = (T - 1) / self.rate_hz
        self.needs_chair = False
        self.chair = None
        G, pos = global_rotations(self.asf, self.amc)
        off = body.node_offsets(subject)
        Wn = np.broadcast_to(np.eye(3), (T, len(body.NODES), 3, 3)).copy()
        for node, bone in NODE_TO_BONE.items():
            g = A_CMU @ G[bone] @ A_CMU.T
            if node == "root":
                Q = np.eye(3)
            else:
                ours = off[body.IDX[NODE_CHILD[node]]]
                theirs = A_CMU @ self.asf.bones[bone].direction
                Q = _align(ours, theirs)
            Wn[:, body.IDX[node]] = g @ Q
        # end effectors and the nodes without a bone of their own follow their parent
        for n in body.NODES[1:]:
            if n not in NODE_TO_BONE:
                parent = body.PARENT[n]
                if parent is None:  # only the root has none, and NODES[1:] leaves it out
                    raise LabsimError(f"body node {n!r} has no parent to follow")
                Wn[:, body.IDX[n]] = Wn[:, body.IDX[parent]]
        root = (A_CMU @ pos.T).T
        # hip height ratio: CMU leg length (femur + tibia) vs ours
        cmu_leg = (self.asf.bones["rfemur"].length + self.asf.bones["rtibia"].length) * self.asf.length_scale
        root *= (subject.thigh + subject.shank) / max(cmu_leg, 1e-6)
        # face the camera (-y) at the start, centre the mean position
        fwd = Wn[0, 0] @ np.array([0.0, -1.0, 0.0])
        yaw0 = math.atan2(fwd[0], -fwd[1])
        Rz = body.rot_z(np.array(-yaw0))
        Wn = np.einsum("ij,tnjk->tnik", Rz, Wn)
        root = root @ Rz.T
        # place the path where the trial's Kinect sees the whole body, as a lab operator would
        # (:func:`place_in_view`): turned as little as possible from facing the camera
        ext = body_extent(subject, Wn, root)
        deg, shift, share = place_in_view(root[:, :2], ext, optics, T_world_camera)
        Rt = body.rot_z(np.array(math.radians(deg)))
        Wn = np.einsum("ij,tnjk->tnik", Rt, Wn)
        root = root @ Rt.T
        root[:, :2] += shift
        self.turned_deg = deg
        self.in_view_share = share
        self._W = Wn
        self._root = root

    def view_warning(self) -> str | None:
        """What to tell the user when the path does not fit the Kinect's full-body view
        (``in_view_share`` < 1), else None."""
        return view_share_warning(self.title.removeprefix("CMU "), self.in_view_share, self.turned_deg)

    def pose(self, t_s: np.ndarray) -> body.Pose:
        """World pose at times t (s) (nearest-lower frame blended linearly in position;
        rotations from the nearest frame), feet on the floor."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, self.duration_s)
        f = t * self.rate_hz
        i = np.minimum(np.floor(f).astype(int), len(self.amc.frames) - 1)
        j = np.minimum(i + 1, len(self.amc.frames) - 1)
        w = (f - i)[:, None]
        root = (1 - w) * self._root[i] + w * self._root[j]
        W = np.where((w > 0.5)[:, :, None, None], self._W[j], self._W[i])
        pose = body.fk_world(self.subject, W, root)
        I = body.IDX
        feet = pose.P[:, [I["rtoe"], I["rheel"], I["ltoe"], I["lheel"]], 2]
        P = pose.P.copy()
        P[:, :, 2] += -(feet.min(axis=1) - self.subject.foot_r)[:, None]
        return body.Pose(P, pose.W)
