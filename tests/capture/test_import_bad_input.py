"""Bad input to ``kinlab import``: each case through the CLI — exit 2, ``kinlab: error:`` naming the
file / variable / frame and what to do, no traceback, nothing left behind. Inputs are made here
(scipy.io.savemat, cv2.imwrite), so these tests run from a bare clone."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_cli
from import_helpers import png_depth_frames, utd_depth, utd_skeleton, write_png_folder, write_utd


def _fails(args, capsys, *words):
    code, out, err = run_cli(args, capsys)
    assert code == 2, (code, out, err)
    assert "kinlab: error:" in err and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    return err


def _nothing_left(tmp_path, out):
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]


# --------------------------------------------------------------------------- UTD-MHAD


@pytest.mark.parametrize(
    "case, words",
    [
        ("no_depth_var", ["a1_s1_t1_depth.mat", "no variable 'd_depth'", "'depth'"]),
        ("no_skel_var", ["a1_s1_t1_skeleton.mat", "no variable 'd_skel'"]),
        ("no_skel_file", ["a1_s1_t1_skeleton.mat", "no such file"]),
        ("frame_mismatch", ["a1_s1_t1_skeleton.mat", "'d_skel' has 10 frames", "'d_depth' has 12"]),
        ("metres_float", ["'d_depth'", "floating point", "metres", "uint16"]),
        ("disparity", ["'d_depth'", "11-bit raw disparity", "millimetres"]),
        ("centimetres", ["'d_depth'", "median non-zero depth 250", "nearer than any Kinect"]),
        ("wrong_shape", ["'d_depth' has shape (480, 640, 12)", "(240, 320, frames)"]),
        ("skel_mm", ["'d_skel'", "millimetres"]),
        ("not_mat", ["a1_s1_t1_depth.mat", "cannot read it as a MATLAB file"]),
    ],
)
def test_utd_bad_input(tmp_path, capsys, rng, case, words):
    src = tmp_path / "src"
    d, s = utd_depth(12), utd_skeleton(12, rng)
    kw: dict = {}
    if case == "no_depth_var":
        kw["depth_var"] = "depth"
    elif case == "no_skel_var":
        kw["skel_var"] = "skeleton"
    elif case == "frame_mismatch":
        kw["skel"] = s[:, :, :10]
    elif case == "metres_float":
        kw["depth"] = d.astype(np.float64) / 1000.0
    elif case == "disparity":
        disp = np.where(d > 0, 780, 2047).astype(np.uint16)  # raw 11-bit: 2047 = no reading
        kw["depth"] = disp
    elif case == "centimetres":
        kw["depth"] = (d // 10).astype(np.uint16)
    elif case == "wrong_shape":
        kw["depth"] = np.zeros((480, 640, 12), np.uint16) + 2000
    elif case == "skel_mm":
        kw["skel"] = s * 1000.0
    dp = write_utd(src, n=12, **kw)
    if case == "no_skel_file":
        (src / "a1_s1_t1_skeleton.mat").unlink()
    if case == "not_mat":
        dp.write_bytes(b"this is not a MATLAB file at all" * 10)
    out = tmp_path / "out"
    _fails(["import", "utd-mhad", dp, "-o", out], capsys, *words)
    _nothing_left(tmp_path, out)


def test_utd_not_a_utd_name_and_empty_folder(tmp_path, capsys):
    p = tmp_path / "recording.mat"
    p.write_bytes(b"x")
    _fails(["import", "utd-mhad", p, "-o", tmp_path / "o"], capsys, "recording.mat", "a1_s1_t1_depth.mat")
    (tmp_path / "empty").mkdir()
    _fails(["import", "utd-mhad", tmp_path / "empty", "-o", tmp_path / "o"], capsys, "no UTD-MHAD depth files")
    _fails(["import", "utd-mhad", tmp_path / "nothing", "-o", tmp_path / "o"], capsys, "no such file or folder")


def test_utd_folder_with_one_bad_sequence_leaves_nothing(tmp_path, capsys, rng):
    src = tmp_path / "src"
    write_utd(src, a=1, s=1, n=12, rng=rng)
    write_utd(src, a=2, s=1, n=12, skel=utd_skeleton(9, rng))  # second in order: fails after the first was written
    out = tmp_path / "utd"
    _fails(["import", "utd-mhad", src, "-o", out], capsys, "a2_s1_t1_skeleton.mat", "9 frames")
    _nothing_left(tmp_path, out)


def test_existing_output_needs_force_and_force_replaces_only_imports(tmp_path, capsys, rng):
    dp = write_utd(tmp_path / "src", n=12, rng=rng)
    out = tmp_path / "S1_A01_T1"
    assert run_cli(["import", "utd-mhad", dp, "-o", out], capsys)[0] == 0
    before = (out / "capture.mcap").read_bytes()
    _fails(["import", "utd-mhad", dp, "-o", out], capsys, f"{out} already exists", "--force")
    assert (out / "capture.mcap").read_bytes() == before
    code, _, err = run_cli(["import", "utd-mhad", dp, "-o", out, "--force"], capsys)
    assert code == 0, err
    assert (out / "capture.mcap").is_file() and not list(tmp_path.glob(".S1_A01_T1.*"))
    other = tmp_path / "my_thesis"
    other.mkdir()
    (other / "chapter1.tex").write_text("precious")
    _fails(["import", "utd-mhad", dp, "-o", other, "--force"], capsys, "not the output of an earlier `kinlab import`")
    assert (other / "chapter1.tex").read_text() == "precious"
    # a recorded (not imported) session is not replaced either
    rec = tmp_path / "recorded"
    assert run_cli(["record", rec, "--device", "pattern:frames=3", "--no-status"], capsys)[0] == 0
    _fails(["import", "utd-mhad", dp, "-o", rec, "--force"], capsys, "not the output of an earlier")


def test_utd_nan_frozen_zero_joints_are_flagged_counted_and_warned(tmp_path, capsys, rng):
    from capture import topics
    from capture.sessionreader import SessionReader

    s = utd_skeleton(20, rng)
    s[10, :, 4] = np.nan  # right_wrist NaN in frame 4
    s[2, :, 6] = 0.0  # spine (0, 0, 0) in frame 6: not in the 14, raw only
    s[14, :, 8:14] = s[14, :, 7:8]  # left_ankle frozen: frames 8..13 repeat frame 7
    s[4, :, 15:17] = s[4, :, 14:15]  # left_shoulder repeats twice only: not frozen (< 3)
    dp = write_utd(tmp_path / "src", n=20, skel=s)
    out = tmp_path / "o"
    code, _, err = run_cli(["import", "utd-mhad", dp, "-o", out], capsys)
    assert code == 0, err
    assert "warning" in err and "8 reference joint-frames flagged missing" in err
    assert "non-finite 1" in err and "zero/behind the camera 1" in err and "frozen 6" in err
    with SessionReader(out, "groundtruth.mcap") as g:
        js = {m.msg.kinect_frame: m.msg for m in g.iter_messages([topics.GT_JOINTS])}
        raw = {m.msg.kinect_frame: m.msg for m in g.iter_messages([topics.GT_REFERENCE_RAW])}
        meta = g.metadata["groundtruth"]
    names = list(js[0].names)
    fl = np.stack([np.asarray(js[t].flags) for t in range(20)])
    assert fl[4, names.index("RW")] == 2 and np.isnan(js[4].x[names.index("RW")])
    assert list(np.nonzero(fl[:, names.index("LA")])[0]) == list(range(8, 14))
    assert fl[:, names.index("LS")].sum() == 0 and fl[:, names.index("N")].sum() == 0
    assert fl.sum() == 2 * 7
    assert np.asarray(raw[6].flags)[2] == 2 and fl[6].sum() == 0
    assert meta["count_missing"] == "8" and meta["count_frozen"] == "6" and meta["count_frames_with_missing_14"] == "7"


# --------------------------------------------------------------------------- PNG folders


def _png_src(tmp_path, n=6, **kw):
    d = png_depth_frames(n)
    write_png_folder(tmp_path / "depth", d, **kw)
    return tmp_path / "depth", d


def test_png_gap_in_numbering(tmp_path, capsys):
    src, _ = _png_src(tmp_path, 8)
    (src / "depth_00003.png").unlink()
    (src / "depth_00004.png").unlink()
    out = tmp_path / "o"
    _fails(
        ["import", "png", src, "-o", out], capsys, "gap", "2 frame number(s) missing", "first: 3, 4", "after frame 2"
    )
    _nothing_left(tmp_path, out)


def test_png_mixed_sizes(tmp_path, capsys):
    import cv2

    src, d = _png_src(tmp_path, 5)
    cv2.imwrite(str(src / "depth_00003.png"), np.full((60, 80), 2000, np.uint16))
    out = tmp_path / "o"
    _fails(["import", "png", src, "-o", out], capsys, "depth_00003.png", "80x60", "first frame's 64x48")
    _nothing_left(tmp_path, out)


def test_png_8bit(tmp_path, capsys):
    import cv2

    src, d = _png_src(tmp_path, 4)
    cv2.imwrite(str(src / "depth_00002.png"), (d[2] // 20).astype(np.uint8))
    _fails(["import", "png", src, "-o", tmp_path / "o"], capsys, "depth_00002.png", "8-bit PNG", "16-bit")
    _nothing_left(tmp_path, tmp_path / "o")


@pytest.mark.parametrize(
    "kind, words",
    [
        ("tum_scale", ["depth_00000.png", "farther than a Kinect v1", "--depth-scale"]),
        ("disparity", ["depth_00000.png", "11-bit raw disparity"]),
        ("mixed_names", ["2 different patterns"]),
        ("no_pngs", ["no .png files"]),
    ],
)
def test_png_units_and_names(tmp_path, capsys, kind, words):
    import cv2

    d = png_depth_frames(3)
    if kind == "tum_scale":
        d = (d.astype(np.int64) * 5).astype(np.uint16)  # 5000 units per metre
    elif kind == "disparity":
        d = np.where(d > 0, 700, 2047).astype(np.uint16)
    src = tmp_path / "depth"
    if kind == "no_pngs":
        src.mkdir()
        (src / "readme.txt").write_text("x")
    else:
        write_png_folder(src, d)
    if kind == "mixed_names":
        cv2.imwrite(str(src / "frame3.png"), d[0])
    _fails(["import", "png", src, "-o", tmp_path / "o"], capsys, *words)


@pytest.mark.parametrize(
    "kind, words",
    [
        ("intr_missing_fy", ["--intrinsics", "no 'fy'"]),
        ("intr_size", ["--intrinsics", "width 640", "64x48"]),
        ("ts_count", ["--timestamps", "5 times for 6 depth frames"]),
        ("ts_order", ["--timestamps", "do not increase at frame 3", "depth_00003.png"]),
        ("ts_name", ["--timestamps", "no line for 1 depth file", "depth_00005.png"]),
        ("joints_mm", ["--joints", "millimetres"]),
        ("joints_header", ["--joints", "columns RSx,RS_y,RS_z are not <name>_x,<name>_y,<name>_z"]),
        ("joints_rows", ["--joints", "no row for frame(s) [5]"]),
        ("joints_names", ["--joints", "none of the names"]),
        ("colour_missing", ["--colour", "no colour image for frame number(s) [4]"]),
        ("colour_size", ["rgb_00000.png", "differs from the depth's 64x48"]),
    ],
)
def test_png_side_files(tmp_path, capsys, kind, words):
    import cv2

    src, d = _png_src(tmp_path, 6)
    args = ["import", "png", src, "-o", tmp_path / "o"]
    f = tmp_path / "side"
    if kind.startswith("intr"):
        f = f.with_suffix(".yaml")
        f.write_text(
            "fx: 500\ncx: 32\ncy: 24\n"
            if kind == "intr_missing_fy"
            else "fx: 500\nfy: 500\ncx: 32\ncy: 24\nwidth: 640\nheight: 480\n"
        )
        args += ["--intrinsics", f]
    elif kind.startswith("ts"):
        t = [0.0, 0.033, 0.066, 0.05, 0.13, 0.16]
        if kind == "ts_count":
            f.write_text("\n".join(map(str, t[:5])))
        elif kind == "ts_order":
            f.write_text("# seconds\n" + "\n".join(map(str, t)))
        else:
            f.write_text("".join(f"{i / 30} depth/depth_{i:05d}.png\n" for i in range(5)))
        args += ["--timestamps", f]
    elif kind.startswith("joints"):
        f = f.with_suffix(".csv")
        cols = ["frame"] + [f"{j}_{a}" for j in ("RS", "LS") for a in "xyz"]
        if kind == "joints_header":
            cols[1] = "RSx"
        if kind == "joints_names":
            cols = ["frame"] + [f"{j}_{a}" for j in ("wrist", "elbow") for a in "xyz"]
        z = 2500.0 if kind == "joints_mm" else 2.5
        rows = [[i, 0.1, 0.0, z, -0.1, 0.0, z] for i in range(5 if kind == "joints_rows" else 6)]
        f.write_text(",".join(cols) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
        args += ["--joints", f]
    elif kind.startswith("colour"):
        cdir = tmp_path / "rgb"
        cdir.mkdir()
        for i in range(6):
            if kind == "colour_missing" and i == 4:
                continue
            size = (48, 64, 3) if kind == "colour_missing" else (96, 128, 3)
            cv2.imwrite(str(cdir / f"rgb_{i:05d}.png"), np.full(size, 100, np.uint8))
        args += ["--colour", cdir]
    _fails(args, capsys, *words)
    _nothing_left(tmp_path, tmp_path / "o")


def test_bad_options(tmp_path, capsys):
    src, _ = _png_src(tmp_path, 3)
    _fails(["import", "png", src, "-o", tmp_path / "o", "--fps", "0"], capsys, "--fps 0")
    _fails(["import", "png", src, "-o", tmp_path / "o", "--depth-scale", "-1"], capsys, "--depth-scale")
    _fails(["import", "png", src, "-o", tmp_path / "o", "--frozen-frames", "0"], capsys, "--frozen-frames 0")
    _fails(["import", "png", tmp_path / "nope", "-o", tmp_path / "o"], capsys, "no such folder")


def test_a_killed_imports_temporary_is_hidden_and_removed_by_the_next(tmp_path, capsys, rng):
    from capture.atomic import is_temp

    dp = write_utd(tmp_path / "src", n=12, rng=rng)
    out = tmp_path / "S1_A01_T1"
    stale = tmp_path / ".S1_A01_T1.999999999.tmp"  # what a SIGKILLed import (pid gone) leaves
    stale.mkdir()
    (stale / "capture.mcap").write_bytes(b"\x89MCAP0\r\n half a file")
    assert is_temp(stale) and not out.exists()
    assert run_cli(["import", "utd-mhad", dp, "-o", out], capsys)[0] == 0
    assert not stale.exists() and (out / "capture.mcap").is_file()
