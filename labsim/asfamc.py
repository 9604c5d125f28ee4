"""Real CMU motions: Acclaim ASF/AMC parsing and retargeting onto a virtual subject.

ASF (skeleton) and AMC (motion) as the CMU Graphics Lab MOCAP database publishes them
(``:units length 0.45`` → lengths are in 1/0.45 inch; angles in degrees; 120 fps,
a rate the files do not state). Forward kinematics follows the Acclaim convention:
``L_bone = C · M · C⁻¹`` with ``C`` from the bone's ``axis`` and ``M`` from the AMC
values in the bone's ``dof`` order (rotations composed as ``Rz·Ry·Rx`` for
``axis … XYZ``), ``G_bone = G_parent · L_bone``, and the bone's end at
``start + length · G_bone · direction``.

Retargeting: each of our body nodes takes the *global rotation* of the matching CMU
bone relative to its rest pose, corrected by the fixed rotation that maps our rest
bone direction onto the CMU rest bone direction (``W = A·G·Aᵀ·Q``); our own segment
lengths are kept, the pelvis trajectory is scaled by the hip-height ratio, the feet
are put on the floor, and the start is turned to face the Kinect at the volume centre.

Placement (:func:`place_in_view`): as a lab operator would, the path is put where the
Kinect sees the whole body all along it — turned as little as possible from facing the
camera and shifted; a walk too long to fit toward the camera goes diagonally or across the
view. ``in_view_share`` says which share of the path fits when nothing does.

API
---
``parse_asf(path) -> Asf``, ``parse_amc(path, asf) -> Amc`` (errors name file and line).
``AmcMotion(asf_path, amc_path, subject, rate_hz=120.0)`` with ``.duration_s`` and
``.pose(t_s) -> body.Pose`` (same interface as motions.ScriptedMotion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from labsim import body
from labsim.errors import LabsimError
from labsim.subject import Subject

INCH = 0.0254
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


@dataclass
class Bone:
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray  # degrees
    axis_order: str
    dof: list = field(default_factory=list)
    line: int = 0


@dataclass
class Asf:
    path: Path
    length_scale: float  # multiply ASF lengths by this to get metres
    angle_deg: bool
    root_order: list
    root_axis: str
    bones: dict
    children: dict
    parent: dict


def _err(path, line, msg) -> LabsimError:
    return LabsimError(f"{path}:{line}: {msg}")


def _floats(path, line, toks, n=None) -> list[float]:
    try:
        v = [float(t) for t in toks]
    except ValueError:
        raise _err(path, line, f"expected numbers, got {' '.join(toks)!r}") from None
    bad = next((t for t, x in zip(toks, v) if not abs(x) <= 1e6), None)  # also NaN
    if bad is not None:
        raise _err(
            path,
            line,
            f"value {bad!r} is not a finite number within ±1e6 (an angle in degrees or a "
            "length/position in the file's units); the file is damaged — restore it",
        )
    if n is not None and len(v) != n:
        raise _err(path, line, f"expected {n} numbers, got {len(v)}")
    return v


def parse_asf(path: str | Path) -> Asf:
    """Parse an Acclaim skeleton file; malformed input raises LabsimError naming file:line."""
    path = Path(path)
    try:
        lines = path.read_text(errors="strict").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise LabsimError(f"{path}: cannot read ASF file ({e})") from None
    section = None
    length_unit = 1.0
    angle_deg = True
    root_order: list = []
    root_axis = "XYZ"
    bones: dict = {}
    children: dict = {}
    cur: dict | None = None
    seen = set()
    for ln, raw in enumerate(lines, start=1):
        s = raw.split("#")[0].strip()
        if not s:
            continue
        tok = s.split()
        if tok[0].startswith(":"):
            section = tok[0]
            seen.add(section)
            if section == ":units":
                pass
            continue
        if section == ":units":
            if tok[0] == "length":
                length_unit = _floats(path, ln, tok[1:], 1)[0]
                if length_unit <= 0:
                    raise _err(path, ln, f"length unit must be > 0, got {length_unit}")
            elif tok[0] == "angle":
                angle_deg = tok[1].lower().startswith("deg") if len(tok) > 1 else True
        elif section == ":root":
            if tok[0] == "order":
                root_order = [t.upper() for t in tok[1:]]
            elif tok[0] == "axis":
                root_axis = tok[1].upper() if len(tok) > 1 else "XYZ"
        elif section == ":bonedata":
            if tok[0] == "begin":
                if cur is not None:
                    raise _err(path, ln, "'begin' inside a bone (missing 'end')")
                cur = {"line": ln, "dof": []}
            elif tok[0] == "end":
                if cur is None:
                    raise _err(path, ln, "'end' without 'begin'")
                for k in ("name", "direction", "length"):
                    if k not in cur:
                        raise _err(path, cur["line"], f"bone without '{k}'")
                b = Bone(
                    cur["name"],
                    np.asarray(cur["direction"]),
                    cur["length"],
                    np.asarray(cur.get("axis", [0, 0, 0])),
                    cur.get("axis_order", "XYZ"),
                    cur["dof"],
                    cur["line"],
                )
                if b.name in bones:
                    raise _err(path, ln, f"bone {b.name!r} defined twice")
                bones[b.name] = b
                cur = None
            elif cur is None:
                raise _err(path, ln, f"{tok[0]!r} outside a 'begin … end' bone block")
            elif tok[0] == "name":
                if len(tok) != 2:
                    raise _err(path, ln, "'name' needs exactly one value")
                cur["name"] = tok[1]
            elif tok[0] == "direction":
                cur["direction"] = _floats(path, ln, tok[1:], 3)
            elif tok[0] == "length":
                cur["length"] = _floats(path, ln, tok[1:], 1)[0]
                if cur["length"] < 0:
                    raise _err(path, ln, f"negative bone length {cur['length']}")
            elif tok[0] == "axis":
                cur["axis"] = _floats(path, ln, tok[1:4], 3)
                cur["axis_order"] = tok[4].upper() if len(tok) > 4 else "XYZ"
            elif tok[0] == "dof":
                d = [t.lower() for t in tok[1:]]
                for t in d:
                    if t not in ("rx", "ry", "rz", "tx", "ty", "tz", "l"):
                        raise _err(path, ln, f"unknown dof {t!r} (expected rx ry rz tx ty tz l)")
                cur["dof"] = d
        elif section == ":hierarchy":
            if tok[0] in ("begin", "end"):
                continue
            par = tok[0]
            for c in tok[1:]:
                children.setdefault(par, []).append(c)
    if cur is not None:
        raise _err(path, cur["line"], "bone block not closed with 'end'")
    for sec in (":root", ":bonedata", ":hierarchy"):
        if sec not in seen:
            raise LabsimError(f"{path}: not an ASF skeleton (no {sec} section)")
    parent = {}
    for p, cs in children.items():
        if p != "root" and p not in bones:
            raise LabsimError(f"{path}: hierarchy names bone {p!r} that :bonedata does not define")
        for c in cs:
            if c not in bones:
                raise LabsimError(f"{path}: hierarchy names bone {c!r} that :bonedata does not define")
            parent[c] = p
    if not root_order:
        root_order = ["TX", "TY", "TZ", "RX", "RY", "RZ"]
    return Asf(path, INCH / length_unit, angle_deg, root_order, root_axis, bones, children, parent)


@dataclass
class Amc:
    path: Path
    frames: np.ndarray  # (T,) frame numbers
    values: dict  # bone → (T, ndof) array


def parse_amc(path: str | Path, asf: Asf) -> Amc:
    """Parse an AMC file against its skeleton; bones or value counts that do not match the
    ASF raise LabsimError naming the AMC file:line and the ASF bone."""
    path = Path(path)
    try:
        lines = path.read_text(errors="strict").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise LabsimError(f"{path}: cannot read AMC file ({e})") from None
    ndof = {b.name: len(b.dof) for b in asf.bones.values()}
    ndof["root"] = len(asf.root_order)
    frames: list[int] = []
    rows: list[dict] = []
    cur: dict | None = None
    for ln, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s or s.startswith("#") or s.startswith(":"):
            continue
        tok = s.split()
        if len(tok) == 1 and tok[0].isdigit():
            cur = {}
            frames.append(int(tok[0]))
            rows.append(cur)
            continue
        if cur is None:
            raise _err(path, ln, f"data before the first frame number: {s[:40]!r}")
        name = tok[0]
        if name not in ndof:
            raise _err(path, ln, f"bone {name!r} is not in the skeleton {asf.path.name} (AMC does not match its ASF)")
        v = _floats(path, ln, tok[1:])
        if len(v) != ndof[name]:
            where = f"{asf.path.name}:{asf.bones[name].line}" if name in asf.bones else f"{asf.path.name} :root order"
            raise _err(
                path,
                ln,
                f"bone {name!r} has {len(v)} values but {where} declares {ndof[name]} dof (AMC does not match its ASF)",
            )
        cur[name] = v
    if not frames:
        raise LabsimError(f"{path}: no frames (expected a frame number line followed by 'bone values' lines)")
    if np.any(np.diff(frames) != 1):
        i = int(np.argmax(np.diff(frames) != 1))
        raise LabsimError(f"{path}: frame numbers not consecutive ({frames[i]} then {frames[i + 1]})")
    values = {}
    for name in {n for r in rows for n in r}:
        arr = np.zeros((len(rows), ndof[name]))
        for i, r in enumerate(rows):
            if name in r:
                arr[i] = r[name]
        values[name] = arr
    if "root" not in values:
        raise LabsimError(f"{path}: no 'root' lines")
    return Amc(path, np.asarray(frames), values)


def _euler(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """(T, 3) angles about x, y, z (degrees) → (T, 3, 3); order 'XYZ' means R = Rz·Ry·Rx."""
    a = np.radians(angles_deg)
    R = {"X": body.rot_x(a[:, 0]), "Y": body.rot_y(a[:, 1]), "Z": body.rot_z(a[:, 2])}
    M = np.broadcast_to(np.eye(3), (a.shape[0], 3, 3)).copy()
    for ax in order:  # first listed axis applied first
        M = R[ax] @ M
    return M


def global_rotations(asf: Asf, amc: Amc) -> tuple[dict, np.ndarray]:
    """CMU global bone rotations {bone: (T, 3, 3)} and root positions (T, 3) metres (CMU axes)."""
    T = len(amc.frames)
    G: dict = {}
    root = amc.values["root"]
    rix = {k: i for i, k in enumerate(asf.root_order)}
    rot = np.zeros((T, 3))
    pos = np.zeros((T, 3))
    for i, ax in enumerate("XYZ"):
        if f"R{ax}" in rix:
            rot[:, i] = root[:, rix[f"R{ax}"]]
        if f"T{ax}" in rix:
            pos[:, i] = root[:, rix[f"T{ax}"]]
    G["root"] = _euler(rot, asf.root_axis)
    order = []
    stack = ["root"]
    while stack:
        n = stack.pop(0)
        for c in asf.children.get(n, []):
            order.append(c)
            stack.append(c)
    for name in order:
        b = asf.bones[name]
        C = _euler(b.axis[None].astype(float), b.axis_order)[0]
        vals = amc.values.get(name)
        ang = np.zeros((T, 3))
        if vals is not None:
            for j, d in enumerate(b.dof):
                if d in ("rx", "ry", "rz"):
                    ang[:, "xyz".index(d[1])] = vals[:, j]
        M = _euler(ang, b.axis_order)
        L = C @ M @ C.T
        G[name] = G[asf.parent[name]] @ L
    return G, pos * asf.length_scale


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


#: where the pelvis may go: the room less a strip before the walls and the furniture at the back
#: corners (labsim.scene), metres in the MOCAP world frame (z up, the Kinect at y ≈ −3 m)
FLOOR_X = (-1.9, 1.9)
FLOOR_Y = (-2.2, 0.9)
FURNITURE_FRONT_Y = 0.2  # pelvis y limit where |x| > FURNITURE_X (desk left, cabinet right)
FURNITURE_X = 1.0
#: Kinect v1 depth range used for placement (m along the optical axis) and image margin (px)
DEPTH_RANGE = (0.8, 4.0)
IMAGE_MARGIN_PX = 8.0
_GRID = 0.1


def _body_extent(subject: Subject, W: np.ndarray, root: np.ndarray) -> np.ndarray:
    """The body's envelope over the clip: (V, 3) vertices of a convex hull, metres.

    W (T, nodes, 3, 3), root (T, 3). x, y relative to the pelvis, z the height above the
    floor (the lowest node of each frame is a foot, which ``pose`` puts on the floor). Every
    node of every frame, grown by a 0.12 m surface margin (limb and head radii) along ±x,
    ±y, +z, lies inside the hull.
    """
    from scipy.spatial import ConvexHull

    step = max(1, len(root) // 100)
    P = body.fk_world(subject, W[::step], root[::step]).P
    o = P.copy()
    o[:, :, :2] -= root[::step, None, :2]
    o[:, :, 2] -= P[:, :, 2].min(axis=1, keepdims=True) - subject.foot_r
    o = o.reshape(-1, 3)
    g = 0.12
    pts = np.concatenate([o + d for d in ((g, 0, 0), (-g, 0, 0), (0, g, 0), (0, -g, 0), (0, 0, g), (0, 0, 0))])
    pts[:, 2] = np.maximum(pts[:, 2], 0.0)
    return pts[ConvexHull(pts).vertices]


def _view_map(extent: np.ndarray, optics=None, T_world_camera=None):
    """Boolean map over the floor grid: a pelvis at the cell keeps the whole body in view.

    extent : (V, 3) envelope from :func:`_body_extent` (already turned); all its vertices
    must project inside the image (``IMAGE_MARGIN_PX``) within ``DEPTH_RANGE`` (the view is
    convex, so then the whole envelope is in view); the cell must lie on the free floor
    (``FLOOR_X``, ``FLOOR_Y``, in front of the furniture). Returns (map (ny, nx), x
    coordinates (nx,), y coordinates (ny,)).
    """
    from labsim.optics import DEFAULT_T_WORLD_CAMERA, Optics

    opt = optics or Optics()
    T = T_world_camera or DEFAULT_T_WORLD_CAMERA
    xs = np.arange(-2.5, 2.5 + 1e-9, _GRID)
    ys = np.arange(-2.5, 1.2 + 1e-9, _GRID)
    X, Y = np.meshgrid(xs, ys)
    ok = (X >= FLOOR_X[0]) & (X <= FLOOR_X[1]) & (Y >= FLOOR_Y[0]) & (Y <= FLOOR_Y[1])
    ok &= ~((np.abs(X) > FURNITURE_X) & (Y > FURNITURE_FRONT_Y))
    iy, ix = np.nonzero(ok)
    R = np.asarray(T.R, float)
    t = np.asarray(T.t, float) / 1000.0
    pw = np.empty((iy.size, len(extent), 3))
    pw[..., 0] = X[iy, ix][:, None] + extent[None, :, 0]
    pw[..., 1] = Y[iy, ix][:, None] + extent[None, :, 1]
    pw[..., 2] = extent[None, :, 2]
    pc = (pw - t) @ R  # world → camera (R columns: camera axes in world)
    uv = opt.project(pc)
    m = IMAGE_MARGIN_PX
    with np.errstate(invalid="ignore"):
        good = (
            (uv[..., 0] >= m)
            & (uv[..., 0] <= opt.width - 1 - m)
            & (uv[..., 1] >= m)
            & (uv[..., 1] <= opt.height - 1 - m)
            & (pc[..., 2] >= DEPTH_RANGE[0])
            & (pc[..., 2] <= DEPTH_RANGE[1])
        )
    ok[iy, ix] = good.all(axis=1)
    return ok, xs, ys


def place_in_view(
    path_xy: np.ndarray, extent: np.ndarray, optics=None, T_world_camera=None
) -> tuple[int, np.ndarray, float]:
    """Turn and shift a pelvis path so that the Kinect sees the whole body all along it.

    path_xy : (T, 2) pelvis path (m), facing the camera at the start. extent : (S, 3) body
    envelope from :func:`_body_extent`. Turns of 0°, ±5°, … ±90° are tried in that order (the least
    turn first; a long walk toward the camera goes diagonally or across the view); for each,
    the shifts that keep every path point on the view map (:func:`_view_map`) are found by a
    binary erosion of the map with the rasterised path; the first turn with any is kept, and
    its shift nearest to centring the path at the origin (the volume centre the Kinect looks
    at) among those at least 0.1 m inside the allowed region. If no turn fits (a path longer
    than the view), the turn and shift that keep the largest share of the path's samples
    (time, not distance) in view are used.

    Returns (turn in degrees, shift (2,) m, share of path points with the whole body in view).
    """
    from scipy import ndimage

    xy = np.asarray(path_xy, float)
    best = (-1.0, 0, np.zeros(2))
    for deg in [0] + [s * d for d in range(5, 91, 5) for s in (1, -1)]:
        a = math.radians(deg)
        Rz = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        env = np.asarray(extent, float).copy()
        env[:, :2] = env[:, :2] @ Rz.T
        ok, xs, ys = _view_map(env, optics, T_world_camera)
        dist = ndimage.distance_transform_edt(ok) * _GRID
        p = xy @ Rz.T
        c = 0.5 * (p.max(axis=0) + p.min(axis=0))
        p = p - c
        # path as a structuring element on the grid (cells relative to the path centre)
        cells = np.rint(p / _GRID).astype(int)
        r = np.abs(cells).max(axis=0)
        cnt_se = np.zeros((2 * r[1] + 1, 2 * r[0] + 1), np.int64)
        np.add.at(cnt_se, (cells[:, 1] + r[1], cells[:, 0] + r[0]), 1)
        se = cnt_se > 0
        feas = ndimage.binary_erosion(ok, structure=se, border_value=0)
        if feas.any():
            good = feas & (ndimage.binary_erosion(dist >= min(0.1, dist.max()), structure=se, border_value=0))
            cand = good if good.any() else feas
            iy, ix = np.nonzero(cand)
            k = int(np.argmin(xs[ix] ** 2 + ys[iy] ** 2))
            return deg, np.array([xs[ix[k]], ys[iy[k]]]) - c, 1.0
        # share of the path in view for the best shift (correlation count)
        cnt = ndimage.correlate(ok.astype(np.int64), cnt_se, mode="constant", cval=0)
        iy, ix = np.unravel_index(int(np.argmax(cnt)), cnt.shape)
        share = cnt[iy, ix] / len(cells)
        if share > best[0]:
            best = (float(share), deg, np.array([xs[ix], ys[iy]]) - c)
    share, deg, shift = best
    return deg, shift, share


def view_share_warning(motion: str, share: float, turned_deg: float) -> str | None:
    """Warning text for a CMU path only part of which keeps the whole body in view (share < 1), else None."""
    if not share < 1.0:
        return None
    pct = min(99, int(round(100.0 * share)))
    return (
        f"CMU path {motion}: only {pct} % of the path keeps the whole body in the Kinect's view; the best "
        f"placement found (turned {turned_deg:g}°) leaves body parts outside the image or the depth range for "
        f"the rest (a path longer than the view: choose a shorter motion for full-body frames)"
    )


class AmcMotion:
    """A CMU motion retargeted onto ``subject`` (see module docstring)."""

    def __init__(self, asf_path: str | Path, amc_path: str | Path, subject: Subject, rate_hz: float = 120.0):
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
                Wn[:, body.IDX[n]] = Wn[:, body.IDX[body.PARENT[n]]]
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
        # place the path where the Kinect sees the whole body, as a lab operator would
        # (:func:`place_in_view`): turned as little as possible from facing the camera
        ext = _body_extent(subject, Wn, root)
        deg, shift, share = place_in_view(root[:, :2], ext)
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
