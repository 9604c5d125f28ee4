"""Is a depth array in millimetres? Detect metres, disparity and foreign scales — and refuse them.

kinlab stores depth as ``16UC1`` millimetres (0 = no reading). A Kinect v1 measures
from about 0.4 m to about 8 m, so the non-zero values of a person or a room lie within
a few hundred to a few thousand millimetres. Other encodings give themselves away:

* floating point with values below ~20: metres;
* integers no larger than 2047 with the value 2047 present: the Kinect's raw 11-bit
  disparity (2047 = no reading; OpenNI/libfreenect "raw" mode);
* non-zero median below 300 or above 12 000 (after ``scale``): not millimetres
  (centimetres, or a dataset's own scale such as TUM's 5000 units per metre).
"""

from __future__ import annotations

import numpy as np

from capture.importers.errors import ImportInputError

MIN_MEDIAN_MM = 300.0  # nearer than any Kinect measures
MAX_MEDIAN_MM = 12000.0  # farther than a Kinect v1 measures
RAW_DISPARITY_INVALID = 2047  # Kinect v1 11-bit raw disparity "no reading"


def check_depth_mm(depth: np.ndarray, where: str, *, scale_hint: str = "") -> np.ndarray:
    """Return ``depth`` as uint16 millimetres or raise :class:`ImportInputError` naming ``where``.

    Parameters
    ----------
    depth : (..., H, W) array as read from the file (any dtype).
    where : the file / variable / frame, for the message.
    scale_hint : what the user can pass to rescale (e.g. ``"--depth-scale"``), for the message.

    Integral floats in the millimetre range (MATLAB stores numbers as double) are accepted
    and converted; anything else that is not integer millimetres is refused.
    """
    d = np.asarray(depth)
    fix = f" (or give {scale_hint} UNITS_PER_METRE)" if scale_hint else ""
    if d.dtype.kind == "b" or d.dtype.kind not in "fiu":
        raise ImportInputError(f"{where}: depth of type {d.dtype} is not a depth image; store uint16 millimetres")
    if d.size == 0:
        raise ImportInputError(f"{where}: the depth array is empty")
    if d.dtype.kind == "f":
        finite = d[np.isfinite(d)]
        nz = finite[finite > 0]
        hi = float(nz.max()) if nz.size else 0.0
        if nz.size == 0 or hi < 20.0 or not np.all(nz == np.round(nz)):
            raise ImportInputError(
                f"{where}: depth is floating point ({d.dtype}, non-zero values {_range(nz)}); that looks like metres"
                f" (or another non-integer unit). kinlab takes depth as integer millimetres: convert with"
                f" round(depth_m * 1000) to uint16{fix}"
            )
        d = np.where(np.isfinite(d), d, 0)
    nz = d[d > 0]
    if nz.size == 0:
        return np.zeros(d.shape, np.uint16)
    if d.dtype.kind == "i" and d.min() < 0:
        raise ImportInputError(f"{where}: depth has negative values (min {d.min()}); not a depth image in millimetres")
    hi = int(nz.max())
    if hi <= RAW_DISPARITY_INVALID and np.count_nonzero(nz == RAW_DISPARITY_INVALID) > 0:
        raise ImportInputError(
            f"{where}: values {_range(nz)} with {np.count_nonzero(nz == RAW_DISPARITY_INVALID)} pixels at 2047 look like"
            " the Kinect's 11-bit raw disparity, not millimetres. Export registered depth in millimetres (OpenNI"
            " PIXEL_FORMAT_DEPTH_1_MM, libfreenect FREENECT_DEPTH_MM) and import that"
        )
    med = float(np.median(nz))
    if med < MIN_MEDIAN_MM:
        raise ImportInputError(
            f"{where}: median non-zero depth {med:g} is nearer than any Kinect measures if it were millimetres"
            f" (values {_range(nz)}): the unit looks like centimetres, metres or disparity. Convert to uint16"
            f" millimetres{fix}"
        )
    if med > MAX_MEDIAN_MM:
        raise ImportInputError(
            f"{where}: median non-zero depth {med:g} is farther than a Kinect v1 measures if it were millimetres"
            f" (values {_range(nz)}): the file uses another scale (e.g. TUM RGB-D: 5000 units per metre)."
            f" Convert to millimetres{fix}"
        )
    if hi > 65535:
        raise ImportInputError(f"{where}: depth values up to {hi} do not fit uint16 millimetres")
    return d.astype(np.uint16, copy=False)


def _range(nz: np.ndarray) -> str:
    if nz.size == 0:
        return "none"
    return f"{float(nz.min()):g}..{float(nz.max()):g}"
