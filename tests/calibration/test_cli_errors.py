"""Bad input, each through the CLI: a one-line message naming what and where, exit status 2, no traceback."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from labsim import mocapfiles
from labsim.calibscene import CalibrationWorld
from labsim.optics import RigidTransform
from tests.calibration.conftest import run_cli, write_pngs

SEED = 21


@pytest.fixture(scope="module")
def ext(tmp_path_factory):
    """A 2-placement extrinsics run as a PNG folder; MOCAP files are written per test."""
    d = tmp_path_factory.mktemp("ext")
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3)
    write_pngs(w.kinect_frames(), d / "frames")
    return d


def _noise_images(folder, n, rng):
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(folder / f"n{i:03d}.png"), rng.integers(0, 255, size=(480, 640, 3), dtype=np.uint8))


def _extr(lab, frames, mocap, out, *extra):
    return run_cli(
        [
            "calibrate",
            "extrinsics",
            frames,
            "--board",
            lab["board"],
            "--intrinsics",
            lab["intrinsics"],
            "--mocap",
            mocap,
            "-o",
            out,
            *extra,
        ]
    )


def _check(code, err, *parts):
    assert code == 2, err
    assert "Traceback" not in err
    line = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert line, err
    for p in parts:
        assert p in line[0], line[0]


def test_board_not_found_in_any_frame(lab, tmp_path, rng):
    _noise_images(tmp_path / "empty", 5, rng)
    code, _, err = run_cli(
        ["calibrate", "intrinsics", tmp_path / "empty", "--board", lab["board"], "-o", tmp_path / "i.yaml"]
    )
    _check(code, err, "no 8x6 chessboard found in any of the 5 views")
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3)
    w.write_mocap(tmp_path / "m.trc")
    code, _, err = _extr(lab, tmp_path / "empty", tmp_path / "m.trc", tmp_path / "c.yaml")
    _check(code, err, "no 8x6 chessboard found in any of the 5 colour frames")
    assert not (tmp_path / "i.yaml").exists() and not (tmp_path / "c.yaml").exists()


def test_too_few_views(lab, tmp_path, rng):
    import shutil

    used = [v["label"] for v in yaml.safe_load(lab["intrinsics"].read_text())["views"] if v["status"] == "used"]
    folder = tmp_path / "few"
    _noise_images(folder, 12, rng)
    for name in used[:3]:  # three sharp views of the held board, twelve without it
        shutil.copy(lab["intr_frames"] / name, folder / name)
    code, _, err = run_cli(["calibrate", "intrinsics", folder, "--board", lab["board"], "-o", tmp_path / "i.yaml"])
    _check(code, err, "only 3 of 15 views show the full board", "wave it through the image corners")


def test_wrong_pattern_size(lab, ext, tmp_path):
    b = yaml.safe_load(lab["board"].read_text())
    b["pattern"] = {"cols": 7, "rows": 6}
    bad = tmp_path / "board7x6.yaml"
    bad.write_text(yaml.safe_dump(b))
    code, _, err = run_cli(["calibrate", "intrinsics", lab["intr_frames"], "--board", bad, "-o", tmp_path / "i.yaml"])
    _check(code, err, str(bad), "says 7x6 inner corners", "8x6", "fix 'pattern'")
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3)
    w.write_mocap(tmp_path / "m.trc")
    code, _, err = run_cli(
        [
            "calibrate",
            "extrinsics",
            ext / "frames",
            "--board",
            bad,
            "--intrinsics",
            lab["intrinsics"],
            "--mocap",
            tmp_path / "m.trc",
            "-o",
            tmp_path / "c.yaml",
        ]
    )
    _check(code, err, "says 7x6 inner corners", "fix 'pattern'")


def test_markers_missing(lab, ext, tmp_path):
    names = [f"R{i:02d}" for i in range(1, 11)]
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3, missing_markers={1: names})
    w.write_mocap(tmp_path / "m.trc")
    code, _, err = _extr(lab, ext / "frames", tmp_path / "m.trc", tmp_path / "c.yaml")
    _check(code, err, "placement 2", "only 2", "MOCAP points but the board has 33", "see the whole board")


def test_markers_too_many(lab, ext, tmp_path, rng):
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3)
    w.write_mocap(tmp_path / "m.trc")
    trc = mocapfiles.read_trc(tmp_path / "m.trc")
    centre = np.nanmedian(trc.xyz[: trc.xyz.shape[0] // 4].reshape(-1, 3), axis=0)
    extra = centre + rng.uniform(-300, 300, size=(12, 3))  # 12 static reflections near the board
    xyz = np.concatenate([trc.xyz, np.repeat(extra[None], len(trc.xyz), 0)], axis=1)
    names = list(trc.names) + [f"X{i:02d}" for i in range(12)]
    mocapfiles.write_trc(tmp_path / "many.trc", names, xyz, trc.rate_hz)
    code, _, err = _extr(lab, ext / "frames", tmp_path / "many.trc", tmp_path / "c.yaml")
    _check(code, err, "placement 1", "MOCAP points but the board has 33", "clear other reflective objects")


def test_ambiguous_correspondence(lab, ext, tmp_path):
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3, missing_markers={0: ["A"]})
    w.write_mocap(tmp_path / "m.trc")
    code, _, err = _extr(lab, ext / "frames", tmp_path / "m.trc", tmp_path / "c.yaml")
    _check(code, err, "placement 1", "ambiguous marker correspondence", "asymmetric marker 'A' is not seen")


def test_degenerate_placements(lab, tmp_path):
    from scipy.spatial.transform import Rotation

    base = CalibrationWorld("extrinsics", seed=SEED, placements=1)
    Twb = base.T_world_camera.compose(base.keys[0])
    dR = Rotation.from_euler("z", 1.5, degrees=True).as_matrix()
    moved = RigidTransform(np.asarray(Twb.R) @ dR, np.asarray(Twb.t) + np.array([40.0, 0.0, 10.0]))
    w = CalibrationWorld("extrinsics", seed=SEED, placement_poses=[Twb, moved], hold_s=0.3, move_s=0.3)
    write_pngs(w.kinect_frames(), tmp_path / "frames")
    w.write_mocap(tmp_path / "m.trc")
    code, _, err = _extr(lab, tmp_path / "frames", tmp_path / "m.trc", tmp_path / "c.yaml")
    _check(code, err, "the 2 placements are nearly the same", "move the board to different positions and tilts")


def test_intrinsics_from_another_resolution(lab, ext, tmp_path):
    d = yaml.safe_load(lab["intrinsics"].read_text())
    d["image_width"], d["image_height"] = 1280, 960
    bad = tmp_path / "intr1280.yaml"
    bad.write_text(yaml.safe_dump(d))
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3)
    w.write_mocap(tmp_path / "m.trc")
    code, _, err = run_cli(
        [
            "calibrate",
            "extrinsics",
            ext / "frames",
            "--board",
            lab["board"],
            "--intrinsics",
            bad,
            "--mocap",
            tmp_path / "m.trc",
            "-o",
            tmp_path / "c.yaml",
        ]
    )
    _check(code, err, "images are 640x480 but the intrinsics are for 1280x960", "calibrate intrinsics")


def test_placement_count_mismatch(lab, ext, tmp_path):
    w = CalibrationWorld("extrinsics", seed=SEED + 1, placements=3, hold_s=0.3, move_s=0.3)
    w.write_mocap(tmp_path / "m.trc")
    code, _, err = _extr(lab, ext / "frames", tmp_path / "m.trc", tmp_path / "c.yaml")
    _check(code, err, "show 2 static board placement(s) but the MOCAP file", "shows 3")


@pytest.mark.parametrize("content,msg", [("hello\n", "not a TRC file"), (None, "not found")])
def test_bad_mocap_file(lab, ext, tmp_path, content, msg):
    p = tmp_path / "m.trc"
    if content is not None:
        p.write_text(content)
    code, _, err = _extr(lab, ext / "frames", p, tmp_path / "c.yaml")
    _check(code, err, str(p), msg)


def test_missing_intrinsics_and_options(lab, ext, tmp_path):
    code, _, err = run_cli(
        ["calibrate", "extrinsics", ext / "frames", "--board", lab["board"], "-o", tmp_path / "c.yaml"]
    )
    _check(code, err, "no --intrinsics given", "kinlab calibrate intrinsics")
    code, _, err = _extr(lab, ext / "frames", tmp_path / "x.trc", tmp_path / "c.yaml", "--method", "magic")
    _check(code, err, "--method must be one of rigid, virtual_lstsq")


def test_truncated_trc_and_unknown_mocap_format(lab, ext, tmp_path):
    # through the shared MOCAP reader: a TRC cut off inside its data rows, and a file of no MOCAP format
    w = CalibrationWorld("extrinsics", seed=SEED, placements=2, hold_s=0.3, move_s=0.3)
    w.write_mocap(tmp_path / "m.trc")
    lines = (tmp_path / "m.trc").read_text().splitlines(keepends=True)
    bad = tmp_path / "bad.trc"
    bad.write_text("".join(lines[:12]) + lines[12][: len(lines[12]) // 2])  # header, a few rows, half a row
    code, _, err = _extr(lab, ext / "frames", bad, tmp_path / "c.yaml")
    _check(code, err, str(bad), "truncated")
    csv = tmp_path / "x.csv"
    csv.write_text("frame,x,y,z\n1,0,0,0\n")
    code, _, err = _extr(lab, ext / "frames", csv, tmp_path / "c.yaml")
    _check(code, err, str(csv), "unknown MOCAP file type")
    assert not (tmp_path / "c.yaml").exists()
