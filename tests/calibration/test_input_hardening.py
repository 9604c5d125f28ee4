"""Damaged calibration inputs through the CLI (issue 11): intrinsics with NaN/inf, YAML that is not
UTF-8, and a board file that does not describe the board (residual gate, calibration/sanity.py)."""

from __future__ import annotations

import pytest
import yaml

from labsim.calibscene import CalibrationWorld
from tests.calibration.conftest import run_cli, write_pngs

SEED = 21


@pytest.fixture(scope="module")
def run2(tmp_path_factory):
    """A 2-placement extrinsics run (PNG folder) and its MOCAP export."""
    d = tmp_path_factory.mktemp("hard")
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3)
    write_pngs(w.kinect_frames(), d / "frames")
    w.write_mocap(d / "m.trc")
    return d


def _extr(lab, run2, out, board=None, intrinsics=None, *extra):
    return run_cli(
        [
            "calibrate",
            "extrinsics",
            run2 / "frames",
            "--board",
            board or lab["board"],
            "--intrinsics",
            intrinsics or lab["intrinsics"],
            "--mocap",
            run2 / "m.trc",
            "-o",
            out,
            *extra,
        ]
    )


def _error(code, err):
    assert code == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert len(lines) == 1, err
    return lines[0]


def _board_with(lab, tmp_path, name, **fields):
    b = yaml.safe_load(lab["board"].read_text())
    b.update(fields)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(b))
    return p


def test_good_run_passes_the_gate_without_warning(lab, run2, tmp_path):
    code, out, err = _extr(lab, run2, tmp_path / "c.yaml")
    assert code == 0, err
    rms = yaml.safe_load((tmp_path / "c.yaml").read_text())["residuals"]["marker_rms_mm"]
    assert rms < 2.0 and "well above a good run" not in out


def test_wrong_square_size_stops_the_calibration(lab, run2, tmp_path):
    """The probe's case: square_mm 70 for the 80 mm board gave marker RMS 45 mm, written with exit 0."""
    bad = _board_with(lab, tmp_path, "board70.yaml", square_mm=70.0)
    line = _error(*_extr(lab, run2, tmp_path / "c.yaml", bad)[::2])
    assert "--max-marker-rms" in line and "nothing written" in line
    assert f"square_mm in the board file {bad} is 70 mm" in line and "fit a 80.0 mm square" in line
    assert not (tmp_path / "c.yaml").exists()


def test_slightly_wrong_square_size_warns_and_the_limit_is_an_option(lab, run2, tmp_path):
    bad = _board_with(lab, tmp_path, "board78.yaml", square_mm=78.0)
    code, out, err = _extr(lab, run2, tmp_path / "c.yaml", bad)
    assert code == 0, err
    assert "well above a good run" in out and "fit a 80.0 mm square" in out
    line = _error(*_extr(lab, run2, tmp_path / "c2.yaml", bad, None, "--max-marker-rms", "3")[::2])
    assert "> 3 mm (--max-marker-rms)" in line and "square_mm" in line
    assert not (tmp_path / "c2.yaml").exists()


def test_wrong_marker_height_is_named(lab, run2, tmp_path):
    bad = _board_with(lab, tmp_path, "board_h.yaml", marker_height_mm=60.0)
    code, out, err = _extr(lab, run2, tmp_path / "c.yaml", bad, None, "--max-marker-rms", "5")
    line = _error(code, err)
    assert f"marker_height_mm in the board file {bad} is 60 mm" in line and "fit 7.0 mm above the board" in line


@pytest.mark.parametrize(
    "key,index,value,named",
    [
        ("camera_matrix", 0, float("nan"), "camera_matrix.data[0] (fx) is nan"),
        ("camera_matrix", 2, float("inf"), "camera_matrix.data[2] (cx) is inf"),
        ("camera_matrix", 4, 1e308, "camera_matrix fy is 1e+308"),
        ("camera_matrix", 4, 1e-308, "camera_matrix fy is 1e-308 px; a focal length lies in [0.64, "),
        ("distortion_coefficients", 0, float("nan"), "distortion_coefficients.data[0] (k1) is nan"),
        ("distortion_coefficients", 4, float("-inf"), "distortion_coefficients.data[4] (k3) is -inf"),
    ],
)
def test_damaged_intrinsics_refused(lab, run2, tmp_path, key, index, value, named):
    """Was `LinAlgError: SVD did not converge` (a traceback) for NaN/inf in fx, cx or a coefficient, and for
    fy 1e-308 (bench/fuzz_text.py intrinsics.extrinsics, seed 3102, case 722: finite, > 0, but rays overflow)."""
    d = yaml.safe_load(lab["intrinsics"].read_text())
    d[key]["data"][index] = value
    bad = tmp_path / "intrinsics.yaml"
    bad.write_text(yaml.safe_dump(d))
    line = _error(*_extr(lab, run2, tmp_path / "c.yaml", None, bad)[::2])
    assert str(bad) in line and named in line and "kinlab calibrate intrinsics" in line


@pytest.mark.parametrize("which", ["board", "intrinsics"])
def test_yaml_not_utf8_refused(lab, run2, tmp_path, which):
    raw = lab[which].read_bytes()
    cut = raw.index(b"\n") + 1
    bad = tmp_path / f"{which}.yaml"
    bad.write_bytes(raw[:cut] + b"# \xff\xfe\n" + raw[cut:])
    args = (bad, None) if which == "board" else (None, bad)
    line = _error(*_extr(lab, run2, tmp_path / "c.yaml", *args)[::2])
    assert str(bad) in line and "line 2: byte 0xff is not UTF-8" in line and "save it as UTF-8" in line
    if which == "board":
        line = _error(
            *run_cli(["calibrate", "intrinsics", lab["intr_frames"], "--board", bad, "-o", tmp_path / "i.yaml"])[::2]
        )
        assert "line 2: byte 0xff is not UTF-8" in line


@pytest.mark.parametrize("field,value", [("square_mm", 1e308), ("border_mm", 1e12), ("marker_height_mm", 5e4)])
def test_board_absurd_sizes_refused(lab, tmp_path, field, value):
    """Found by bench/fuzz_text.py: square_mm 1e308 reached matplotlib ('figure size must be positive finite')."""
    bad = _board_with(lab, tmp_path, "huge.yaml", **{field: value})
    line = _error(*run_cli(["calibrate", "board", bad, "-o", tmp_path / "b.png"])[::2])
    assert str(bad) in line and f"field '{field}'" in line and "no calibration board is 10 m across" in line
