"""``kinlab import png``: a depth PNG folder (+ colour, timestamps, intrinsics, joints) read back
with SessionReader equals what was written. Inputs are made here with cv2.imwrite."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import run_cli
from import_helpers import png_depth_frames, write_png_folder

JOINTS = ("H", "N", "RS", "LS", "RE", "LE", "RW", "LW", "RH", "LH", "RK", "LK", "RA", "LA")


def _joints(n, rng):
    """(n, 14, 3) metres, camera frame."""
    base = np.column_stack([rng.uniform(-0.3, 0.3, 14), rng.uniform(-0.8, 0.6, 14), rng.uniform(2.0, 2.6, 14)])
    return base[None] + rng.normal(0, 0.01, (n, 14, 3))


def _read(session):
    from capture import topics
    from capture.sessionreader import SessionReader

    with SessionReader(session) as r:
        depth = np.stack([f.image for f in r.iter_frames("depth")])
        colour = [f.image for f in r.iter_frames("color")]
        ci = r.camera_info(topics.DEPTH_INFO)
        meta = r.metadata
        st = r.frame_stamps("depth")
    gt = None
    if (session / "groundtruth.mcap").is_file():
        with SessionReader(session, "groundtruth.mcap") as g:
            gt = (
                [m.msg for m in g.iter_messages([topics.GT_JOINTS])],
                [m.msg for m in g.iter_messages([topics.GT_REFERENCE_RAW])],
                g.metadata,
            )
    return depth, colour, ci, meta, st, gt


def test_png_round_trip_with_every_side_file(tmp_path, capsys, rng):
    import cv2

    n = 7
    d = png_depth_frames(n, rng=rng)
    write_png_folder(tmp_path / "depth", d, pattern="{:06d}.png", start=100)
    cdir = tmp_path / "rgb"
    cdir.mkdir()
    rgb = rng.integers(0, 255, (n, 48, 64, 3), dtype=np.uint8)
    for i in range(n):
        cv2.imwrite(str(cdir / f"{100 + i:06d}.png"), cv2.cvtColor(rgb[i], cv2.COLOR_RGB2BGR))
    (tmp_path / "cam.json").write_text(
        json.dumps(
            {"fx": 57.1, "fy": 57.3, "cx": 31.6, "cy": 23.9, "dist": [0.1, -0.2, 0.001], "width": 64, "height": 48}
        )
    )
    t = 1305031102.175304 + np.cumsum(rng.uniform(0.030, 0.037, n))
    (tmp_path / "depth.txt").write_text(
        "# timestamp filename\n" + "".join(f"{t[i]:.6f} depth/{100 + i:06d}.png\n" for i in range(n))
    )
    J = _joints(n, rng)
    # CSV without N (derived from the shoulders), one missing value
    names = [j for j in JOINTS if j != "N"]
    cols = ["frame"] + [f"{j}_{a}" for j in names for a in "xyz"]
    lines = []
    for i in range(n):
        vals = [f"{v:.9f}" for j in names for v in J[i, JOINTS.index(j)]]
        if i == 3:
            vals[names.index("LE") * 3] = ""
        lines.append(",".join([str(100 + i)] + vals))
    (tmp_path / "joints.csv").write_text(",".join(cols) + "\n" + "\n".join(reversed(lines)) + "\n")  # any row order
    out = tmp_path / "S3_M01_T2"
    code, _, err = run_cli(
        [
            "import",
            "png",
            tmp_path / "depth",
            "-o",
            out,
            "--intrinsics",
            tmp_path / "cam.json",
            "--colour",
            cdir,
            "--timestamps",
            tmp_path / "depth.txt",
            "--joints",
            tmp_path / "joints.csv",
            "--joints-source",
            "mocap",
            "--subject",
            "S3",
            "--motion",
            "M01",
            "--trial",
            "2",
            "--dataset",
            "test set",
            "--licence",
            "CC-BY-4.0",
        ],
        capsys,
    )
    assert code == 0, err
    depth, colour, ci, meta, st, gt = _read(out)
    assert np.array_equal(depth, d)
    assert len(colour) == n and all(np.array_equal(c, rgb[i]) for i, c in enumerate(colour))
    np.testing.assert_allclose(np.array(ci.k).reshape(3, 3), [[57.1, 0, 31.6], [0, 57.3, 23.9], [0, 0, 1]])
    np.testing.assert_allclose(ci.d, [0.1, -0.2, 0.001, 0, 0])
    assert (ci.width, ci.height) == (64, 48)
    np.testing.assert_allclose([s.stamp_ns / 1e9 for s in st], t, atol=1e-6)
    assert meta["session"]["subject"] == "S3" and meta["session"]["trial"] == "2"
    assert meta["session"]["segmented"] == "false"
    assert meta["provenance"]["licence"] == "CC-BY-4.0" and meta["provenance"]["first_frame_number"] == "100"
    js, raw, gmeta = gt
    assert gmeta["groundtruth"]["source"] == "mocap"
    assert json.loads(gmeta["groundtruth"]["mapping"])["N"] == ["LS", "RS"]
    got = np.stack([np.stack([m.x, m.y, m.z], 1) for m in js])
    fl = np.stack([np.asarray(m.flags) for m in js])
    want = J.copy()
    want[:, 1] = 0.5 * (J[:, JOINTS.index("RS")] + J[:, JOINTS.index("LS")])
    want[3, JOINTS.index("LE")] = np.nan
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert fl.sum() == 2 and fl[3, JOINTS.index("LE")] == 2
    assert list(raw[0].names) == names
    assert "1 reference joint-frames flagged missing" in err


def test_png_minimal_fps_nominal_intrinsics_and_depth_scale(tmp_path, capsys, rng):
    d = png_depth_frames(4, rng=rng)
    write_png_folder(tmp_path / "depth", (d.astype(np.int64) * 5).astype(np.uint16))  # TUM: 5000 per metre
    out = tmp_path / "o"
    code, _, err = run_cli(
        ["import", "png", tmp_path / "depth", "-o", out, "--fps", "15", "--depth-scale", "5000"], capsys
    )
    assert code == 0, err
    assert "no --intrinsics given" in err
    depth, colour, ci, meta, st, gt = _read(out)
    assert np.array_equal(depth, d) and not colour and gt is None
    f = 571.26 * 64 / 640
    np.testing.assert_allclose(np.array(ci.k).reshape(3, 3), [[f, 0, 31.5], [0, f, 23.5], [0, 0, 1]])
    np.testing.assert_allclose(np.diff([s.stamp_ns for s in st]), 1e9 / 15, atol=1)
    assert meta["provenance"]["intrinsics_source"].startswith("nominal")


@pytest.mark.parametrize("fmt", ["npz", "csv"])
def test_png_joints_nan_and_frozen_flagged_not_refused(tmp_path, capsys, rng, fmt):
    n = 8
    write_png_folder(tmp_path / "depth", png_depth_frames(n, rng=rng))
    J = _joints(n, rng)
    J[2, JOINTS.index("H")] = np.nan
    J[3:7, JOINTS.index("RA")] = J[2, JOINTS.index("RA")]  # frozen for 4 frames after frame 2
    if fmt == "npz":
        jf = tmp_path / "j.npz"
        np.savez(jf, joints=J, names=np.array(JOINTS), frames=np.arange(n))
    else:
        jf = tmp_path / "j.csv"
        cols = ["frame"] + [f"{j}_{a}" for j in JOINTS for a in "xyz"]
        jf.write_text(
            ",".join(cols)
            + "\n"
            + "".join(",".join([str(i)] + [repr(float(v)) for v in J[i].reshape(-1)]) + "\n" for i in range(n))
        )
    out = tmp_path / "o"
    code, _, err = run_cli(["import", "png", tmp_path / "depth", "-o", out, "--joints", jf], capsys)
    assert code == 0, err
    assert "5 reference joint-frames flagged missing" in err and "frozen 4" in err and "non-finite 1" in err
    *_, gt = _read(out)
    fl = np.stack([np.asarray(m.flags) for m in gt[0]])
    assert fl[2, 0] == 2 and list(np.nonzero(fl[:, JOINTS.index("RA")])[0]) == [3, 4, 5, 6]
    assert gt[2]["groundtruth"]["count_missing"] == "5"
