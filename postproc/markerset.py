"""Marker sets: which markers define each of the 14 ground-truth joints (thesis §6.4.2, Table 6.4).

Each joint centre is the mid-point of its markers (the thesis places two per joint:
front/back or medial/lateral). The neck (N) has no pair in the thesis' list: it is the
mid-point of the shoulder centres, or of a marker pair (STRN/C7) when the set has one
(../shared/ARCHITECTURE.md, joint set).

Built-in sets: ``thesis26`` (26 markers, neck from the shoulders) and ``thesis28``
(+ STRN, C7). Names: ``HEADF HEADB``, ``<R|L>SHOF/SHOB``, ``ELBM/ELBL``, ``WRIM/WRIL``,
``HIPF/HIPB``, ``KNEM/KNEL``, ``ANKM/ANKL`` (docs/postproc.md). A lab with other names
writes a YAML file::

    name: mylab
    joints: {H: [HeadFront, HeadBack], RS: [RShoA, RShoP], ...}   # 13 or 14 joints
    neck: shoulders            # or [STRN, C7] (then N need not be in joints)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from capture.jointset import JOINTS
from postproc.errors import MarkerSetError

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

#: Bones of the simplified skeleton (thesis §6.2) between the 14 joints; "P" is the pelvis
#: centre (mid-point of RH and LH, the skeleton's root).
BONES = (
    ("P", "RH"),
    ("P", "LH"),
    ("P", "N"),
    ("N", "H"),
    ("N", "RS"),
    ("N", "LS"),
    ("RS", "RE"),
    ("RE", "RW"),
    ("LS", "LE"),
    ("LE", "LW"),
    ("RH", "RK"),
    ("RK", "RA"),
    ("LH", "LK"),
    ("LK", "LA"),
)


@dataclass(frozen=True)
class MarkerSet:
    """Joint → markers whose mid-point is the joint centre; how the neck is derived.

    joints : tuple of (joint, tuple of marker names), the joints in :data:`JOINTS` order
        except N when ``neck == 'shoulders'``.
    neck : 'shoulders' or a tuple of marker names.
    """

    name: str
    joints: tuple[tuple[str, tuple[str, ...]], ...]
    neck: str | tuple[str, ...] = "shoulders"

    @property
    def markers(self) -> tuple[str, ...]:
        out: list[str] = []
        for _, ms in self.joints:
            out += [m for m in ms if m not in out]
        if not isinstance(self.neck, str):
            out += [m for m in self.neck if m not in out]
        return tuple(out)

    def pairs(self) -> dict[str, tuple[str, ...]]:
        return dict(self.joints)

    def missing(self, labels: tuple[str, ...] | list[str]) -> list[str]:
        have = set(labels)
        return [m for m in self.markers if m not in have]

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "joints": {j: list(m) for j, m in self.joints},
            "neck": self.neck if isinstance(self.neck, str) else list(self.neck),
        }


THESIS26 = MarkerSet("thesis26", tuple((j, _PAIRS[j]) for j in JOINTS if j != "N"), "shoulders")
THESIS28 = MarkerSet("thesis28", tuple((j, _PAIRS[j]) for j in JOINTS if j != "N"), ("STRN", "C7"))
BUILTIN = {"thesis26": THESIS26, "thesis28": THESIS28}


def load_markerset(path: str | Path) -> MarkerSet:
    """Read a marker-set YAML file (see module docstring)."""
    import yaml

    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise MarkerSetError(f"{path}: cannot read the marker-set file ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("joints"), dict):
        raise MarkerSetError(f"{path}: a marker-set file needs a 'joints' mapping (joint: [marker, marker])")
    neck = doc.get("neck", "shoulders")
    joints = []
    for j in JOINTS:
        if j == "N" and neck == "shoulders":
            continue
        if j == "N" and j not in doc["joints"]:
            continue
        ms = doc["joints"].get(j)
        if not ms or not isinstance(ms, list):
            raise MarkerSetError(f"{path}: joint {j} has no marker list")
        joints.append((j, tuple(str(m) for m in ms)))
    unknown = sorted(set(doc["joints"]) - set(JOINTS))
    if unknown:
        raise MarkerSetError(f"{path}: unknown joints {unknown}; kinlab's joints are {list(JOINTS)}")
    if neck != "shoulders" and not (isinstance(neck, list) and neck):
        raise MarkerSetError(f"{path}: 'neck' must be 'shoulders' or a list of markers, got {neck!r}")
    return MarkerSet(
        str(doc.get("name", path.stem)),
        tuple(joints),
        "shoulders" if neck == "shoulders" else tuple(str(m) for m in neck),
    )


def choose_markerset(
    labels: tuple[str, ...] | list[str], source: str = "", markerset: MarkerSet | None = None
) -> MarkerSet:
    """The marker set to use for ``labels``: the given one, else the first built-in that fits.

    Raises :class:`MarkerSetError` naming the missing markers.
    """
    cands = [markerset] if markerset is not None else [THESIS28, THESIS26]
    for ms in cands:
        if not ms.missing(labels):
            return ms
    ms = cands[-1]
    miss = ms.missing(labels)
    where = f"{source}: " if source else ""
    raise MarkerSetError(
        f"{where}the marker set lacks {len(miss)} of the joint markers of '{ms.name}': {', '.join(miss)}; "
        f"rename them in the MOCAP software or pass --markerset FILE mapping joints to your marker names"
    )


def joint_centres(positions: np.ndarray, labels: tuple[str, ...], ms: MarkerSet) -> np.ndarray:
    """(T, 14, 3) joint centres in :data:`JOINTS` order: mid-points of each joint's markers.

    positions : (T, K, 3) mm, NaN missing; a joint is NaN when any of its markers is missing.
    """
    idx = {n: i for i, n in enumerate(labels)}
    T = positions.shape[0]
    out = np.full((T, len(JOINTS), 3), np.nan)
    pairs = ms.pairs()
    for j, name in enumerate(JOINTS):
        if name == "N":
            continue
        out[:, j] = positions[:, [idx[m] for m in pairs[name]]].mean(axis=1)
    n = JOINTS.index("N")
    if isinstance(ms.neck, str):
        out[:, n] = 0.5 * (out[:, JOINTS.index("RS")] + out[:, JOINTS.index("LS")])
    else:
        out[:, n] = positions[:, [idx[m] for m in ms.neck]].mean(axis=1)
    return out


def joint_markers(ms: MarkerSet) -> dict[str, tuple[str, ...]]:
    """Joint → the markers its centre depends on (the neck's: the shoulders' four when derived)."""
    p = ms.pairs()
    out = {j: p[j] for j in JOINTS if j != "N"}
    out["N"] = (p["RS"] + p["LS"]) if isinstance(ms.neck, str) else tuple(ms.neck)
    return {j: out[j] for j in JOINTS}
