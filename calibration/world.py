"""Camera-to-World solvers, side by side (thesis §6.4.1).

Given the same markers in the camera frame (board pose from the image ∘ board
layout) and in the world frame (MOCAP), for one or several placements:

* ``virtual_lstsq`` — the thesis method: a general 3 × 4 least-squares matrix on the
  real markers plus two sets of virtual markers displaced by ± ``offset_mm`` along
  the board normal (in both frames), then projected onto the nearest proper rotation
  (SVD, det = +1) and the translation re-fitted;
* ``rigid`` — Kabsch / Umeyama without scale (det = +1) on the real markers;
* ``plain_lstsq`` — the general least squares without virtual markers, reported to
  show why the thesis adds them: for one placement the markers are coplanar and the
  matrix is rank-deficient (opencv #8614: a reflected / scaled "rotation");
* ``corner_pnp`` — not in the thesis: the chessboard corners of every placement are put
  into the world with the MOCAP-fitted board pose, and one (non-planar) PnP over all of
  them gives T_camera_world, refined by Levenberg–Marquardt from the rigid solution. It
  minimises the image error directly, so a board-tilt error at 3 m does not swing the
  camera position around the board.

All return ``T_world_camera`` (p_world = R p_cam + t, mm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.kabsch import affine_lstsq, kabsch, nearest_rotation


@dataclass(frozen=True)
class Fit:
    """One solver's T_world_camera and what the raw solution looked like.

    R (3, 3), t (3,) mm; rank, cond of the least-squares design (rigid: 3, 1);
    raw_orthogonality : ||MᵀM - I|| of the unconstrained matrix (0 for rigid);
    raw_det : det of the unconstrained matrix; degenerate : bool.
    """

    method: str
    R: np.ndarray
    t: np.ndarray
    rank: int = 3
    cond: float = 1.0
    raw_orthogonality: float = 0.0
    raw_det: float = 1.0
    degenerate: bool = False


def solve_rigid(Pc: np.ndarray, Pw: np.ndarray) -> Fit:
    """Pc, Pw : (N, 3) mm. Kabsch, det = +1."""
    R, t = kabsch(Pc, Pw)
    return Fit("rigid", R, t)


def solve_virtual(Pc: np.ndarray, Pw: np.ndarray, nc: np.ndarray, nw: np.ndarray, offset_mm: float = 200.0) -> Fit:
    """Thesis method. Pc, Pw : (N, 3) mm; nc, nw : (N, 3) unit board normals at each marker in camera / world."""
    A = np.vstack([Pc, Pc + offset_mm * nc, Pc - offset_mm * nc])
    B = np.vstack([Pw, Pw + offset_mm * nw, Pw - offset_mm * nw])
    M, _, rank, cond = affine_lstsq(A, B)
    R = nearest_rotation(M)
    t = Pw.mean(axis=0) - R @ Pc.mean(axis=0)
    orth = float(np.linalg.norm(M.T @ M - np.eye(3)))
    det = float(np.linalg.det(M))
    return Fit("virtual_lstsq", R, t, rank, cond, orth, det, rank < 3 or det <= 0)


def solve_plain(Pc: np.ndarray, Pw: np.ndarray, cond_limit: float = 1e6) -> Fit:
    """General least squares on the real markers only; ``degenerate`` when rank < 3 or cond > cond_limit."""
    M, t, rank, cond = affine_lstsq(Pc, Pw)
    R = nearest_rotation(M)
    orth = float(np.linalg.norm(M.T @ M - np.eye(3)))
    return Fit("plain_lstsq", R, t, rank, cond, orth, float(np.linalg.det(M)), rank < 3 or cond > cond_limit)


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle of a rotation matrix, degrees."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


def solve_corner_pnp(
    world_corners: np.ndarray, image_corners: np.ndarray, K: np.ndarray, D: np.ndarray, init: Fit
) -> Fit:
    """world_corners (N, 3) mm, image_corners (N, 2) px, K (3, 3), D (5,); init: a T_world_camera guess."""
    import cv2

    Rcw = init.R.T
    tcw = -init.R.T @ init.t
    rv, _ = cv2.Rodrigues(Rcw)
    rv, tv = cv2.solvePnPRefineLM(
        np.asarray(world_corners, np.float64),
        np.asarray(image_corners, np.float64),
        K,
        D,
        rv.copy(),
        tcw.reshape(3, 1).copy(),
    )
    R, _ = cv2.Rodrigues(rv)
    t = tv.ravel()
    return Fit("corner_pnp", R.T, -R.T @ t)
