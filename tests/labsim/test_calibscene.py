"""The virtual lab's calibration scenes: images agree with the true camera, the MOCAP export is what a
system reports for a static unlabelled object, the truth is complete, everything is deterministic."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

from labsim import mocapfiles
from labsim.board import Board, ring_markers
from labsim.calibscene import CalibrationWorld
from labsim.errors import LabsimError


def test_thesis_board_layout():
    names, xy = ring_markers(8, 6, 80.0)
    assert len(names) == 32 and len({tuple(p) for p in xy}) == 32
    b = Board()
    assert len(b.marker_names) == 33 and b.asymmetric_marker in b.marker_names
    assert np.all(b.marker_points[:, 2] == -b.marker_height_mm)  # in front of the surface (toward the camera)
    # 180° turn about the pattern centre maps the ring onto itself but not the asymmetric marker
    c = np.array([3.5 * 80, 2.5 * 80])
    turned = 2 * c - b.marker_xy
    d = np.linalg.norm(turned[:, None] - b.marker_xy[None], axis=2).min(axis=1)
    assert np.all(d[:32] < 1e-9) and d[32] > 50


def test_albedo_filtered_matches_supersampling(rng):
    """Independent path: the analytic box filter equals brute-force supersampling of the point albedo."""
    b = Board()
    x = rng.uniform(-120, 700, 50)
    y = rng.uniform(-120, 540, 50)
    h = 3.0
    alb, cov = b.albedo_filtered(x, y, np.full(50, h), np.full(50, h))
    g = (np.arange(200) + 0.5) / 200 * 2 * h - h
    gx, gy = np.meshgrid(g, g)
    brute = np.array([np.nanmean(b.albedo(xi + gx, yi + gy)) for xi, yi in zip(x, y)])
    s = b.square_mm  # exact away from the pattern's outer boundary (where the window is a product approximation)
    inner = (x > -s + h) & (x < b.cols * s - h) & (y > -s + h) & (y < b.rows * s - h)
    assert inner.sum() > 20
    np.testing.assert_allclose(alb[inner], brute[inner], atol=0.01)
    assert np.all(np.abs(alb - brute)[cov > 0.999] < 0.2)


def test_rendered_corners_match_true_projection():
    w = CalibrationWorld("extrinsics", seed=5, placements=2, hold_s=0.2, move_s=0.2)
    f = next(iter(w.kinect_frames()))
    assert f.rgb.shape == (480, 640, 3) and f.rgb.dtype == np.uint8
    assert f.depth.shape == (480, 640) and f.depth.dtype == np.uint16
    assert f.phase == "placement-00" and f.placement == 0
    gray = cv2.cvtColor(f.rgb, cv2.COLOR_RGB2GRAY)
    ok, c = cv2.findChessboardCorners(gray, (8, 6))
    assert ok
    c = cv2.cornerSubPix(
        gray, c, (3, 3), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    ).reshape(-1, 2)
    true = w.optics.project(w.board_pose_camera(0).apply(w.board.object_points))
    if np.linalg.norm(c[0] - true[0]) > np.linalg.norm(c[0] - true[-1]):
        c = c[::-1]
    assert np.sqrt(((c - true) ** 2).sum(axis=1).mean()) < 0.3
    # depth: the board plane, in mm, at the true distance
    Pc = w.board_pose_camera(0).apply(np.array([[3.5 * 80, 2.5 * 80, 0.0]]))[0]
    u, v = np.rint(w.optics.project(Pc)).astype(int)
    assert abs(int(f.depth[v, u]) - Pc[2]) < 3 and f.depth[5, 5] == 0


def test_deterministic_per_seed():
    a = CalibrationWorld("intrinsics", seed=9, views=4)
    b = CalibrationWorld("intrinsics", seed=9, views=4)
    assert np.array_equal(a.render(3)[0], b.render(3)[0])
    c = CalibrationWorld("intrinsics", seed=10, views=4)
    assert not np.array_equal(a.render(3)[0], c.render(3)[0])


def test_mocap_export_and_truth(tmp_path):
    w = CalibrationWorld("extrinsics", seed=6, placements=3, hold_s=0.3, move_s=0.3, missing_markers={1: ["R05"]})
    w.write_mocap(tmp_path / "mocap.trc")
    w.write_mocap(tmp_path / "mocap.c3d", fmt="c3d")
    t = mocapfiles.read_trc(tmp_path / "mocap.trc")
    assert all(n.startswith("U") for n in t.names)  # unlabelled
    assert t.rate_hz == 200.0 and t.xyz.shape[0] == w.mocap_n_frames
    truth = json.loads(w.write_truth(tmp_path / "truth").read_text())
    kinds = truth["mocap_columns"]
    assert set(kinds) == set(t.names)
    assert sum(1 for v in kinds.values() if v["marker"] is None) >= 1  # at least the persistent phantom
    assert truth["missing_markers"] == {"0": [], "1": ["R05"], "2": []}
    # a labelled column is the true marker position within the noise, during its placement's hold
    Twb = np.asarray(truth["placements"][2]["T_world_board"])
    s0, s1 = truth["placements"][2]["mocap_samples"]
    Lb = Board().marker_points
    for name, what in kinds.items():
        if what["marker"] is not None and what["placement"] == 2:
            k = Board().marker_names.index(what["marker"])
            p = Lb[k] @ Twb[:3, :3].T + Twb[:3, 3]
            col = t.xyz[s0:s1, t.names.index(name)]
            col = col[np.isfinite(col).all(axis=1)]
            assert np.linalg.norm(col.mean(axis=0) - p) < 0.5
    assert len(truth["frame_placement"]) == w.n_frames
    assert truth["intrinsics"]["fx"] == w.optics.fx


def test_board_yaml_layout(tmp_path):
    d = yaml.safe_load(
        CalibrationWorld("extrinsics", seed=1, placements=1).write_board_yaml(tmp_path / "b.yaml").read_text()
    )
    assert d["pattern"] == {"cols": 8, "rows": 6} and len(d["markers"]) == 33 and d["marker_height_mm"] > 0


def test_bad_arguments():
    with pytest.raises(LabsimError, match="kind must be"):
        CalibrationWorld("wand")
    with pytest.raises(LabsimError, match="fmt must be"):
        CalibrationWorld("extrinsics", placements=1, hold_s=0.1, move_s=0.1).write_mocap("/tmp/x.xyz", fmt="xyz")
