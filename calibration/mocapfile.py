"""A minimal reader of a MOCAP TRC export of a static calibration board.

Motion Analysis TRC text (tab separated): line 1 ``PathFileType``, line 2/3 the
header table (DataRate, NumFrames, NumMarkers, Units, …), line 4 marker names,
line 5 ``X1 Y1 Z1 …``, then ``Frame#  Time  x y z …`` rows; empty field = missing.
The full readers (TRC, C3D, cleaning) are postproc's, which calibration may not
import (arrows point right); this one reads just what a board run needs. A later
consolidation into ``capture`` is possible.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.errors import InputError


@dataclass(frozen=True)
class MocapRecording:
    """Marker trajectories of a MOCAP export.

    Attributes
    ----------
    names : tuple of C column names.
    xyz : (T, C, 3) float, millimetres, MOCAP world frame, NaN = missing.
    rate_hz : float
    source : str
    """

    names: tuple[str, ...]
    xyz: np.ndarray
    rate_hz: float
    source: str


def read_trc(path: str | Path) -> MocapRecording:
    """Read a TRC file; errors name the file and line."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"MOCAP file {p} not found; give the board run's export with --mocap")
    lines = p.read_text(errors="replace").splitlines()
    if len(lines) < 6 or not lines[0].startswith("PathFileType"):
        raise InputError(f"{p}:1: not a TRC file (the first line must start with 'PathFileType')")
    hdr = dict(zip(lines[1].split("\t"), lines[2].split("\t")))
    try:
        rate = float(hdr["DataRate"])
        n_markers = int(hdr["NumMarkers"])
        units = hdr.get("Units", "mm").strip()
    except (KeyError, ValueError):
        raise InputError(f"{p}:3: bad TRC header (needs DataRate, NumMarkers, Units)") from None
    scale = {"mm": 1.0, "m": 1000.0, "cm": 10.0}.get(units)
    if scale is None:
        raise InputError(f"{p}:3: unknown Units '{units}' (mm, cm or m)")
    names = tuple(c.strip() for c in lines[3].split("\t")[2:] if c.strip())
    if len(names) != n_markers:
        raise InputError(f"{p}:4: {len(names)} marker names but NumMarkers = {n_markers}")
    rows = []
    for ln, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        cells = line.split("\t")
        cells += [""] * (2 + 3 * n_markers - len(cells))
        try:
            rows.append([float(c) if c.strip() else np.nan for c in cells[2 : 2 + 3 * n_markers]])
        except ValueError:
            raise InputError(f"{p}:{ln}: not a number in a data row") from None
    if not rows:
        raise InputError(f"{p}: the TRC file has no data rows")
    xyz = np.asarray(rows, dtype=float).reshape(len(rows), n_markers, 3) * scale
    return MocapRecording(names, xyz, rate, str(p))


def read_mocap(path: str | Path) -> MocapRecording:
    """Read a TRC (here) or C3D (through ezc3d) board run."""
    p = Path(path)
    if p.suffix.lower() == ".c3d":
        if not p.is_file():
            raise InputError(f"MOCAP file {p} not found")
        import ezc3d

        try:
            c = ezc3d.c3d(str(p))
        except Exception as exc:  # ezc3d raises plain RuntimeError/IOError
            raise InputError(f"{p}: not a readable C3D file ({exc})") from None
        pts = c["data"]["points"][:3]  # (3, C, T)
        names = tuple(c["parameters"]["POINT"]["LABELS"]["value"])
        units = c["parameters"]["POINT"].get("UNITS", {}).get("value", ["mm"])[0]
        scale = {"mm": 1.0, "m": 1000.0, "cm": 10.0}.get(str(units).strip(), 1.0)
        rate = float(c["parameters"]["POINT"]["RATE"]["value"][0])
        return MocapRecording(names, np.transpose(pts, (2, 1, 0)) * scale, rate, str(p))
    return read_trc(p)


def find_mocap(session_dir: Path) -> Path:
    """The MOCAP export beside a session (``mocap.trc`` or ``mocap.c3d``); InputError if none."""
    for name in ("mocap.trc", "mocap.c3d"):
        if (Path(session_dir) / name).is_file():
            return Path(session_dir) / name
    raise InputError(f"no --mocap given and no mocap.trc / mocap.c3d in {session_dir}; pass the MOCAP export with --mocap")
