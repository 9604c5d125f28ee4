"""Depth-consistency check: agrees with a correct depth image, catches an injected 1 % depth scale error."""

from __future__ import annotations

import numpy as np

from calibration.board import board_from_dict
from calibration.camera import CameraModel
from calibration.depthcheck import board_plane_residuals
from labsim.calibscene import CalibrationWorld


def test_depth_plane_check_detects_scale_error():
    w = CalibrationWorld("extrinsics", seed=3, placements=1, hold_s=0.1, move_s=0.1)
    o = w.optics
    cam = CameraModel(o.width, o.height, o.fx, o.fy, o.cx, o.cy, o.dist)
    board = board_from_dict(w.board.to_dict(), "b")
    f = next(iter(w.kinect_frames()))
    T = w.keys[0]
    ok = board_plane_residuals(f.depth, cam, T.R, T.t, board)
    assert ok["pixels"] > 1000 and abs(ok["median_mm"]) < 1.0 and ok["robust_sigma_mm"] < 1.0
    scaled = np.clip(np.rint(f.depth * 1.01), 0, 65535).astype(np.uint16)  # fault: depth 1 % too long
    bad = board_plane_residuals(scaled, cam, T.R, T.t, board)
    z = float(np.median(f.depth[f.depth > 0]))
    assert abs(bad["median_mm"] - 0.01 * z) < 0.25 * 0.01 * z  # tilted plane: the offset is ≈ 1 % of the depth
    empty = board_plane_residuals(np.zeros_like(f.depth), cam, T.R, T.t, board)
    assert empty["pixels"] == 0 and np.isnan(empty["median_mm"])
