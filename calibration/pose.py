"""Board pose from one static placement: planar PnP with both IPPE solutions and an uncertainty (thesis §6.4.1).

A planar target has two poses that explain the image almost equally well when it
is small or seen nearly frontally (the planar ambiguity, opencv #8813). We keep
both IPPE solutions (``solvePnPGeneric``, each refined by Levenberg–Marquardt),
and for a 180°-symmetric chessboard also the two corner orders, and let the
MOCAP markers choose (:mod:`calibration.extrinsics`). The covariance of the
chosen pose is σ² (JᵀJ)⁻¹ from the reprojection Jacobian, σ the residual RMS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.camera import CameraModel


@dataclass(frozen=True)
class PoseCandidate:
    """T_camera_board (R (3, 3), t (3,) mm), its reprojection RMS, and how it was made."""

    R: np.ndarray
    t: np.ndarray
    rms_px: float
    flipped: bool
    ippe_rank: int
    ippe_ratio: float = float("inf")


def pose_candidates(obj: np.ndarray, corners: np.ndarray, cam: CameraModel, symmetric: bool) -> list[PoseCandidate]:
    """All plausible T_camera_board of a view.

    obj : (N, 3) board-frame corners, mm; corners : (N, 2) pixels (same order).
    symmetric : also try the 180°-turned corner order.
    """
    import cv2

    out = []
    orders = [(False, corners)] + ([(True, corners[::-1].copy())] if symmetric else [])
    o32 = np.asarray(obj, np.float64)
    for flipped, c in orders:
        c = np.asarray(c, np.float64)
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(o32, c, cam.K, cam.D, flags=cv2.SOLVEPNP_IPPE)
        e = np.asarray(errs, float).ravel()
        ratio = float(e[1] / max(e[0], 1e-12)) if n > 1 else float("inf")
        mine: list[PoseCandidate] = []
        for rank in range(n):
            rv, tv = cv2.solvePnPRefineLM(o32, c, cam.K, cam.D, rvecs[rank].copy(), tvecs[rank].copy())
            proj, _ = cv2.projectPoints(o32, rv, tv, cam.K, cam.D)
            rms = float(np.sqrt(((proj.reshape(-1, 2) - c) ** 2).sum(axis=1).mean()))
            R, _ = cv2.Rodrigues(rv)
            same = any(np.degrees(np.arccos(np.clip((np.trace(R @ m.R.T) - 1) / 2, -1, 1))) < 0.5 for m in mine)
            if not same:  # LM may pull both IPPE solutions into one minimum
                mine.append(PoseCandidate(R, tv.ravel(), rms, flipped, rank, ratio))
        out += mine
    return out


def pose_covariance(
    obj: np.ndarray, corners: np.ndarray, cam: CameraModel, R: np.ndarray, t: np.ndarray
) -> tuple[float, float]:
    """(σ_rotation_deg, σ_translation_mm): RMS of the 1-σ errors from σ² (JᵀJ)⁻¹."""
    import cv2

    rv, _ = cv2.Rodrigues(np.asarray(R, float))
    proj, J = cv2.projectPoints(np.asarray(obj, float), rv, np.asarray(t, float), cam.K, cam.D)
    r = proj.reshape(-1, 2) - np.asarray(corners, float)
    dof = max(1, r.size - 6)
    sigma2 = float((r**2).sum() / dof)
    Jp = J[:, :6]
    try:
        cov = sigma2 * np.linalg.inv(Jp.T @ Jp)
    except np.linalg.LinAlgError:
        return float("inf"), float("inf")
    s_rot = float(np.degrees(np.sqrt(np.trace(cov[:3, :3]))))
    s_t = float(np.sqrt(np.trace(cov[3:, 3:])))
    return s_rot, s_t
