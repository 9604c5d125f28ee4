"""Virtual subjects: body dimensions and motion style (thesis §6.4.3: 5 subjects, 3 male S1 S2 S4, 2 female S3 S5).

A subject is a height plus anthropometric segment lengths (fractions of height after
Drillis & Contini / Winter, *Biomechanics and Motor Control of Human Movement*,
Table 4.1) and girths (capsule/ellipsoid radii), all overridable; plus a motion style
(speed and amplitude factors) that makes the same scripted motion differ per person.

API
---
``Subject`` (frozen dataclass; lengths in metres). ``Subject.from_height(name, sex, height_m, girth=1.0, **overrides)``.
``get_subject(name_or_subject)`` — ``'S1'…'S5'`` or a ``Subject``; unknown names raise LabsimError.
``load_subject_yaml(path)`` — a custom subject::

    name: P7
    sex: female            # male | female
    height_m: 1.64
    girth: 1.1             # optional, scales all radii (default 1.0)
    speed: 0.9             # optional motion style
    amplitude: 1.05
    lengths: {thigh: 0.41} # optional overrides of any length field
    radii: {upper_arm: 0.05}

"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from labsim.errors import LabsimError

LENGTH_FIELDS = (
    "ankle_height",
    "shank",
    "thigh",
    "hip_width",
    "lumbar",
    "thoracic",
    "shoulder_width",
    "neck",
    "head_centre",
    "upper_arm",
    "forearm",
    "hand",
    "foot_forward",
    "heel_back",
)
RADIUS_FIELDS = (
    "head_x",
    "head_y",
    "head_z",
    "neck_r",
    "chest_x",
    "chest_y",
    "abdomen_x",
    "abdomen_y",
    "pelvis_x",
    "pelvis_y",
    "upper_arm_r",
    "forearm_r",
    "hand_r",
    "thigh_r",
    "shank_r",
    "foot_r",
    "shoulder_r",
    "elbow_r",
    "wrist_r",
    "knee_r",
    "ankle_r",
)


@dataclass(frozen=True)
class Subject:
    """Body dimensions (metres) and motion style of one subject.

    Lengths are joint-centre to joint-centre; radii are half-widths of the body
    primitives (capsules, ellipsoids) and of the joints where markers sit.
    """

    name: str
    sex: str
    height: float
    # lengths
    ankle_height: float
    shank: float
    thigh: float
    hip_width: float
    lumbar: float
    thoracic: float
    shoulder_width: float
    neck: float
    head_centre: float
    upper_arm: float
    forearm: float
    hand: float
    foot_forward: float
    heel_back: float
    # radii
    head_x: float
    head_y: float
    head_z: float
    neck_r: float
    chest_x: float
    chest_y: float
    abdomen_x: float
    abdomen_y: float
    pelvis_x: float
    pelvis_y: float
    upper_arm_r: float
    forearm_r: float
    hand_r: float
    thigh_r: float
    shank_r: float
    foot_r: float
    shoulder_r: float
    elbow_r: float
    wrist_r: float
    knee_r: float
    ankle_r: float
    # style
    speed: float = 1.0
    amplitude: float = 1.0
    shirt_rgb: tuple[int, int, int] = (60, 110, 170)
    trousers_rgb: tuple[int, int, int] = (40, 45, 70)
    skin_rgb: tuple[int, int, int] = (205, 160, 130)
    hair_rgb: tuple[int, int, int] = (45, 30, 20)

    def __post_init__(self) -> None:
        if self.sex not in ("male", "female"):
            raise LabsimError(f"subject {self.name}: sex must be 'male' or 'female', got {self.sex!r}")
        if not (1.2 <= self.height <= 2.3):
            raise LabsimError(f"subject {self.name}: height_m must be within 1.2–2.3 m, got {self.height}")
        for f in LENGTH_FIELDS + RADIUS_FIELDS:
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v < 1.5):
                raise LabsimError(f"subject {self.name}: {f} must be a length in metres within (0, 1.5), got {v!r}")
        if not (0.3 <= self.speed <= 3.0) or not (0.3 <= self.amplitude <= 1.5):
            raise LabsimError(
                f"subject {self.name}: speed must be in [0.3, 3] and amplitude in [0.3, 1.5], "
                f"got {self.speed}, {self.amplitude}"
            )

    @property
    def hip_height(self) -> float:
        """Hip joint centre height above the floor when standing straight (m)."""
        return self.ankle_height + self.shank + self.thigh

    @classmethod
    def from_height(cls, name: str, sex: str, height_m: float, girth: float = 1.0, **kw) -> Subject:
        """Anthropometric defaults scaled by height; ``girth`` scales radii; ``kw`` overrides fields."""
        H = float(height_m)
        if not (1.2 <= H <= 2.3):
            raise LabsimError(f"subject {name}: height_m must be within 1.2–2.3 m, got {height_m}")
        if not (0.5 <= girth <= 2.0):
            raise LabsimError(f"subject {name}: girth must be within 0.5–2.0, got {girth}")
        f = sex == "female"
        s = H / 1.75
        g = girth * s
        L = dict(
            ankle_height=0.039 * H,
            shank=0.246 * H,
            thigh=0.245 * H,
            hip_width=(0.105 if f else 0.097) * H,
            lumbar=0.075 * H,
            thoracic=0.213 * H - 0.0,
            shoulder_width=(0.19 if f else 0.205) * H,
            neck=0.052 * H,
            head_centre=0.058 * H,
            upper_arm=0.186 * H,
            forearm=0.146 * H,
            hand=0.105 * H,
            foot_forward=0.115 * H,
            heel_back=0.03 * H,
        )
        # torso: hip centre (0.530 H) + lumbar + thoracic = shoulder level (0.818 H)
        L["thoracic"] = 0.818 * H - 0.530 * H - L["lumbar"]
        R = dict(
            head_x=0.076 * s,
            head_y=0.095 * s,
            head_z=0.112 * s,
            neck_r=0.055 * g,
            chest_x=(0.150 if f else 0.165) * g,
            chest_y=(0.105 if f else 0.110) * g,
            abdomen_x=(0.135 if f else 0.140) * g,
            abdomen_y=0.100 * g,
            pelvis_x=(0.175 if f else 0.165) * g,
            pelvis_y=0.105 * g,
            upper_arm_r=(0.042 if f else 0.047) * g,
            forearm_r=(0.033 if f else 0.037) * g,
            hand_r=0.028 * g,
            thigh_r=(0.078 if f else 0.075) * g,
            shank_r=0.050 * g,
            foot_r=0.035 * s,
            shoulder_r=0.055 * g,
            elbow_r=0.036 * g,
            wrist_r=0.027 * g,
            knee_r=0.050 * g,
            ankle_r=0.034 * s,
        )
        args: dict[str, Any] = dict(name=name, sex=sex, height=H, **L, **R)
        args.update(kw)
        return cls(**args)

    def to_dict(self) -> dict:
        return asdict(self)


_DEFAULTS = {
    "S1": dict(
        sex="male",
        height_m=1.78,
        girth=1.0,
        speed=1.0,
        amplitude=1.0,
        shirt_rgb=(60, 110, 170),
        trousers_rgb=(40, 45, 70),
    ),
    "S2": dict(
        sex="male",
        height_m=1.70,
        girth=1.18,
        speed=0.88,
        amplitude=0.9,
        shirt_rgb=(170, 60, 55),
        trousers_rgb=(30, 30, 35),
        skin_rgb=(180, 135, 105),
    ),
    "S3": dict(
        sex="female",
        height_m=1.62,
        girth=0.95,
        speed=1.1,
        amplitude=1.05,
        shirt_rgb=(200, 190, 80),
        trousers_rgb=(50, 60, 110),
        hair_rgb=(90, 60, 30),
    ),
    "S4": dict(
        sex="male",
        height_m=1.86,
        girth=0.9,
        speed=1.0,
        amplitude=1.1,
        shirt_rgb=(70, 140, 80),
        trousers_rgb=(90, 80, 70),
        skin_rgb=(120, 85, 60),
        hair_rgb=(20, 15, 10),
    ),
    "S5": dict(
        sex="female",
        height_m=1.68,
        girth=1.06,
        speed=1.05,
        amplitude=0.95,
        shirt_rgb=(150, 80, 160),
        trousers_rgb=(25, 25, 30),
        hair_rgb=(160, 120, 60),
    ),
}
SUBJECT_NAMES = tuple(_DEFAULTS)


def _build(name: str, spec: dict) -> Subject:
    spec = dict(spec)
    sex, H, girth = spec.pop("sex"), spec.pop("height_m"), spec.pop("girth", 1.0)
    for k in ("shirt_rgb", "trousers_rgb", "skin_rgb", "hair_rgb"):
        if k in spec:
            spec[k] = tuple(int(c) for c in spec[k])
            if len(spec[k]) != 3 or not all(0 <= c <= 255 for c in spec[k]):
                raise LabsimError(f"subject {name}: {k} must be three integers 0–255, got {list(spec[k])}")
    return Subject.from_height(name, sex, H, girth, **spec)


def get_subject(subject: str | Subject) -> Subject:
    """``'S1'…'S5'`` (case-insensitive) or a Subject (returned as is)."""
    if isinstance(subject, Subject):
        return subject
    key = str(subject).upper()
    if key not in _DEFAULTS:
        raise LabsimError(
            f"unknown subject {subject!r}: choose one of {', '.join(SUBJECT_NAMES)} or give a subject YAML file"
        )
    return _build(key, _DEFAULTS[key])


def load_subject_yaml(path: str | Path) -> Subject:
    """A custom subject from YAML (format in the module docstring); errors name the file and key."""
    import yaml

    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_bytes().decode("utf-8"))
    except OSError as e:
        raise LabsimError(f"{path}: cannot read subject file ({e})") from None
    except UnicodeDecodeError as e:
        raise LabsimError(f"{path}: not UTF-8 text (byte {e.start}); save the subject file as UTF-8") from None
    except yaml.YAMLError as e:
        raise LabsimError(f"{path}: not valid YAML ({e})") from None
    if not isinstance(doc, dict):
        raise LabsimError(f"{path}: a subject file must be a mapping with name, sex, height_m")
    known = {
        "name",
        "sex",
        "height_m",
        "girth",
        "speed",
        "amplitude",
        "lengths",
        "radii",
        "shirt_rgb",
        "trousers_rgb",
        "skin_rgb",
        "hair_rgb",
    }
    for k in doc:
        if k not in known:
            raise LabsimError(f"{path}: unknown key {k!r} (known: {', '.join(sorted(known))})")
    for k in ("name", "sex", "height_m"):
        if k not in doc:
            raise LabsimError(f"{path}: missing key {k!r}")
    spec = {k: v for k, v in doc.items() if k not in ("name", "lengths", "radii")}
    for group, allowed in (("lengths", LENGTH_FIELDS), ("radii", RADIUS_FIELDS)):
        if not isinstance(doc.get(group) or {}, dict):  # e.g. a file cut inside the group ("lengths:\n  th")
            raise LabsimError(
                f"{path}: {group} must be a mapping of field: metres ({', '.join(allowed)}), got "
                f"{doc[group]!r}; fix or restore the subject file"
            )
        for k, v in (doc.get(group) or {}).items():
            if k not in allowed:
                raise LabsimError(f"{path}: {group}.{k} is not a known field (known: {', '.join(allowed)})")
            spec[k] = v
    for k in ("height_m", "girth", "speed", "amplitude", *LENGTH_FIELDS, *RADIUS_FIELDS):
        if k in spec and not (isinstance(spec[k], (int, float)) and not isinstance(spec[k], bool)):
            raise LabsimError(f"{path}: {k} must be a number, got {spec[k]!r}")
    try:
        spec["height_m"] = float(spec["height_m"])
        return _build(str(doc["name"]), spec)
    except LabsimError as e:
        raise LabsimError(f"{path}: {e}") from None
    except (TypeError, ValueError, OverflowError) as e:
        raise LabsimError(f"{path}: bad value ({e})") from None


def with_overrides(s: Subject, **kw) -> Subject:
    """A copy of ``s`` with some fields replaced (validated)."""
    names = {f.name for f in fields(Subject)}
    for k in kw:
        if k not in names:
            raise LabsimError(f"subject: unknown field {k!r}")
    return replace(s, **kw)
