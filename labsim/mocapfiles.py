"""Vendor MOCAP files as the MOCAP software exports them after a trial: TRC (Motion Analysis text) and C3D.

API
---
``write_trc(path, names, xyz, rate_hz, first_frame=1)``
    Motion Analysis (Cortex/EVaRT) ``.trc`` text file, tab separated, 5 header lines
    (``PathFileType 4 (X/Y/Z) <name>``, the rate/frame-count table, the marker-name
    row, the ``X1 Y1 Z1 …`` row, an empty line), then one row per frame:
    ``Frame#  Time  x y z …``. Missing samples (NaN) are written as empty fields, as
    Cortex does. ``Time`` is ``(frame - first_frame) / rate`` (seconds on the MOCAP clock).
``write_c3d(path, names, xyz, rate_hz, first_frame=1)``
    C3D through ezc3d (real file, readable by any C3D reader); missing samples are
    stored with residual -1 (ezc3d reads them back as NaN).
``read_trc(path) -> TrcData``
    A strict parser of the TRC text layout above (used by labsim's own tests and by
    calibscene); the stage readers live in ``postproc`` and do not import this.

Arrays: ``xyz`` is (T, K, 3) float, millimetres, MOCAP world frame, NaN = missing;
``names`` has K unique marker labels (no tabs, no whitespace at the ends).
Frame numbers: frame ``first_frame + i`` is sample ``i``; the MOCAP link's frame
numbers (labsim.mocapclock) use the same numbering (Motion Analysis counts from 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labsim.errors import LabsimError


def _check(names: list[str], xyz: np.ndarray, rate_hz: float, first_frame: int) -> np.ndarray:
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise LabsimError(f"mocap file: xyz must have shape (T, K, 3), got {xyz.shape}")
    if len(names) != xyz.shape[1]:
        raise LabsimError(f"mocap file: {len(names)} marker names for {xyz.shape[1]} marker columns")
    if len(set(names)) != len(names):
        raise LabsimError(f"mocap file: marker names must be unique, got {names}")
    for n in names:
        if not n or n != n.strip() or "\t" in n or "\n" in n:
            raise LabsimError(f"mocap file: bad marker name {n!r} (non-empty, no tabs/newlines, no outer spaces)")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise LabsimError(f"mocap file: rate_hz must be a positive number, got {rate_hz}")
    if int(first_frame) != first_frame or first_frame < 0:
        raise LabsimError(f"mocap file: first_frame must be a non-negative integer, got {first_frame}")
    return xyz


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.5f}"


def write_trc(path: str | Path, names: list[str], xyz: np.ndarray, rate_hz: float, first_frame: int = 1) -> None:
    """Write a Motion Analysis TRC file.

    Parameters
    ----------
    path : output file (``.trc``).
    names : K marker labels.
    xyz : (T, K, 3) millimetres, NaN = missing.
    rate_hz : capture rate (DataRate = CameraRate = OrigDataRate).
    first_frame : number of the first frame (Motion Analysis: 1).
    """
    xyz = _check(names, xyz, rate_hz, first_frame)
    path = Path(path)
    T, K, _ = xyz.shape
    rate_s = f"{rate_hz:.2f}"
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate_s}\t{rate_s}\t{T}\t{K}\tmm\t{rate_s}\t{first_frame}\t{T}",
        "Frame#\tTime\t" + "\t".join(f"{n}\t\t" for n in names).rstrip("\t"),
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(K)),
        "",
    ]
    flat = xyz.reshape(T, K * 3)
    for i in range(T):
        f = first_frame + i
        vals = "\t".join(_fmt(v) for v in flat[i])
        lines.append(f"{f}\t{(f - first_frame) / rate_hz:.6f}\t{vals}")
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")


def write_c3d(path: str | Path, names: list[str], xyz: np.ndarray, rate_hz: float, first_frame: int = 1) -> None:
    """Write a C3D file through ezc3d (points only, mm, residual -1 for missing samples).

    Parameters as ``write_trc``. ``first_frame`` is the 1-based frame number stored
    in the header (ezc3d's header field is 0-based; the conversion is done here).
    """
    import ezc3d

    xyz = _check(names, xyz, rate_hz, first_frame)
    if first_frame < 1:
        raise LabsimError(f"c3d: first_frame must be >= 1 (C3D numbers frames from 1), got {first_frame}")
    T, K, _ = xyz.shape
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(rate_hz)]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(names)
    c.add_parameter("POINT", "UNITS", ["mm"])
    pts = np.ones((4, K, T))
    pts[:3] = np.transpose(xyz, (2, 1, 0))
    missing = ~np.isfinite(xyz).all(axis=2).T  # (K, T)
    pts[:3, missing] = 0.0
    res = np.zeros((1, K, T))
    res[0, missing] = -1.0
    pts[:3, missing] = np.nan
    c["data"]["points"] = pts
    c["data"]["meta_points"] = {"residuals": res, "camera_masks": np.zeros((7, K, T), dtype=bool)}
    c["header"]["points"]["first_frame"] = int(first_frame) - 1
    c["header"]["points"]["last_frame"] = int(first_frame) - 1 + T - 1
    c.write(str(path))


@dataclass(frozen=True)
class TrcData:
    """Contents of a TRC file.

    Attributes
    ----------
    names : K marker labels.
    frames : (T,) int frame numbers.
    times : (T,) float seconds.
    xyz : (T, K, 3) float, NaN = missing.
    rate_hz : DataRate.
    units : 'mm' or 'm'.
    """

    names: tuple[str, ...]
    frames: np.ndarray
    times: np.ndarray
    xyz: np.ndarray
    rate_hz: float
    units: str


def read_trc(path: str | Path) -> TrcData:
    """Parse a TRC file strictly; a malformed file raises LabsimError naming file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise LabsimError(f"{path}: cannot read TRC file ({e})") from None
    rows = text.split("\n")
    if len(rows) < 5 or not rows[0].startswith("PathFileType"):
        raise LabsimError(f"{path}:1: not a TRC file (first line must start with 'PathFileType')")
    keys = rows[1].rstrip("\r").split("\t")
    vals = rows[2].rstrip("\r").split("\t")
    hdr = dict(zip(keys, vals))
    try:
        rate = float(hdr["DataRate"])
        nframes = int(hdr["NumFrames"])
        nmark = int(hdr["NumMarkers"])
        units = hdr["Units"]
    except (KeyError, ValueError) as e:
        raise LabsimError(f"{path}:3: bad TRC header ({e})") from None
    namecells = rows[3].rstrip("\r").split("\t")[2:]
    names = tuple(n for n in namecells if n.strip())
    if len(names) != nmark:
        raise LabsimError(f"{path}:4: {len(names)} marker names but NumMarkers={nmark}")
    data_rows = [(i + 1, r.rstrip("\r")) for i, r in enumerate(rows) if i >= 5 and r.strip()]
    if len(data_rows) != nframes:
        raise LabsimError(f"{path}: {len(data_rows)} data rows but NumFrames={nframes}")
    frames = np.empty(nframes, dtype=np.int64)
    times = np.empty(nframes)
    xyz = np.full((nframes, nmark, 3), np.nan)
    for j, (lineno, r) in enumerate(data_rows):
        cells = r.split("\t")
        if len(cells) < 2 + 3 * nmark:
            cells = cells + [""] * (2 + 3 * nmark - len(cells))
        try:
            frames[j] = int(cells[0])
            times[j] = float(cells[1])
            v = [float(c) if c.strip() else np.nan for c in cells[2 : 2 + 3 * nmark]]
        except ValueError as e:
            raise LabsimError(f"{path}:{lineno}: bad number ({e})") from None
        xyz[j] = np.asarray(v).reshape(nmark, 3)
    return TrcData(names, frames, times, xyz, rate, units)
