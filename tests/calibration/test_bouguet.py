"""Published-value oracle: Bouguet's calibration of the left camera (12 of his 14 views)."""

from __future__ import annotations

import json

import numpy as np
import yaml

from tests.calibration.conftest import run_cli

# tests/data/chessboard/bouguet/published_calibration_left.txt
PUBLISHED = {"fx": 533.00371, "fy": 533.15259591, "cx": 341.58612161, "cy": 234.25940057}


def test_bouguet_intrinsics_match_published(bouguet_dir, bouguet_board, tmp_path):
    out = tmp_path / "intrinsics.yaml"
    code, stdout, err = run_cli(["calibrate", "intrinsics", bouguet_dir, "--board", bouguet_board, "-o", out, "--json"])
    assert code == 0, err
    res = json.loads(stdout)
    K = np.asarray(res["camera_matrix"]["data"]).reshape(3, 3)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    assert abs(fx / PUBLISHED["fx"] - 1) < 0.005
    assert abs(fy / PUBLISHED["fy"] - 1) < 0.005
    assert abs(cx - PUBLISHED["cx"]) < 2.0
    assert abs(cy - PUBLISHED["cy"]) < 2.0
    assert 0 < res["rms_px"] < 0.5  # RMS reported (Bouguet's toolbox reports ~0.2 px on these views)
    assert res["views_used"] == 12
    d = yaml.safe_load(out.read_text())
    assert d["distortion_model"] == "plumb_bob" and len(d["distortion_coefficients"]["data"]) == 5
    assert d["k3_estimated"] is False and d["distortion_coefficients"]["data"][4] == 0.0
    assert all(v["status"] == "used" for v in d["views"])


def test_bouguet_orientation_is_physical(bouguet_dir):
    """9x6 is not 180°-symmetric: a turned image must still give corner 0 at the black top-left square."""
    import cv2

    from calibration.detect import detect

    img = cv2.imread(str(bouguet_dir / "left01.jpg"))
    a = detect(img[:, :, ::-1], 9, 6)
    b = detect(np.ascontiguousarray(img[::-1, ::-1, ::-1]), 9, 6)
    h, w = img.shape[:2]
    b_back = np.array([w - 1, h - 1]) - b.corners  # map the turned image's corners back
    assert np.abs(a.corners - b_back).max() < 0.3


def test_wrong_pattern_size_is_named(bouguet_dir, tmp_path):
    board = tmp_path / "b.yaml"
    board.write_text("pattern: {cols: 8, rows: 6}\nsquare_mm: 30\n")
    code, _, err = run_cli(
        [
            "calibrate",
            "intrinsics",
            bouguet_dir / "left01.jpg",
            bouguet_dir / "left02.jpg",
            "--board",
            board,
            "-o",
            tmp_path / "i.yaml",
        ]
    )
    assert code == 2
    assert "says 8x6 inner corners" in err and "9x6" in err and "fix 'pattern'" in err
