"""Read what postproc needs from a calibration.yaml: colour intrinsics and ``T_world_camera``.

One small function (:func:`load_calibration`) so that the switch to the calibration room's
own loader, once it lands, is one place. Accepted layout (the calibration room's
``calibration.yaml``; keys searched leniently)::

    camera_info: {image_width, image_height, camera_matrix: {data: [9]}, distortion_coefficients: {data: [5]}}
    T_world_camera: {R: [[3]x3], t: [3]}   # or a 4x4 'matrix' / 16-element 'data'; mm; p_world = R p_cam + t
    units: mm                              # translation unit (mm default; m accepted)
    board_id: ...  date: ... / created: ...
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from postproc.errors import CalibrationInputError


@dataclass(frozen=True)
class Calibration:
    """K (3, 3), dist (5,) plumb-bob, image size; R_wc (3, 3), t_wc (3,) mm (p_world = R_wc p_cam + t_wc)."""

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int
    R_wc: np.ndarray
    t_wc: np.ndarray
    board_id: str = ""
    date: str = ""
    source: str = ""

    def world_to_camera(self, p_world: np.ndarray) -> np.ndarray:
        """(..., 3) world mm -> camera mm."""
        return (np.asarray(p_world) - self.t_wc) @ self.R_wc

    def camera_to_world(self, p_cam: np.ndarray) -> np.ndarray:
        return np.asarray(p_cam) @ self.R_wc.T + self.t_wc

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """(N, 3) camera mm -> (N, 2) pixels (plumb-bob distortion); NaN behind the camera."""
        p = np.asarray(p_cam, dtype=np.float64).reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            x, y = p[:, 0] / z, p[:, 1] / z
        k1, k2, p1, p2, k3 = (list(self.dist) + [0.0] * 5)[:5]
        r2 = x * x + y * y
        rad = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        uv = np.stack([self.K[0, 0] * xd + self.K[0, 2], self.K[1, 1] * yd + self.K[1, 2]], axis=1)
        uv[~(z > 0)] = np.nan
        return uv


def _find(d: object, *keys: str) -> object:
    if isinstance(d, dict):
        for k in keys:
            if k in d:
                return d[k]
        for v in d.values():
            r = _find(v, *keys)
            if r is not None:
                return r
    return None


def load_calibration(path: str | Path) -> Calibration:
    """Read ``path`` (see module docstring); raise :class:`CalibrationInputError` naming what is missing."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise CalibrationInputError(f"calibration file {p} not found; run `kinlab calibrate` or pass --calibration FILE")
    try:
        d = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise CalibrationInputError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    cm = _find(d, "camera_matrix")
    dc = _find(d, "distortion_coefficients")
    try:
        K = np.asarray(cm["data"] if isinstance(cm, dict) else cm, dtype=float).reshape(3, 3)  # type: ignore[index]
        D = np.asarray(dc["data"] if isinstance(dc, dict) else (dc if dc is not None else [0] * 5), dtype=float).ravel()  # type: ignore[index]
        w, h = int(_find(d, "image_width", "width")), int(_find(d, "image_height", "height"))  # type: ignore[arg-type]
    except (TypeError, ValueError, KeyError):
        raise CalibrationInputError(f"{p}: no usable intrinsics (camera_matrix.data, image_width, image_height)") from None
    T = _find(d, "T_world_camera")
    if T is None:
        raise CalibrationInputError(f"{p}: no T_world_camera; this file holds intrinsics only — run the "
                                    "Camera-to-World calibration (`kinlab calibrate`) first")
    try:
        if isinstance(T, dict) and "R" in T:
            R = np.asarray(T["R"], dtype=float).reshape(3, 3)
            t = np.asarray(T["t"], dtype=float).reshape(3)
        else:
            M = np.asarray(T["matrix"] if isinstance(T, dict) and "matrix" in T else
                           (T["data"] if isinstance(T, dict) else T), dtype=float).reshape(4, 4)
            R, t = M[:3, :3], M[:3, 3]
    except (TypeError, ValueError, KeyError):
        raise CalibrationInputError(f"{p}: T_world_camera must be {{R: 3x3, t: [3]}} or a 4x4 matrix") from None
    units = str(_find(d, "units", "translation_units") or "mm").lower()
    if units in ("m", "metre", "meter", "metres", "meters"):
        t = t * 1000.0
    elif units not in ("mm", "millimetre", "millimeter"):
        raise CalibrationInputError(f"{p}: unknown translation unit '{units}' (mm or m)")
    if abs(np.linalg.det(R) - 1) > 1e-3 or np.abs(R.T @ R - np.eye(3)).max() > 1e-3:
        raise CalibrationInputError(f"{p}: T_world_camera's rotation is not a proper rotation (det {np.linalg.det(R):.4f})")
    return Calibration(K, D, w, h, R, t, str(_find(d, "board_id") or ""),
                       str(_find(d, "date", "created", "created_at") or ""), str(p))
