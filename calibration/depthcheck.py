"""Optional depth-consistency check: the registered depth image against the calibrated board plane.

Depth is registered to colour (ARCHITECTURE.md), so a depth pixel (u, v, z) back-projects
with the colour intrinsics to ``P = z · undistort(u, v)``; its signed distance to the board
plane from the chessboard pose says whether depth and colour agree (a depth scale or
registration error shows up as an offset growing with distance).
"""

from __future__ import annotations

import numpy as np

from calibration.board import BoardSpec
from calibration.camera import CameraModel


def board_plane_residuals(
    depth_mm: np.ndarray, cam: CameraModel, R_cb: np.ndarray, t_cb: np.ndarray, board: BoardSpec, erode_px: int = 3
) -> dict:
    """Signed distances (mm) of depth pixels inside the chessboard's inner rectangle to the board plane.

    depth_mm : (H, W) uint16, 0 = no depth. R_cb, t_cb : T_camera_board (mm).
    Returns {"median_mm", "robust_sigma_mm", "pixels"} (NaNs and 0 pixels when no depth there).
    """
    import cv2

    s = board.square_mm
    rect = np.array(
        [
            [0, 0, 0],
            [(board.cols - 1) * s, 0, 0],
            [(board.cols - 1) * s, (board.rows - 1) * s, 0],
            [0, (board.rows - 1) * s, 0],
        ],
        float,
    )
    uv = cam.project(rect @ np.asarray(R_cb).T + t_cb)
    mask: np.ndarray = np.zeros(depth_mm.shape, np.uint8)
    cv2.fillPoly(mask, [np.round(uv).astype(np.int32)], 1)
    if erode_px > 0:
        mask = cv2.erode(mask, np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8))
    vv, uu = np.nonzero((mask > 0) & (depth_mm > 0))
    if len(uu) == 0:
        return {"median_mm": float("nan"), "robust_sigma_mm": float("nan"), "pixels": 0}
    z = depth_mm[vv, uu].astype(float)
    und = cv2.undistortPoints(np.stack([uu, vv], 1).astype(np.float64).reshape(-1, 1, 2), cam.K, cam.D).reshape(-1, 2)
    P = np.hstack([und * z[:, None], z[:, None]])
    n = np.asarray(R_cb)[:, 2]
    r = P @ n - float(n @ np.asarray(t_cb))
    med = float(np.median(r))
    return {"median_mm": med, "robust_sigma_mm": float(1.4826 * np.median(np.abs(r - med))), "pixels": int(len(r))}


def session_depth_check(src, res) -> dict:
    """Per placement index -> residual dict, from the session's depth frame with the middle colour frame's index."""
    from capture import topics
    from capture.sessionreader import SessionReader

    want = {}
    for p in res.placements:
        lab = p.label
        if lab.startswith("frame "):
            want[int(lab.split()[1])] = p
    out: dict[int, dict] = {}
    if not want:
        return out
    with SessionReader(src.path) as r:
        if topics.DEPTH not in r.topics:
            return out
        for f in r.iter_frames(topics.DEPTH):
            p = want.get(f.sequence)
            if p is not None:
                out[p.index] = board_plane_residuals(f.image, res.camera, p.R_cb, p.t_cb, res.board)
                if len(out) == len(want):
                    break
    return out
