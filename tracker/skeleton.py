"""Simplified skeleton model (thesis §6.2): 18 bones, up to 28 DOF, vectorised forward kinematics.

The tree is rooted at the pelvis centre P (mid-point of the hip joints). Every bone has a
local frame at its start joint with x to the right, y down and z into the image (the
camera's axes when the subject stands facing the camera in the default pose, Figure 6.5),
and the bone lies along one axis of that frame, so no offset angles are needed (§6.2).
Joint rotations are Roll-Pitch-Yaw, ``R = Rz(βz)·Ry(βy)·Rx(βx)`` (Eq. 4.5), accumulated
down the chain (Eq. 4.9).

State vector (D = 28, :data:`DOF_NAMES`)::

    0-2   root translation tx ty tz (camera frame, metres)
    3-5   root rotation    rx ry rz
    6-8   back             x y z        (the thesis tracks z only)
    9-11  head             x y z        (the thesis tracks x and z)
    12-14 right shoulder   x y z  15 right elbow x
    16-18 left shoulder    x y z  19 left elbow x
    20-22 right hip        x y z  23 right knee x
    24-26 left hip         x y z  27 left knee x

Model points (:data:`POINTS`, 19): the pelvis centre, the 14 evaluation joints
(:data:`EVAL_JOINTS`, ARCHITECTURE.md) and the four endpoint body parts' centres
(hands RHd LHd, feet RFt LFt) that the body-part detector sees.

Angle limits are ergonomic (§4.3.1) and act as reflective bounds: a value beyond a limit
is reflected back into the range by the same amount (:func:`reflect`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from capture.jointset import JOINTS
from tracker.errors import TrackerError

D = 28
DOF_NAMES = (
    "tx",
    "ty",
    "tz",
    "root_rx",
    "root_ry",
    "root_rz",
    "back_x",
    "back_y",
    "back_z",
    "head_x",
    "head_y",
    "head_z",
    "rsho_x",
    "rsho_y",
    "rsho_z",
    "relb_x",
    "lsho_x",
    "lsho_y",
    "lsho_z",
    "lelb_x",
    "rhip_x",
    "rhip_y",
    "rhip_z",
    "rknee_x",
    "lhip_x",
    "lhip_y",
    "lhip_z",
    "lknee_x",
)
DOF = {n: i for i, n in enumerate(DOF_NAMES)}

POINTS = (
    "P",
    "RH",
    "LH",
    "N",
    "H",
    "RS",
    "LS",
    "RE",
    "RW",
    "RHd",
    "LE",
    "LW",
    "LHd",
    "RK",
    "RA",
    "RFt",
    "LK",
    "LA",
    "LFt",
)
PT = {n: i for i, n in enumerate(POINTS)}
EVAL_JOINTS = JOINTS  # the session format's 14 joints and their order (capture/jointset.py)
EVAL_INDEX = np.array([PT[j] for j in EVAL_JOINTS])
ENDPOINTS = ("H", "RHd", "LHd", "RFt", "LFt")  # order of the detector's identities
ENDPOINT_INDEX = np.array([PT[j] for j in ENDPOINTS])

_X, _Y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
_FOOT_DIR = np.array([0.0, 0.45, -0.89]) / np.hypot(
    0.45, 0.89
)  # unit, from the ankle down and forward (toward the camera)

#: Bones: (name, parent point, child point, rotation key, unit direction at zero angles).
#: The rotation key names the joint whose rotation the bone's frame adds to its parent's
#: frame ("root" for the pelvis bones); None: the bone is rigid in its parent's frame.
BONES = (
    ("P-RH", "P", "RH", "root", -_X),
    ("P-LH", "P", "LH", "root", _X),
    ("P-N", "P", "N", "back", -_Y),
    ("N-H", "N", "H", "head", -_Y),
    ("N-RS", "N", "RS", None, -_X),
    ("N-LS", "N", "LS", None, _X),
    ("RS-RE", "RS", "RE", "rsho", _Y),
    ("RE-RW", "RE", "RW", "relb", _Y),
    ("RW-RHd", "RW", "RHd", None, _Y),
    ("LS-LE", "LS", "LE", "lsho", _Y),
    ("LE-LW", "LE", "LW", "lelb", _Y),
    ("LW-LHd", "LW", "LHd", None, _Y),
    ("RH-RK", "RH", "RK", "rhip", _Y),
    ("RK-RA", "RK", "RA", "rknee", _Y),
    ("RA-RFt", "RA", "RFt", None, _FOOT_DIR),
    ("LH-LK", "LH", "LK", "lhip", _Y),
    ("LK-LA", "LK", "LA", "lknee", _Y),
    ("LA-LFt", "LA", "LFt", None, _FOOT_DIR),
)
BONE_NAMES = tuple(b[0] for b in BONES)
NB = len(BONES)  # 18
# first DOF index of each rotation key and how many of (x, y, z) it has
_ROT = {
    "root": (3, 3),
    "back": (6, 3),
    "head": (9, 3),
    "rsho": (12, 3),
    "relb": (15, 1),
    "lsho": (16, 3),
    "lelb": (19, 1),
    "rhip": (20, 3),
    "rknee": (23, 1),
    "lhip": (24, 3),
    "lknee": (27, 1),
}

_PI = np.pi
#: Ergonomic limits (radians; metres for translation), Table of §4.3.1 style; mirrored for left/right.
LIMITS = np.array(
    [
        (-5.0, 5.0),
        (-5.0, 5.0),
        (0.3, 10.0),  # tx ty tz
        (-1.2, 1.2),
        (-_PI / 2, _PI / 2),
        (-0.8, 0.8),  # root rx ry rz
        (-0.5, 1.4),
        (-0.8, 0.8),
        (-0.7, 0.7),  # back x (forward bend +) y z
        (-0.8, 0.8),
        (-1.2, 1.2),
        (-0.7, 0.7),  # head
        (-_PI, 1.0),
        (-1.6, 1.6),
        (-0.6, _PI),  # right shoulder (x<0 flexion, z>0 abduction)
        (-2.7, 0.0),  # right elbow (flexion toward the camera)
        (-_PI, 1.0),
        (-1.6, 1.6),
        (-_PI, 0.6),  # left shoulder
        (-2.7, 0.0),  # left elbow
        (-2.3, 0.6),
        (-0.9, 0.9),
        (-0.5, 1.0),  # right hip (x<0 flexion, z>0 abduction)
        (0.0, 2.6),  # right knee (flexion backward)
        (-2.3, 0.6),
        (-0.9, 0.9),
        (-1.0, 0.5),  # left hip
        (0.0, 2.6),  # left knee
    ]
)

# plausible ranges of bone lengths (metres) for the bad-input check
_LENGTH_RANGE = {
    "P-RH": (0.04, 0.25),
    "P-LH": (0.04, 0.25),
    "P-N": (0.25, 0.80),
    "N-H": (0.10, 0.40),
    "N-RS": (0.08, 0.35),
    "N-LS": (0.08, 0.35),
    "RS-RE": (0.18, 0.45),
    "LS-LE": (0.18, 0.45),
    "RE-RW": (0.15, 0.40),
    "LE-LW": (0.15, 0.40),
    "RH-RK": (0.25, 0.65),
    "LH-LK": (0.25, 0.65),
    "RK-RA": (0.25, 0.60),
    "LK-LA": (0.25, 0.60),
    "RW-RHd": (0.03, 0.15),
    "LW-LHd": (0.03, 0.15),
    "RA-RFt": (0.03, 0.20),
    "LA-LFt": (0.03, 0.20),
}
#: a bone length below this share of its usual range's low end, or above this multiple of its
#: high end, is no human bone (a unit typed wrong): refused; inside, outside the usual range: warned
_ABSURD = (0.5, 1.6)
#: Lengths the subject file does not carry (hand and foot centres; metres).
DEFAULT_EXTRA = {"RW-RHd": 0.08, "LW-LHd": 0.08, "RA-RFt": 0.09, "LA-LFt": 0.09}
#: Depth suppression (metres) of the endpoint centres; surface in front of the centre.
DEFAULT_END_SUPPRESSION = {"RHd": 0.025, "LHd": 0.025, "RFt": 0.04, "LFt": 0.04, "P": 0.10}


_DEFAULT_JOINT_SUPPRESSION_MM = {
    "H": 90.0,
    "N": 60.0,
    "RS": 50.0,
    "LS": 50.0,
    "RE": 35.0,
    "LE": 35.0,
    "RW": 25.0,
    "LW": 25.0,
    "RH": 70.0,
    "LH": 70.0,
    "RK": 50.0,
    "LK": 50.0,
    "RA": 35.0,
    "LA": 35.0,
}
_MIRROR = {
    a: b
    for pair in (
        ("N-RS", "N-LS"),
        ("P-RH", "P-LH"),
        ("RS-RE", "LS-LE"),
        ("RE-RW", "LE-LW"),
        ("RH-RK", "LH-LK"),
        ("RK-RA", "LK-LA"),
    )
    for a, b in (pair, pair[::-1])
}


class SubjectFileError(TrackerError):
    """A subject file is missing, unreadable or holds absurd values."""


@dataclass(frozen=True)
class BodyDims:
    """Bone lengths and per-point depth suppression of one subject (metres).

    lengths : (18,) tuple in :data:`BONE_NAMES` order.
    suppression : (19,) tuple in :data:`POINTS` order: how far the visible surface lies in
        front of each model point along the camera ray (§6.3 "depth suppression").
    subject : the subject's name; source : file it came from (or ""); notes : what was filled
    in (a bone measured on one side only takes the other side's length, and says so);
    file_warnings : what the subject file lacks that post-processing always writes (a cut file), said
    loudly by :attr:`warnings`.
    """

    lengths: tuple[float, ...]
    suppression: tuple[float, ...]
    subject: str = ""
    source: str = ""
    notes: tuple[str, ...] = ()
    file_warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.lengths) != NB or len(self.suppression) != len(POINTS):
            raise SubjectFileError(f"BodyDims needs {NB} lengths and {len(POINTS)} suppression values")
        where = f"subject file {self.source}" if self.source else "body dimensions"
        for name, L in zip(BONE_NAMES, self.lengths):
            lo, hi = _LENGTH_RANGE[name]
            a, b = _ABSURD[0] * lo, _ABSURD[1] * hi
            if not (np.isfinite(L) and a <= L <= b):
                raise SubjectFileError(
                    f"{where}: bone {name} length {L * 1000:.0f} mm is no human bone (outside "
                    f"{a * 1000:.0f}-{b * 1000:.0f} mm, half the least to 1.6 times the most usual); re-run "
                    "`kinlab postproc` for this subject or correct the file"
                )
        for name, s in zip(POINTS, self.suppression):
            if not (np.isfinite(s) and 0.0 <= s <= 0.25):
                raise SubjectFileError(
                    f"{where}: depth suppression of {name} = {s * 1000:.0f} mm is outside 0-250 mm; correct the file"
                )

    @property
    def warnings(self) -> tuple[str, ...]:
        """Plausibility warnings: bones outside the usual adult range (:data:`_LENGTH_RANGE`),
        with the measured value — real people and the Kinect SDK's bones fall outside it at
        times (a 237 mm SDK shin), so these are reported, not refused; and :attr:`file_warnings`."""
        out = list(self.file_warnings)
        for name, L in zip(BONE_NAMES, self.lengths):
            lo, hi = _LENGTH_RANGE[name]
            if not (lo <= L <= hi):
                out.append(
                    f"bone {name} length {L * 1000:.0f} mm is outside the usual "
                    f"{lo * 1000:.0f}-{hi * 1000:.0f} mm — check the subject file if that is not this person"
                )
        return tuple(out)

    @property
    def length(self) -> dict[str, float]:
        return dict(zip(BONE_NAMES, self.lengths))

    @classmethod
    def from_mm(
        cls,
        bones_mm: dict[str, float],
        suppression_mm: dict[str, float] | None = None,
        subject: str = "",
        source: str = "",
    ) -> BodyDims:
        """From lengths in mm keyed like the subject file (``"P-RH"``, ``"RS-RE"`` …)."""
        lengths = []
        notes = []
        for name in BONE_NAMES:
            mirror = _MIRROR.get(name)
            if name in bones_mm and bones_mm[name] is not None:
                lengths.append(float(bones_mm[name]) / 1000.0)
            elif name in DEFAULT_EXTRA:
                lengths.append(DEFAULT_EXTRA[name])
            elif mirror and bones_mm.get(mirror) is not None:
                lengths.append(float(bones_mm[mirror]) / 1000.0)
                notes.append(f"bone {name} not measured: length of {mirror} used (left/right symmetry)")
            else:
                where = source or "subject file"
                raise SubjectFileError(
                    f"{where}: bone {name} has no length (post-processing could not measure it, its markers "
                    f"were missing{'' if not mirror else f', and so was {mirror}'}); pass --subject with a "
                    "subject file of this subject from a trial where they were seen"
                )
        sup = []
        suppression_mm = suppression_mm or {}
        for p in POINTS:
            v = suppression_mm.get(p)
            if v is None and p in EVAL_JOINTS:
                other = ("L" + p[1:]) if p.startswith("R") else (("R" + p[1:]) if p.startswith("L") else None)
                if other is not None and suppression_mm.get(other) is not None:
                    v = suppression_mm[other]
                    notes.append(f"depth suppression of {p} not measured: {other}'s used")
                else:
                    v = _DEFAULT_JOINT_SUPPRESSION_MM[p]
                    notes.append(f"depth suppression of {p} not measured: default {v:.0f} mm used")
            elif v is None:
                v = DEFAULT_END_SUPPRESSION.get(p, 0.05) * 1000.0
            sup.append(float(v) / 1000.0)
        return cls(tuple(lengths), tuple(sup), subject, source, tuple(notes))

    @classmethod
    def from_yaml(cls, path: str | Path) -> BodyDims:
        """Read the subject file written by post-processing (``kinlab_subject: 1``, units mm).

        Expected fields: ``subject``, ``bones: {"P-RH": {length: mm}, …}`` for the 14 bones
        between the evaluation joints and the pelvis centre, ``depth_suppression:
        {H: {value: mm}, …}``. Hand and foot centre offsets are not in the file
        (:data:`DEFAULT_EXTRA`).
        """
        import yaml

        path = Path(path)
        if not path.is_file():
            raise SubjectFileError(
                f"subject file {path} not found; run `kinlab postproc` on the trial first (it writes the subject file)"
            )
        try:
            doc = yaml.safe_load(path.read_bytes().decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise SubjectFileError(
                f"subject file {path} is not UTF-8 text (byte {exc.start}); restore it or re-run `kinlab postproc`"
            ) from None
        except yaml.YAMLError as exc:
            raise SubjectFileError(f"subject file {path} is not valid YAML: {exc}") from None
        if not isinstance(doc, dict) or "bones" not in doc:
            raise SubjectFileError(f"subject file {path} has no 'bones' section; re-run `kinlab postproc`")
        if doc.get("units", "mm") != "mm":
            raise SubjectFileError(f"subject file {path}: units {doc.get('units')!r}, expected mm")

        def val(d, key, group, name):
            if isinstance(d, dict):
                d = d.get(key)
            if d is None:
                return None
            try:
                v = float(d)
            except (TypeError, ValueError):
                v = float("nan")
            lo = 0 if group == "bones" else -10_000
            if not (lo <= v <= 10_000):  # mm; also NaN
                raise SubjectFileError(
                    f"subject file {path}: {group}.{name}.{key} is {d!r}, not a length in mm "
                    f"({lo}..10000); restore the file or re-run `kinlab postproc`"
                )
            return v

        for group in ("bones", "depth_suppression"):
            if group in doc and not doc[group]:  # a key left without its entries: a cut or hand-damaged file
                raise SubjectFileError(
                    f"subject file {path}: '{group}' is present but empty (a truncated file?); "
                    "restore it or re-run `kinlab postproc`"
                )
            if not isinstance(doc.get(group) or {}, dict):
                raise SubjectFileError(f"subject file {path}: '{group}' must be a mapping; re-run `kinlab postproc`")
        bones = {k: val(v, "length", "bones", k) for k, v in (doc.get("bones") or {}).items()}
        sup = {k: val(v, "value", "depth_suppression", k) for k, v in (doc.get("depth_suppression") or {}).items()}
        dims = cls.from_mm(
            bones, {k: v for k, v in sup.items() if v is not None}, str(doc.get("subject", "")), str(path)
        )
        # post-processing writes every bone and every joint's suppression (null where it measured none):
        # an entry that is not there at all is a cut or edited file, and what fills it in must be said
        lacking = []
        absent = [n for n in BONE_NAMES if n not in DEFAULT_EXTRA and n not in bones]
        if absent:
            lacking.append(f"bones {', '.join(absent)} (the other side's length used)")
        if "depth_suppression" not in doc:
            lacking.append("the depth_suppression section (the default suppression used)")
        elif absent_sup := [p for p in EVAL_JOINTS if p not in sup]:
            lacking.append(f"depth_suppression of {', '.join(absent_sup)} (the other side's or the default used)")
        if not lacking:
            return dims
        msg = (
            f"lacks {'; '.join(lacking)}, which post-processing always writes (null where unmeasured): "
            "a truncated or edited file? Re-run `kinlab postproc` on the trial for a complete one"
        )
        return replace(dims, file_warnings=(msg,))

    def to_yaml_doc(self) -> dict:
        """The subject-file form (mm) that :meth:`from_yaml` reads back."""
        return {
            "kinlab_subject": 1,
            "subject": self.subject,
            "units": "mm",
            "bones": {n: {"length": round(L * 1000, 4)} for n, L in zip(BONE_NAMES, self.lengths)},
            "depth_suppression": {p: {"value": round(s * 1000, 4)} for p, s in zip(POINTS, self.suppression)},
        }


def default_dims(height: float = 1.75) -> BodyDims:
    """Average adult proportions (fractions of height, Winter Table 4.1), for tests and auto-init."""
    h = height
    mm = {
        "P-RH": 0.054 * h * 1000,
        "P-LH": 0.054 * h * 1000,
        "P-N": 0.288 * h * 1000,
        "N-H": 0.13 * h * 1000,
        "N-RS": 0.105 * h * 1000,
        "N-LS": 0.105 * h * 1000,
        "RS-RE": 0.186 * h * 1000,
        "LS-LE": 0.186 * h * 1000,
        "RE-RW": 0.146 * h * 1000,
        "LE-LW": 0.146 * h * 1000,
        "RH-RK": 0.245 * h * 1000,
        "LH-LK": 0.245 * h * 1000,
        "RK-RA": 0.246 * h * 1000,
        "LK-LA": 0.246 * h * 1000,
    }
    return BodyDims.from_mm(mm, dict(_DEFAULT_JOINT_SUPPRESSION_MM), subject="default")


def swap_sides(x: np.ndarray) -> np.ndarray:
    """State (28,) with the left and right limbs' angles exchanged (mirrored: a rotation's y and
    z change sign, its x — flexion — and the elbows'/knees' bend stay): the pose a tracker that
    confused the two arms and the two legs would hold. Torso and head unchanged."""
    y = np.array(x, float, copy=True)
    for r, l in (("rsho", "lsho"), ("rhip", "lhip")):
        for ax, sgn in (("x", 1.0), ("y", -1.0), ("z", -1.0)):
            a, b = DOF[f"{r}_{ax}"], DOF[f"{l}_{ax}"]
            y[a], y[b] = sgn * x[b], sgn * x[a]
    for r, l in (("relb_x", "lelb_x"), ("rknee_x", "lknee_x")):
        y[DOF[r]], y[DOF[l]] = x[DOF[l]], x[DOF[r]]
    return y


def reflect(x: np.ndarray, limits: np.ndarray = LIMITS, idx: np.ndarray | slice = slice(None)) -> np.ndarray:
    """Reflective angle limits (§4.3.1): ``x`` (N, d) values of DOFs ``idx``; returns a new array.

    A value past a limit is mirrored back into the range by the amount it overshot; what
    is still outside after one reflection (an overshoot larger than the range) is clipped.
    """
    lim = limits[idx]
    lo, hi = lim[:, 0], lim[:, 1]
    y = np.where(x > hi, 2 * hi - x, x)
    y = np.where(y < lo, 2 * lo - y, y)
    return np.clip(y, lo, hi)


def _rot(ax: np.ndarray, ay: np.ndarray, az: np.ndarray) -> np.ndarray:
    """Rz(az)·Ry(ay)·Rx(ax) (Eq. 4.1–4.5) for (N,) angles → (N, 3, 3)."""
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    R = np.empty(ax.shape + (3, 3))
    R[..., 0, 0] = cz * cy
    R[..., 0, 1] = cz * sy * sx - sz * cx
    R[..., 0, 2] = cz * sy * cx + sz * sx
    R[..., 1, 0] = sz * cy
    R[..., 1, 1] = sz * sy * sx + cz * cx
    R[..., 1, 2] = sz * sy * cx - cz * sx
    R[..., 2, 0] = -sy
    R[..., 2, 1] = cy * sx
    R[..., 2, 2] = cy * cx
    return R


def _joint_rot(X: np.ndarray, key: str) -> np.ndarray:
    i, n = _ROT[key]
    z = np.zeros(X.shape[0])
    if n == 3:
        return _rot(X[:, i], X[:, i + 1], X[:, i + 2])
    return _rot(X[:, i], z, z)


_KEYS = tuple(_ROT)
_KEY_INDEX = {k: i for i, k in enumerate(_KEYS)}
# (N, 28) → (N, 11, 3) angle gather: index into the state, or D (a zero column) for absent axes
_GATHER = np.array([[i0 + a if a < n else D for a in range(3)] for i0, n in (_ROT[k] for k in _KEYS)])
_PLAN = tuple(
    (PT[parent], PT[child], None if key is None else _KEY_INDEX[key], key == "root", u)
    for (_, parent, child, key, u) in BONES
)


_NB_GATHER = np.where(_GATHER == D, -1, _GATHER).astype(np.int64)
_NB_PARENT = np.array([p[0] for p in _PLAN], np.int64)
_NB_CHILD = np.array([p[1] for p in _PLAN], np.int64)
_NB_KEY = np.array([-1 if (p[2] is None or p[3]) else p[2] for p in _PLAN], np.int64)
_NB_U = np.array([p[4] for p in _PLAN], float)


def forward_kinematics(X: np.ndarray, dims: BodyDims) -> np.ndarray:
    """Model points of N particles in the camera frame (Eq. 4.9), compiled (numba).

    X : (N, 28) states (:data:`DOF_NAMES`). Returns (N, 19, 3) positions in metres,
    :data:`POINTS` order. Use ``[:, EVAL_INDEX]`` for the 14 evaluation joints.
    :func:`forward_kinematics_np` is the same in numpy, :func:`forward_kinematics_slow` the
    4×4 oracle.
    """
    from tracker.kernels import forward_kinematics as _fk

    X = np.ascontiguousarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != D:
        raise ValueError(f"X must be (N, {D}), got {X.shape}")
    return _fk(X, np.asarray(dims.lengths, float), _NB_GATHER, _NB_PARENT, _NB_CHILD, _NB_KEY, _NB_U, len(POINTS))


def forward_kinematics_np(X: np.ndarray, dims: BodyDims) -> np.ndarray:
    """Model points of N particles in the camera frame (Eq. 4.9), numpy (batched rotations).

    X : (N, 28). Returns (N, 19, 3).
    """
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != D:
        raise ValueError(f"X must be (N, {D}), got {X.shape}")
    N = X.shape[0]
    A = np.concatenate([X, np.zeros((N, 1))], axis=1)[:, _GATHER]  # (N, 11, 3)
    Rj = _rot(A[..., 0], A[..., 1], A[..., 2])  # (N, 11, 3, 3)
    P = np.empty((N, len(POINTS), 3))
    P[:, 0] = X[:, 0:3]
    frames: list = [None] * len(POINTS)  # accumulated rotation of the frame at each point
    frames[0] = Rj[:, _KEY_INDEX["root"]]
    L = dims.lengths
    for b, (ip, ic, k, is_root, u) in enumerate(_PLAN):
        Rpar = frames[ip]
        R = Rpar if (k is None or is_root) else Rpar @ Rj[:, k]
        P[:, ic] = P[:, ip] + L[b] * (R @ u)
        frames[ic] = R
    return P


def forward_kinematics_slow(x: np.ndarray, dims: BodyDims) -> np.ndarray:
    """One particle, explicit 4×4 homogeneous matrices (Eq. 4.6–4.9); the oracle for the tests.

    x : (28,). Returns (19, 3).
    """

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def trans(v):
        T = np.eye(4)
        T[:3, 3] = v
        return T

    def joint(key):
        if key is None:
            return np.eye(4)
        i, n = _ROT[key]
        if n == 3:
            return rz(x[i + 2]) @ ry(x[i + 1]) @ rx(x[i])
        return rx(x[i])

    M = {"P": trans(x[0:3]) @ joint("root")}
    out = {"P": M["P"][:3, 3]}
    for b, (_name, parent, child, key, u) in enumerate(BONES):
        Mc = M[parent] @ (np.eye(4) if key == "root" else joint(key))
        p = Mc @ np.append(dims.lengths[b] * u, 1.0)
        out[child] = p[:3]
        M[child] = trans(p[:3] - Mc[:3, 3]) @ Mc  # frame at the child's point, same orientation
    return np.array([out[n] for n in POINTS])


def rest_state(tz: float = 2.5, ty: float = 0.0, tx: float = 0.0, arms_out: float = 0.35) -> np.ndarray:
    """Default pose (Figure 6.5): upright, facing the camera, arms slightly abducted. (28,)."""
    x = np.zeros(D)
    x[0:3] = (tx, ty, tz)
    x[DOF["rsho_z"]] = arms_out
    x[DOF["lsho_z"]] = -arms_out
    x[DOF["relb_x"]] = -0.15
    x[DOF["lelb_x"]] = -0.15
    x[DOF["rknee_x"]] = 0.05
    x[DOF["lknee_x"]] = 0.05
    return x


@dataclass(frozen=True)
class BoneSamples:
    """Points sampled along bones at a fixed step (§6.3 depth cue).

    bone : (S,) index of the bone each sample lies on; t : (S,) fraction along the bone;
    suppression : (S,) metres, interpolated from the end points' values.
    """

    bone: np.ndarray
    t: np.ndarray
    suppression: np.ndarray = field(repr=False)


def bone_samples(dims: BodyDims, bones: tuple[int, ...], step: float = 0.06) -> BoneSamples:
    """Sample positions on ``bones`` (indices into :data:`BONES`), about ``step`` metres apart."""
    b_idx, t_all, s_all = [], [], []
    for b in bones:
        n = max(2, int(np.ceil(dims.lengths[b] / step)) + 1)
        t = np.linspace(0.0, 1.0, n)
        if BONES[b][1] == "P":
            t = t[1:]  # the pelvis centre lies inside the body
        pa, pc = PT[BONES[b][1]], PT[BONES[b][2]]
        sa, sc = dims.suppression[pa], dims.suppression[pc]
        b_idx.append(np.full(t.size, b))
        t_all.append(t)
        s_all.append(sa + (sc - sa) * t)
    return BoneSamples(np.concatenate(b_idx), np.concatenate(t_all), np.concatenate(s_all))


_PARENT_IDX = np.array([PT[b[1]] for b in BONES])
_CHILD_IDX = np.array([PT[b[2]] for b in BONES])


def sample_points(P: np.ndarray, s: BoneSamples) -> np.ndarray:
    """Sample points of N particles: P (N, 19, 3) → (N, S, 3) (compiled; :func:`sample_points_np`)."""
    from tracker.kernels import sample_points as _k

    return _k(np.ascontiguousarray(P, float), _PARENT_IDX[s.bone], _CHILD_IDX[s.bone], np.asarray(s.t, float))


def sample_points_np(P: np.ndarray, s: BoneSamples) -> np.ndarray:
    """NumPy reference of :func:`sample_points` (test oracle)."""
    a = P[:, _PARENT_IDX[s.bone]]
    c = P[:, _CHILD_IDX[s.bone]]
    return a + (c - a) * s.t[None, :, None]
