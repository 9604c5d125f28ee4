"""The virtual subject's body: a joint tree, forward kinematics, body primitives, markers, true joints.

Body frame (= world when the subject stands at the origin facing the Kinect): x to the
subject's **left**, y **backwards** (away from the camera), z **up**, metres.
The tree is rooted at the centre of the two hip joints as in the thesis' simplified
skeleton (§6.2); the rest pose (all angles 0) is upright with arms hanging straight down.

Each node has a local rotation ``L = Rz(az) · Ry(ay) · Rx(ax) · Rz(tw)`` (angles (T, 4),
radians; ``tw`` twists about the bone) that moves its children:
``W_node = W_parent · L_node``, ``p_child = p_node + W_node · offset_child``.

API
---
``NODES`` (names), ``PARENT``, ``node_offsets(subject) -> (N, 3)``.
``fk_local(subject, angles (T, N, 4), root_pos (T, 3)) -> Pose`` and
``fk_world(subject, W (T, N, 3, 3), root_pos (T, 3)) -> Pose`` (world rotations given,
used by the ASF/AMC retargeting).
``primitives(subject, pose) -> BodyPrims`` capsules (T, Nc, 7) [a, b, r] and ellipsoids
(T, Ne, 15) [centre, R row-major, semi-axes], metres, world frame; materials per primitive.
``MarkerSet`` (``MARKERS_26`` default, ``MARKERS_28`` with C7/STRN) and
``markers(subject, pose, markerset) -> (T, K, 3)`` marker centres, ``marker_normals`` (T, K, 3);
``joints(subject, pose, markerset) -> (T, 14, 3)`` true joint centres in ``JOINTS`` order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labsim.errors import LabsimError
from labsim.subject import Subject

JOINTS = ("H", "N", "RS", "LS", "RE", "LE", "RW", "LW", "RH", "LH", "RK", "LK", "RA", "LA")

NODES = (
    "root",
    "waist",
    "chest",
    "neck",
    "headj",
    "headc",
    "rsho",
    "relb",
    "rwri",
    "rhand",
    "lsho",
    "lelb",
    "lwri",
    "lhand",
    "rhip",
    "rkne",
    "rank",
    "rtoe",
    "rheel",
    "lhip",
    "lkne",
    "lank",
    "ltoe",
    "lheel",
)
PARENT = {
    "root": None,
    "waist": "root",
    "chest": "waist",
    "neck": "chest",
    "headj": "neck",
    "headc": "headj",
    "rsho": "chest",
    "relb": "rsho",
    "rwri": "relb",
    "rhand": "rwri",
    "lsho": "chest",
    "lelb": "lsho",
    "lwri": "lelb",
    "lhand": "lwri",
    "rhip": "root",
    "rkne": "rhip",
    "rank": "rkne",
    "rtoe": "rank",
    "rheel": "rank",
    "lhip": "root",
    "lkne": "lhip",
    "lank": "lkne",
    "ltoe": "lank",
    "lheel": "lank",
}
IDX = {n: i for i, n in enumerate(NODES)}
MARKER_RADIUS = 0.007  # 14 mm retro-reflective markers; centre sits this far off the skin

# materials (index into the subject palette / scene material table)
MAT_SKIN, MAT_HAIR, MAT_SHIRT, MAT_TROUSERS, MAT_SHOES = 0, 1, 2, 3, 4


def node_offsets(s: Subject) -> np.ndarray:
    """(N, 3) offset of each node from its parent, in the parent's frame (metres)."""
    t = s.thoracic
    off = {
        "root": (0, 0, 0),
        "waist": (0, 0, s.lumbar),
        "chest": (0, 0, 0.45 * t),
        "neck": (0, 0, 0.55 * t),
        "headj": (0, 0, s.neck),
        "headc": (0, -0.012, s.head_centre),
        "rsho": (-s.shoulder_width / 2, 0, 0.55 * t),
        "lsho": (s.shoulder_width / 2, 0, 0.55 * t),
        "relb": (0, 0, -s.upper_arm),
        "lelb": (0, 0, -s.upper_arm),
        "rwri": (0, 0, -s.forearm),
        "lwri": (0, 0, -s.forearm),
        "rhand": (0, 0, -s.hand),
        "lhand": (0, 0, -s.hand),
        "rhip": (-s.hip_width / 2, 0, 0),
        "lhip": (s.hip_width / 2, 0, 0),
        "rkne": (0, 0, -s.thigh),
        "lkne": (0, 0, -s.thigh),
        "rank": (0, 0, -s.shank),
        "lank": (0, 0, -s.shank),
        "rtoe": (0, -s.foot_forward, -s.ankle_height + s.foot_r),
        "ltoe": (0, -s.foot_forward, -s.ankle_height + s.foot_r),
        "rheel": (0, s.heel_back, -s.ankle_height + s.foot_r),
        "lheel": (0, s.heel_back, -s.ankle_height + s.foot_r),
    }
    return np.array([off[n] for n in NODES], dtype=np.float64)


def rot_x(a: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about x by angles (...) radians."""
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def local_rotations(angles: np.ndarray) -> np.ndarray:
    """(..., 4) [ax, ay, az, tw] → (..., 3, 3) ``Rz(az) Ry(ay) Rx(ax) Rz(tw)``."""
    a = np.asarray(angles, dtype=np.float64)
    return rot_z(a[..., 2]) @ rot_y(a[..., 1]) @ rot_x(a[..., 0]) @ rot_z(a[..., 3])


@dataclass(frozen=True)
class Pose:
    """Body pose over T frames: node positions P (T, N, 3) and world rotations W (T, N, 3, 3), metres."""

    P: np.ndarray
    W: np.ndarray

    def node(self, name: str) -> np.ndarray:
        return self.P[:, IDX[name]]


def _parent(n: str) -> str:
    """The parent of body node ``n`` (every node but the root has one)."""
    p = PARENT[n]
    if p is None:
        raise LabsimError(f"body node {n!r} is the root: it has no parent")
    return p


def fk_world(s: Subject, W: np.ndarray, root_pos: np.ndarray) -> Pose:
    """Positions from world rotations (T, N, 3, 3) and root positions (T, 3)."""
    W = np.asarray(W, dtype=np.float64)
    T = W.shape[0]
    off = node_offsets(s)
    P = np.zeros((T, len(NODES), 3))
    P[:, 0] = root_pos
    for i, n in enumerate(NODES[1:], start=1):
        p = IDX[_parent(n)]
        P[:, i] = P[:, p] + W[:, p] @ off[i]
    return Pose(P, W)


def fk_local(s: Subject, angles: np.ndarray, root_pos: np.ndarray) -> Pose:
    """Forward kinematics from local angles (T, N, 4) radians and root positions (T, 3) metres."""
    L = local_rotations(angles)
    W = np.empty_like(L)
    W[:, 0] = L[:, 0]
    for i, n in enumerate(NODES[1:], start=1):
        W[:, i] = W[:, IDX[_parent(n)]] @ L[:, i]
    return fk_world(s, W, root_pos)


# ---------------------------------------------------------------- primitives

# (node a, node b, radius field, material, from, to): a capsule on the part [from, to] of a→b.
# Limbs are two capsules each, the distal one as thin as the joint (where the markers sit on the skin).
CAPSULES = (
    ("neck", "headj", "neck_r", MAT_SKIN, 0.0, 1.0),
    ("rsho", "relb", "upper_arm_r", MAT_SHIRT, 0.0, 0.55),
    ("rsho", "relb", "elbow_r", MAT_SHIRT, 0.55, 1.0),
    ("lsho", "lelb", "upper_arm_r", MAT_SHIRT, 0.0, 0.55),
    ("lsho", "lelb", "elbow_r", MAT_SHIRT, 0.55, 1.0),
    ("relb", "rwri", "forearm_r", MAT_SKIN, 0.0, 0.5),
    ("relb", "rwri", "wrist_r", MAT_SKIN, 0.5, 1.0),
    ("lelb", "lwri", "forearm_r", MAT_SKIN, 0.0, 0.5),
    ("lelb", "lwri", "wrist_r", MAT_SKIN, 0.5, 1.0),
    ("rwri", "rhand", "hand_r", MAT_SKIN, 0.0, 0.75),
    ("lwri", "lhand", "hand_r", MAT_SKIN, 0.0, 0.75),
    ("rhip", "rkne", "thigh_r", MAT_TROUSERS, 0.0, 0.55),
    ("rhip", "rkne", "knee_r", MAT_TROUSERS, 0.55, 1.0),
    ("lhip", "lkne", "thigh_r", MAT_TROUSERS, 0.0, 0.55),
    ("lhip", "lkne", "knee_r", MAT_TROUSERS, 0.55, 1.0),
    ("rkne", "rank", "shank_r", MAT_TROUSERS, 0.0, 0.55),
    ("rkne", "rank", "ankle_r", MAT_TROUSERS, 0.55, 1.0),
    ("lkne", "lank", "shank_r", MAT_TROUSERS, 0.0, 0.55),
    ("lkne", "lank", "ankle_r", MAT_TROUSERS, 0.55, 1.0),
    ("rheel", "rtoe", "foot_r", MAT_SHOES, 0.0, 1.0),
    ("lheel", "ltoe", "foot_r", MAT_SHOES, 0.0, 1.0),
)


#: Clothing the Kinect sees (a loose shirt or jacket, trousers, shoes): metres added to the skin primitives'
#: radii / semi-axes for a 1.75 m subject (scaled by height). Real people in a Kinect's depth (UTD-MHAD,
#: docs/sensor-model.md) are wider than the skin: the upper arms lie against the torso, a shirt hangs
#: straight from the chest over the waist, trouser legs hang straight from thigh to shoe. The MOCAP side keeps
#: the skin body (markers sit on the skin or a tight suit: their positions and line of sight are unchanged).
CLOTHING_CAPS = {
    "upper_arm_r": 0.022,
    "elbow_r": 0.020,
    "forearm_r": 0.012,
    "wrist_r": 0.006,
    "thigh_r": 0.018,
    "knee_r": 0.024,
    "shank_r": 0.022,
    "ankle_r": 0.030,
    "foot_r": 0.012,
}
#: (x, y, z) added to the chest, abdomen and pelvis ellipsoids (the head and hair: none)
CLOTHING_ELLS = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.045, 0.030, 0.010), (0.060, 0.035, 0.010), (0.030, 0.030, 0.0))


@dataclass(frozen=True)
class BodyPrims:
    """Body primitives over T frames (world frame, metres).

    caps : (T, Nc, 7) [ax, ay, az, bx, by, bz, r]
    ells : (T, Ne, 15) [cx, cy, cz, R00..R22 (row-major; columns = semi-axis directions), sx, sy, sz]
    cap_mat : (Nc,) int material ids; ell_mat : (Ne,) int.
    """

    caps: np.ndarray
    ells: np.ndarray
    cap_mat: np.ndarray
    ell_mat: np.ndarray


def primitives(s: Subject, pose: Pose, clothed: bool = False) -> BodyPrims:
    """Capsules and ellipsoids of the body in ``pose`` (shapes in BodyPrims): the skin, or with ``clothed``
    the clothes over it (:data:`CLOTHING_CAPS`, :data:`CLOTHING_ELLS`; what the Kinect sees)."""
    P, W = pose.P, pose.W
    T = P.shape[0]
    t = s.thoracic
    sc = s.height / 1.75
    cl = sc if clothed else 0.0
    caps = np.empty((T, len(CAPSULES), 7))
    for j, (a, b, rf, _m, f0, f1) in enumerate(CAPSULES):
        pa, pb = P[:, IDX[a]], P[:, IDX[b]]
        r = getattr(s, rf) + cl * CLOTHING_CAPS.get(rf, 0.0)
        caps[:, j, :3], caps[:, j, 3:6], caps[:, j, 6] = pa + f0 * (pb - pa), pa + f1 * (pb - pa), r
    ell_specs = [  # (frame node, anchor node, local offset, semi-axes, material)
        ("headj", "headc", (0, 0, 0), (s.head_x, s.head_y, s.head_z), MAT_SKIN),
        ("headj", "headc", (0, 0.006, 0.016), (s.head_x + 0.005, s.head_y - 0.004, s.head_z - 0.008), MAT_HAIR),
        ("chest", "chest", (0, 0.0, 0.28 * t), (s.chest_x, s.chest_y, 0.47 * t), MAT_SHIRT),
        ("waist", "waist", (0, 0.0, 0.14 * t), (0.5 * (s.abdomen_x + s.chest_x), s.abdomen_y, 0.45 * t), MAT_SHIRT),
        ("root", "root", (0, 0.01, 0.04 * sc), (s.pelvis_x, s.pelvis_y, 0.14 * sc), MAT_TROUSERS),
    ]
    ells = np.empty((T, len(ell_specs), 15))
    for j, (fn, an, off, semi, _m) in enumerate(ell_specs):
        R = W[:, IDX[fn]]
        ells[:, j, :3] = P[:, IDX[an]] + R @ np.asarray(off, float)
        ells[:, j, 3:12] = R.reshape(T, 9)
        ells[:, j, 12:15] = np.asarray(semi) + cl * np.asarray(CLOTHING_ELLS[j])
    return BodyPrims(caps, ells, np.array([c[3] for c in CAPSULES]), np.array([e[4] for e in ell_specs]))


# ---------------------------------------------------------------- markers and joints


@dataclass(frozen=True)
class MarkerSet:
    """A MOCAP marker set: K markers, each on a node with an offset in a frame node's axes.

    names : K labels. specs : K tuples (node, frame node, (dx, dy, dz) as multipliers of
    (radius field + marker radius)). pairs : joint → (marker a, marker b), the joint centre
    is their mid-point. neck : 'shoulders' (N = mid-point of RS and LS centres) or a pair.
    """

    name: str
    names: tuple[str, ...]
    specs: tuple
    pairs: dict
    neck: str | tuple[str, str]

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "markers": list(self.names),
            "pairs": {k: list(v) for k, v in self.pairs.items()},
            "neck": self.neck if isinstance(self.neck, str) else list(self.neck),
        }


def _side(prefix: str, med_sign: float) -> list:
    P = prefix.upper()
    n = prefix.lower()
    return [
        (f"{P}SHOF", f"{n}sho", "chest", (0, -1, 0), "shoulder_r"),
        (f"{P}SHOB", f"{n}sho", "chest", (0, 1, 0), "shoulder_r"),
        (f"{P}ELBM", f"{n}elb", f"{n}sho", (med_sign, 0, 0), "elbow_r"),
        (f"{P}ELBL", f"{n}elb", f"{n}sho", (-med_sign, 0, 0), "elbow_r"),
        (f"{P}WRIM", f"{n}wri", f"{n}elb", (med_sign, 0, 0), "wrist_r"),
        (f"{P}WRIL", f"{n}wri", f"{n}elb", (-med_sign, 0, 0), "wrist_r"),
        (f"{P}HIPF", f"{n}hip", "root", (0, -1, 0), "pelvis_y"),
        (f"{P}HIPB", f"{n}hip", "root", (0, 1, 0), "pelvis_y"),
        (f"{P}KNEM", f"{n}kne", f"{n}hip", (med_sign, 0, 0), "knee_r"),
        (f"{P}KNEL", f"{n}kne", f"{n}hip", (-med_sign, 0, 0), "knee_r"),
        (f"{P}ANKM", f"{n}ank", f"{n}kne", (med_sign, 0, 0), "ankle_r"),
        (f"{P}ANKL", f"{n}ank", f"{n}kne", (-med_sign, 0, 0), "ankle_r"),
    ]


_HEAD = [("HEADF", "headc", "headj", (0, -1, 0), "head_y"), ("HEADB", "headc", "headj", (0, 1, 0), "head_y")]
_SPECS26 = _HEAD + _side("R", 1.0) + _side("L", -1.0)  # right side: medial is +x (towards the midline)
_PAIRS = {
    "H": ("HEADF", "HEADB"),
    "RS": ("RSHOF", "RSHOB"),
    "LS": ("LSHOF", "LSHOB"),
    "RE": ("RELBM", "RELBL"),
    "LE": ("LELBM", "LELBL"),
    "RW": ("RWRIM", "RWRIL"),
    "LW": ("LWRIM", "LWRIL"),
    "RH": ("RHIPF", "RHIPB"),
    "LH": ("LHIPF", "LHIPB"),
    "RK": ("RKNEM", "RKNEL"),
    "LK": ("LKNEM", "LKNEL"),
    "RA": ("RANKM", "RANKL"),
    "LA": ("LANKM", "LANKL"),
}
MARKERS_26 = MarkerSet(
    "thesis26", tuple(m[0] for m in _SPECS26), tuple(m[1:] for m in _SPECS26), dict(_PAIRS), "shoulders"
)
_SPECS28 = _SPECS26 + [("STRN", "neck", "chest", (0, -1, 0), "neck_r"), ("C7", "neck", "chest", (0, 1, 0), "neck_r")]
MARKERS_28 = MarkerSet(
    "thesis28",
    tuple(m[0] for m in _SPECS28),
    tuple(m[1:] for m in _SPECS28),
    {**_PAIRS, "N": ("STRN", "C7")},
    ("STRN", "C7"),
)
MARKER_SETS = {"thesis26": MARKERS_26, "thesis28": MARKERS_28}


def markers(s: Subject, pose: Pose, ms: MarkerSet = MARKERS_26) -> np.ndarray:
    """(T, K, 3) true marker centres (metres, world): node + frame · dir · (radius + marker radius)."""
    out = np.empty((pose.P.shape[0], len(ms.names), 3))
    for k, (node, frame, d, rf) in enumerate(ms.specs):
        r = getattr(s, rf) + MARKER_RADIUS
        out[:, k] = pose.P[:, IDX[node]] + pose.W[:, IDX[frame]] @ (np.asarray(d, float) * r)
    return out


def marker_normals(s: Subject, pose: Pose, ms: MarkerSet = MARKERS_26) -> np.ndarray:
    """(T, K, 3) unit outward skin normals at the markers (the offset direction in the frame node's axes)."""
    out = np.empty((pose.P.shape[0], len(ms.names), 3))
    for k, (_node, frame, d, _rf) in enumerate(ms.specs):
        v = np.asarray(d, float)
        out[:, k] = pose.W[:, IDX[frame]] @ (v / np.linalg.norm(v))
    return out


def joints(s: Subject, pose: Pose, ms: MarkerSet = MARKERS_26) -> np.ndarray:
    """(T, 14, 3) true joint centres in JOINTS order, defined as the marker set defines them
    (mid-point of each pair; N from the pair or from the shoulder centres)."""
    M = markers(s, pose, ms)
    ix = {n: i for i, n in enumerate(ms.names)}
    out = np.empty((M.shape[0], len(JOINTS), 3))
    for j, name in enumerate(JOINTS):
        if name == "N" and ms.neck == "shoulders":
            continue
        a, b = ms.pairs[name]
        out[:, j] = 0.5 * (M[:, ix[a]] + M[:, ix[b]])
    if ms.neck == "shoulders":
        out[:, 1] = 0.5 * (out[:, 2] + out[:, 3])
    return out
