"""``calibration.yaml``: the calibrated camera and T_world_camera, as read by postproc and tracker.

Top level = a ROS ``camera_info`` YAML (image_width, image_height, camera_name,
camera_matrix, distortion_model, distortion_coefficients, rectification_matrix,
projection_matrix — ROS loaders ignore the other keys), plus::

    kinlab_calibration: 1
    software_version, date (UTC ISO 8601), board_id, board_file, session
    method: rigid | virtual_lstsq           # which solver gave T_world_camera
    T_world_camera: {matrix: 4x4 rows (mm), translation_mm, quaternion_xyzw}
    T_camera_world: {matrix: 4x4 rows (mm)}
    residuals: {marker_rms_mm, marker_max_mm, reprojection_rms_px, loo_rms_mm: [...] | null}
    intrinsics: {rms_px, source}
    solvers: {rigid: {...}, virtual_lstsq: {..., virtual_offset_mm}, plain_lstsq: {..., degenerate}}
    placements: [{index, frames, mocap_samples, markers, missing, phantoms, pose_rms_px,
                  pose_sigma_rot_deg, pose_sigma_t_mm, ippe_ratio, residual_rms_mm,
                  depth_plane_mm: {median, robust_sigma, pixels}  (sessions with depth only)}]

:class:`Calibration` is the record other rooms use (``load_calibration``).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.camera import CameraModel, camera_from_info_dict, camera_info_dict
from calibration.errors import InputError


@dataclass(frozen=True)
class Calibration:
    """What a downstream stage needs: camera, T_world_camera (R (3, 3), t (3,) mm), method, board id, residual."""

    camera: CameraModel
    R_world_camera: np.ndarray
    t_world_camera_mm: np.ndarray
    method: str
    board_id: str
    marker_rms_mm: float
    date: str
    software_version: str
    #: the ``kinect_latency`` block as written (calibration/latency.py: KinectLatency.from_dict), None in older files
    kinect_latency: dict | None = None

    def world_to_camera(self, P_world: np.ndarray) -> np.ndarray:
        """(..., 3) world mm -> camera mm."""
        return (np.asarray(P_world, float) - self.t_world_camera_mm) @ self.R_world_camera

    def camera_to_world(self, P_cam: np.ndarray) -> np.ndarray:
        """(..., 3) camera mm -> world mm."""
        return np.asarray(P_cam, float) @ self.R_world_camera.T + self.t_world_camera_mm


def _software_version() -> str:
    try:
        from capture.version import version

        return version()
    except ImportError:
        return "unknown"


def _T(R, t) -> dict:
    from scipy.spatial.transform import Rotation

    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = t
    return {
        "matrix": [[float(v) for v in row] for row in M],
        "translation_mm": [float(v) for v in t],
        "quaternion_xyzw": [float(v) for v in Rotation.from_matrix(R).as_quat()],
    }


def _f(v):
    return None if v is None else (float(v) if np.isfinite(v) else None)


def calibration_dict(
    res, session: str, board_file: str, intrinsics_rms: float | None, intrinsics_source: str, depth: dict | None = None
) -> dict:
    """Build the calibration.yaml mapping from an ExtrinsicsResult."""
    rep = res.solvers[res.method]
    fit = rep.fit
    d = camera_info_dict(res.camera)
    d.update(
        {
            "kinlab_calibration": 1,
            "software_version": _software_version(),
            "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
            "board_id": res.board.board_id,
            "board_file": board_file,
            "session": session,
            "method": res.method,
            "T_world_camera": _T(fit.R, fit.t),
            "T_camera_world": {"matrix": _T(fit.R.T, -fit.R.T @ fit.t)["matrix"]},
            "residuals": {
                "marker_rms_mm": rep.residual_rms_mm,
                "marker_max_mm": rep.residual_max_mm,
                "reprojection_rms_px": rep.reprojection_rms_px,
                "loo_rms_mm": None if rep.loo_rms_mm is None else list(rep.loo_rms_mm),
                "per_marker_mm": {k: round(v, 3) for k, v in rep.per_marker_mm.items()},
            },
            "intrinsics": {"rms_px": _f(intrinsics_rms), "source": intrinsics_source},
            "solvers": {},
            "placements": [],
            "warnings": list(res.warnings),
        }
    )
    for m, r in res.solvers.items():
        ent = {
            "T_world_camera": _T(r.fit.R, r.fit.t) if np.all(np.isfinite(r.fit.t)) else None,
            "marker_rms_mm": _f(r.residual_rms_mm),
            "reprojection_rms_px": _f(r.reprojection_rms_px),
            "loo_rms_mm": None if r.loo_rms_mm is None else [_f(v) for v in r.loo_rms_mm],
            "loo_reprojection_px": None if r.loo_reprojection_px is None else [_f(v) for v in r.loo_reprojection_px],
            "rank": r.fit.rank,
            "cond": _f(r.fit.cond) if np.isfinite(r.fit.cond) else "inf",
            "raw_det": _f(r.fit.raw_det),
            "degenerate": bool(r.fit.degenerate),
            "note": r.note,
        }
        if m == "virtual_lstsq":
            ent["virtual_offset_mm"] = res.offset_mm
        d["solvers"][m] = ent
    for p in res.placements:
        d["placements"].append(
            {
                "index": p.index + 1,
                "frames": list(p.frames),
                "mocap_samples": list(p.mocap_samples),
                "markers": len(p.names),
                "missing": list(p.missing),
                "phantoms": p.phantoms,
                "pose_rms_px": p.pose_rms_px,
                "pose_sigma_rot_deg": p.sigma_rot_deg,
                "pose_sigma_t_mm": p.sigma_t_mm,
                "ippe_ratio": _f(p.ippe_ratio) if np.isfinite(p.ippe_ratio) else "inf",
                "corner_order_flipped": p.flipped,
                "residual_rms_mm": rep.per_placement_rms_mm[p.index],
                "T_camera_board": _T(p.R_cb, p.t_cb)["matrix"],
            }
        )
        if depth and p.index in depth:
            dd = depth[p.index]
            d["placements"][-1]["depth_plane_mm"] = {
                "median": _f(dd["median_mm"]),
                "robust_sigma": _f(dd["robust_sigma_mm"]),
                "pixels": dd["pixels"],
            }
    return d


def write_yaml(path: str | Path, d: dict) -> Path:
    import yaml

    from capture.atomic import write_text

    # atomic (temporary name, rename when complete): a killed run never leaves half a calibration
    return write_text(path, yaml.safe_dump(d, sort_keys=False, default_flow_style=None, width=120))


def calibration_from_dict(d: object, source: str) -> Calibration:
    cam = camera_from_info_dict(d, source)
    if not isinstance(d, dict):  # camera_from_info_dict accepts only a mapping
        raise InputError(f"{source}: not a calibration.yaml (a YAML mapping)")
    try:
        M = np.asarray(d["T_world_camera"]["matrix"], float)
        assert M.shape == (4, 4)
    except (KeyError, TypeError, ValueError, AssertionError):
        raise InputError(
            f"{source}: no T_world_camera.matrix (4x4); is this a calibration.yaml from `kinlab calibrate extrinsics`?"
        ) from None
    check_transform(d["T_world_camera"], M, source)
    R = M[:3, :3]
    res = d.get("residuals")
    if not isinstance(res, dict) or not isinstance(res.get("marker_rms_mm"), (int, float, type(None))):
        res = {}  # an informative figure only: a damaged one is dropped, not used
    return Calibration(
        cam,
        R,
        M[:3, 3].copy(),
        str(d.get("method", "")),
        str(d.get("board_id", "")),
        float(res.get("marker_rms_mm") or np.nan),
        str(d.get("date", "")),
        str(d.get("software_version", "")),
        d.get("kinect_latency") if isinstance(d.get("kinect_latency"), dict) else None,
    )


#: No MOCAP volume is 100 m across: a camera position beyond this (mm) is a damaged file.
MAX_TRANSLATION_MM = 100_000.0


def check_transform(T: dict, M: np.ndarray, source: str) -> None:
    """Raise :class:`InputError` naming the key unless ``T_world_camera.matrix`` M (4, 4) is a rigid
    transform in mm: finite, last row [0, 0, 0, 1], a proper rotation, |translation| <= MAX_TRANSLATION_MM,
    and its ``translation_mm`` / ``quaternion_xyzw`` (when present) agree with the matrix."""
    fix = "re-run `kinlab calibrate extrinsics` or restore the file"
    where = f"{source}: T_world_camera.matrix"
    for i, j in zip(*np.nonzero(~np.isfinite(M))):
        raise InputError(f"{where} row {i + 1} column {j + 1} is {M[i, j]}; a transform holds finite numbers — {fix}")
    if not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], rtol=0, atol=1e-9):
        raise InputError(
            f"{where} row 4 is {[float(v) for v in M[3]]}; a rigid transform's last row is [0, 0, 0, 1] — {fix}"
        )
    R, t = M[:3, :3], M[:3, 3]
    if abs(np.linalg.det(R) - 1) > 1e-6 or np.linalg.norm(R.T @ R - np.eye(3)) > 1e-6:
        raise InputError(f"{source}: T_world_camera is not a proper rotation (det {np.linalg.det(R):.4g}); {fix}")
    if not np.abs(t).max() <= MAX_TRANSLATION_MM:
        raise InputError(
            f"{where} translation is {[float(v) for v in t]} mm, beyond ±{MAX_TRANSLATION_MM / 1e3:g} m "
            f"from the world origin — no MOCAP volume is that large; {fix}"
        )
    if not isinstance(T, dict):
        return
    if T.get("translation_mm") is not None:
        try:
            tm = np.asarray(T["translation_mm"], dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise InputError(
                f"{source}: T_world_camera.translation_mm must be 3 numbers, got {T['translation_mm']!r}; {fix}"
            ) from None
        if not np.all(np.abs(tm - t) <= 1e-3):
            raise InputError(
                f"{source}: T_world_camera.translation_mm {[float(v) for v in tm]} disagrees with the "
                f"matrix's last column {[float(v) for v in t]}; the file contradicts itself — {fix}"
            )
    if T.get("quaternion_xyzw") is not None:
        from scipy.spatial.transform import Rotation

        try:
            q = np.asarray(T["quaternion_xyzw"], dtype=float).reshape(4)
            assert np.all(np.isfinite(q)) and np.linalg.norm(q) > 0
            ang = np.degrees((Rotation.from_quat(q) * Rotation.from_matrix(R).inv()).magnitude())
        except (TypeError, ValueError, AssertionError):
            raise InputError(
                f"{source}: T_world_camera.quaternion_xyzw must be 4 finite numbers, got "
                f"{T['quaternion_xyzw']!r}; {fix}"
            ) from None
        if ang > 1e-3:
            raise InputError(
                f"{source}: T_world_camera.quaternion_xyzw disagrees with the matrix's rotation by "
                f"{ang:.3g}°; the file contradicts itself — {fix}"
            )


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration.yaml (see module docstring)."""
    from calibration.yamlio import read_yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"calibration file {p} not found; run `kinlab calibrate extrinsics` first")
    return calibration_from_dict(read_yaml(p, InputError), str(p))


def intrinsics_dict(r, sources: str) -> dict:
    """intrinsics.yaml: ROS camera_info + the calibration's quality figures."""
    d = camera_info_dict(r.camera)
    d.update(
        {
            "kinlab_intrinsics": 1,
            "software_version": _software_version(),
            "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
            "source": sources,
            "rms_px": r.rms_px,
            "k3_estimated": r.k3_free,
            "std": r.std,
            "coverage": r.coverage,
            "max_tilt_deg": r.max_tilt_deg,
            "views_used": r.n_used,
            "views": [
                {
                    "label": v.label,
                    "status": v.status,
                    "reason": v.reason,
                    "rms_px": _f(v.rms_px),
                    "edge_width_px": _f(v.edge_width_px),
                }
                for v in r.views
            ],
            "warnings": list(r.warnings),
        }
    )
    return d
