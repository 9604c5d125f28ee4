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
    on_edge = (
        np.isclose(ring[:, 0], -s)
        | np.isclose(ring[:, 0], 8 * s)
        | np.isclose(ring[:, 1], -s)
        | np.isclose(ring[:, 1], 6 * s)
    )
    assert on_edge.all()
    assert np.all(b.marker_points[:, 2] == -b.marker_height_mm)
    assert board_from_dict(b.to_dict(), "again") == board_from_dict(b.to_dict(), "again")


def test_camera_info_round_trip():
    cam = CameraModel(640, 480, 524.8, 525.3, 318.4, 242.1, (0.19, -0.52, 0.001, -0.0008, 0.0))
    assert camera_from_info_dict(yaml.safe_load(yaml.safe_dump(camera_info_dict(cam))), "x") == cam


@pytest.mark.parametrize(
    "text,msg",
    [
        ("square_mm: 30\n", "missing 'pattern"),
        ("pattern: {cols: 8, rows: 6}\n", "missing field 'square_mm'"),
        ("pattern: {cols: 7, rows: 7}\nsquare_mm: 30\n", "ambiguous under 90"),
        (
            "pattern: {cols: 8, rows: 6}\nsquare_mm: 30\nmarkers: [{x: 0, y: 0}, {x: 10, y: 0}, {x: 20, y: 0}]\n",
            "collinear",
        ),
        (
            "pattern: {cols: 8, rows: 6}\nsquare_mm: 30\nasymmetric_marker: Z\nmarkers: [{name: A, x: 0, y: 0}]\n",
            "'Z' is not one",
        ),
        ("pattern: [8, 6\n", "not valid YAML"),
        ("pattern: {cols: .inf, rows: 6}\nsquare_mm: 30\n", "must be integers"),  # was OverflowError (fuzz)
        ("pattern: {cols: 8.5, rows: 6}\nsquare_mm: 30\n", "must be integers"),  # was read as 8 corners
    ],
)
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


def test_bad_calibration_file_for_check(tmp_path):
    bad = tmp_path / "calibration.yaml"
    cam = camera_info_dict(CameraModel(640, 480, 525.0, 525.0, 320.0, 240.0))
    bad.write_text(
        yaml.safe_dump({**cam, "T_world_camera": {"matrix": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}})
    )
    (tmp_path / "trial").mkdir()
    code, _, err = run_cli(["calibrate", "check", bad, tmp_path / "trial"])
    assert code == 2 and "not a proper rotation" in err and str(bad) in err
    bad.write_text(yaml.safe_dump(cam))
    code, _, err = run_cli(["calibrate", "check", bad, tmp_path / "trial"])
    assert code == 2 and "no T_world_camera" in err


def test_calibration_record_round_trip(tmp_path):
    from calibration.calibfile import calibration_from_dict

    cam = CameraModel(640, 480, 525.0, 526.0, 320.0, 240.0, (0.1, -0.2, 0.0, 0.0, 0.0))
    R = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    d = {
        **camera_info_dict(cam),
        "T_world_camera": {"matrix": [[*R[0], 10.0], [*R[1], -3000.0], [*R[2], 900.0], [0, 0, 0, 1]]},
        "method": "rigid",
        "board_id": "b",
        "residuals": {"marker_rms_mm": 0.3},
        "date": "d",
        "software_version": "v",
    }
    a = calibration_from_dict(yaml.safe_load(yaml.safe_dump(d)), "x")
    assert a.camera == cam and a.method == "rigid" and a.marker_rms_mm == 0.3
    p = np.array([[100.0, 200.0, 2500.0]])
    np.testing.assert_allclose(a.world_to_camera(a.camera_to_world(p)), p)
