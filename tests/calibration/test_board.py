"""Board YAML (labsim writes, calibration reads), board printout, calibration.yaml round trips."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from calibration.board import board_from_dict, load_board
from calibration.camera import CameraModel, camera_from_info_dict, camera_info_dict
from labsim.board import Board
from tests.calibration.conftest import run_cli


def test_thesis_layout_round_trip(tmp_path):
    lb = Board()
    p = lb.write_yaml(tmp_path / "board.yaml")
    b = load_board(p)
    assert len(b.marker_names) == 33 and b.asymmetric_marker == "A"
    assert (b.cols, b.rows) == (8, 6) and b.symmetric_pattern
    np.testing.assert_allclose(b.marker_points, lb.marker_points)
    np.testing.assert_allclose(b.object_points, lb.object_points)
    ring = b.marker_points[:32, :2]
    s = b.square_mm  # all 32 on the outermost square corners
    on_edge = np.isclose(ring[:, 0], -s) | np.isclose(ring[:, 0], 8 * s) | np.isclose(ring[:, 1], -s) | np.isclose(ring[:, 1], 6 * s)
    assert on_edge.all()
    assert np.all(b.marker_points[:, 2] == -b.marker_height_mm)
    assert board_from_dict(b.to_dict(), "again") == board_from_dict(b.to_dict(), "again")


def test_camera_info_round_trip():
    cam = CameraModel(640, 480, 524.8, 525.3, 318.4, 242.1, (0.19, -0.52, 0.001, -0.0008, 0.0))
    assert camera_from_info_dict(yaml.safe_load(yaml.safe_dump(camera_info_dict(cam))), "x") == cam


@pytest.mark.parametrize("text,msg", [
    ("square_mm: 30\n", "missing 'pattern"),
    ("pattern: {cols: 8, rows: 6}\n", "missing field 'square_mm'"),
    ("pattern: {cols: 7, rows: 7}\nsquare_mm: 30\n", "ambiguous under 90"),
    ("pattern: {cols: 8, rows: 6}\nsquare_mm: 30\nmarkers: [{x: 0, y: 0}, {x: 10, y: 0}, {x: 20, y: 0}]\n", "collinear"),
    ("pattern: {cols: 8, rows: 6}\nsquare_mm: 30\nasymmetric_marker: Z\nmarkers: [{name: A, x: 0, y: 0}]\n", "'Z' is not one"),
    ("pattern: [8, 6\n", "not valid YAML"),
])
def test_bad_board_file(tmp_path, text, msg):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    code, _, err = run_cli(["calibrate", "board", p, "-o", tmp_path / "b.png"])
    assert code == 2 and msg in err and str(p) in err


def test_board_printout_at_scale(tmp_path):
    import cv2

    p = Board().write_yaml(tmp_path / "board.yaml")
    code, out, err = run_cli(["calibrate", "board", p, "-o", tmp_path / "board.png", "--dpi", "50"])
    assert code == 0, err
    img = cv2.imread(str(tmp_path / "board.png"))
    x0, y0, x1, y1 = Board().extent
    assert img.shape[1] == pytest.approx((x1 - x0) / 25.4 * 50, abs=2)
    assert img.shape[0] == pytest.approx((y1 - y0) / 25.4 * 50, abs=2)
    code, _, _ = run_cli(["calibrate", "board", p, "-o", tmp_path / "board.pdf"])
    assert code == 0 and (tmp_path / "board.pdf").read_bytes()[:4] == b"%PDF"
