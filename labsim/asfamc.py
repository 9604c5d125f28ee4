"""Acclaim ASF/AMC, as the CMU Graphics Lab MOCAP database publishes them: parsing and forward kinematics.

ASF (skeleton) and AMC (motion) (``:units length 0.45`` → lengths are in 1/0.45 inch; angles in
degrees; 120 fps, a rate the files do not state). Forward kinematics follows the Acclaim convention:
``L_bone = C · M · C⁻¹`` with ``C`` from the bone's ``axis`` and ``M`` from the AMC values in the
bone's ``dof`` order (rotations composed as ``Rz·Ry·Rx`` for ``axis … XYZ``), ``G_bone = G_parent ·
L_bone``, and the bone's end at ``start + length · G_bone · direction``.

The motion retargeted onto a virtual subject is :class:`labsim.retarget.AmcMotion`; where its path
is put in the Kinect's view, :mod:`labsim.viewplacement`.

API
---
``parse_asf(path) -> Asf``, ``parse_amc(path, asf) -> Amc`` (errors name file and line),
``global_rotations(asf, amc) -> ({bone: (T, 3, 3)}, (T, 3) root positions, m)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from labsim import body
from labsim.errors import LabsimError

INCH = 0.0254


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
                root_axis = _order(path, ln, tok[1] if len(tok) > 1 else "XYZ")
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
                if len(tok) not in (4, 5):  # a split number ('-6.5 583e-016') shifted the order into the angles
                    raise _err(path, ln, f"'axis' needs three angles and an order like XYZ, got {len(tok) - 1} values")
                cur["axis"] = _floats(path, ln, tok[1:4], 3)
                cur["axis_order"] = _order(path, ln, tok[4] if len(tok) > 4 else "XYZ")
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
    parent: dict[str, str] = {}
    for p, cs in children.items():
        if p != "root" and p not in bones:
            raise LabsimError(f"{path}: hierarchy names bone {p!r} that :bonedata does not define")
        for c in cs:
            if c not in bones:
                raise LabsimError(f"{path}: hierarchy names bone {c!r} that :bonedata does not define")
            if c in parent:
                raise LabsimError(f"{path}: hierarchy gives bone {c!r} two parents ({parent[c]!r}, {p!r})")
            parent[c] = p
    reached, todo = set(), ["root"]
    while todo:  # every bone hangs from root (a dropped hierarchy line leaves bones without a place)
        for c in children.get(todo.pop(), []):
            if c not in reached:
                reached.add(c)
                todo.append(c)
    loose = [b for b in bones if b not in reached]
    if loose:
        raise LabsimError(
            f"{path}: bone(s) {', '.join(loose[:5])}{' …' if len(loose) > 5 else ''} defined in :bonedata are not "
            "connected to root by the :hierarchy section (a line of it missing?); fix or re-export the skeleton"
        )
    if not root_order:
        root_order = ["TX", "TY", "TZ", "RX", "RY", "RZ"]
    return Asf(path, INCH / length_unit, angle_deg, root_order, root_axis, bones, children, parent)


def _order(path: Path, ln: int, tok: str) -> str:
    """An Euler axis order (a permutation of XYZ)."""
    if sorted(tok.upper()) != ["X", "Y", "Z"]:
        raise _err(path, ln, f"axis order {tok!r} is not a permutation of XYZ")
    return tok.upper()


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
