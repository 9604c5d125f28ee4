"""A release of a simulated trial (the virtual lab paints a face on the head): the true head is blurred in
every colour frame where it is in view (truth/ read by the test only), verify passes and catches a
checksum mismatch, a truncated file and an interrupted export (which resumes), and the exported trial
post-processes and tracks to the same ground truth and OAE as the original."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from dataset_helpers import KINLAB, REPO, calibration_yaml, run_cli
from export_helpers import report

from dataset import faceblur

pytestmark = pytest.mark.timeout(1200)
TRIAL = "P031_M2_T1"


def true_head_box(truth_dir: Path, frame_index: int) -> tuple[int, int, int, int] | None:
    """The virtual lab's head (skin ellipsoid + hair) as a pixel box [x0, x1) x [y0, y1), from truth/:
    a sphere around the true head centre with the head's largest extent, projected by OpenCV with the
    true intrinsics (independent of the export's head box). None: not in view or not in the trial."""
    t = json.loads((truth_dir / "truth.json").read_text())
    z = np.load(truth_dir / "kinect_joints.npz")
    k = np.nonzero(z["frame_index"] == frame_index)[0]
    if k.size == 0 or not bool(z["in_trial"][k[0]]):
        return None
    H = z["joints_camera_mm"][k[0], t["joint_order"].index("H")] / 1000.0
    s = t["subject"]
    r = max(s["head_x"] + 0.005, s["head_y"], s["head_z"] + 0.008)  # the hair ellipsoid reaches past the skin
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4000, 3))
    P = H + r * v / np.linalg.norm(v, axis=1, keepdims=True)
    i = t["intrinsics"]
    K = np.array([[i["fx"], 0, i["cx"]], [0, i["fy"], i["cy"]], [0, 0, 1]], float)
    uv, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, np.asarray(i["dist_k1_k2_p1_p2_k3"], float))
    uv = uv.reshape(-1, 2)
    x0, y0 = np.floor(uv.min(0)).astype(int)
    x1, y1 = np.ceil(uv.max(0)).astype(int) + 1
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, i["width"]), min(y1, i["height"])
    if x1 <= x0 or y1 <= y0:
        return None
    return int(x0), int(y0), int(x1), int(y1)


@pytest.fixture(scope="module")
def ds(tmp_path_factory: pytest.TempPathFactory, sim_s1_m02_t1: Path) -> dict:
    base = tmp_path_factory.mktemp("export_sim")
    root = base / "ds"
    root.mkdir()
    sdir = Path(shutil.copytree(sim_s1_m02_t1, root / "S1_M02_T1"))  # the 1 s trial, simulated once (conftest.py)
    cal = calibration_yaml(root / "calibration" / "calibration.yaml", truth_json=sdir / "truth" / "truth.json")
    code, _, err = run_cli(["postproc", str(sdir), "--calibration", str(cal)])
    assert code == 0, err[-3000:]
    code, _, err = run_cli(["track", str(sdir), "--calibration", str(cal), "--no-video"])
    assert code == 0, err[-3000:]
    key = base / "lab" / "key.yaml"
    key.parent.mkdir()
    key.write_text(yaml.safe_dump({"subjects": {"S1": "P031"}, "names": ["kinlab-recorder-1"]}))
    out = base / "release"
    t0 = time.perf_counter()
    code, so, err = run_cli(["dataset", "export", str(root), str(out), "--key", str(key)])
    assert code == 0, err[-3000:]
    return {
        "root": root,
        "sdir": sdir,
        "out": out,
        "key": key,
        "base": base,
        "stdout": so,
        "s": time.perf_counter() - t0,
    }


def test_release_layout_and_verify(ds: dict) -> None:
    out = ds["out"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["LICENCE", "README.md", "SHA256SUMS", "export_report.json", "trials.csv", "trials.json", TRIAL]
    )
    files = sorted(p.name for p in (out / TRIAL).iterdir())
    assert files == sorted(
        ["calibration.yaml", "capture.mcap", "groundtruth.mcap", "mocap.trc", "subject.yaml", "tracking.mcap"]
    )
    idx = json.loads((out / "trials.json").read_text())
    assert [r["trial"] for r in idx] == [TRIAL] and idx[0]["subject"] == "P031" and idx[0]["groundtruth"]
    assert (out / "trials.csv").read_text().splitlines()[1].startswith(f"{TRIAL},P031,M2,1,")
    readme = (out / "README.md").read_text()
    for must in ("Foxglove", "make_reader", "M2", "Citation", "SHA256SUMS"):
        assert must in readme
    assert "| M2 | Raise arms sideways touching hands above head | 1 |" in readme  # Table 6.2's title
    code, so, err = run_cli(["dataset", "verify", str(out), "--key", str(ds["key"])])
    assert code == 0, so + err
    assert "OK" in so and "head box(es) checked" in so
    sub = yaml.safe_load((out / TRIAL / "subject.yaml").read_text())
    assert set(sub) == {"kinlab_subject", "units", "joints", "bones", "depth_suppression"}
    assert all(set(v) == {"length"} for v in sub["bones"].values())
    assert (out / TRIAL / "mocap.trc").read_text().split("\n")[0].split("\t")[3].strip() == "mocap.trc"


def test_true_head_fully_blurred_where_in_view(ds: dict) -> None:
    from capture.sessionreader import SessionReader

    truth = ds["sdir"] / "truth"
    in_view = blurred = 0
    published = set()
    with SessionReader(ds["out"] / TRIAL) as r:
        for f in r.iter_frames("color"):
            published.add(f.sequence)
            box = true_head_box(truth, f.sequence)
            if box is None:
                continue
            in_view += 1
            m = faceblur.blurred_mask(f.image)
            x0, y0, x1, y1 = box
            blurred += bool(m[y0:y1, x0:x1].all())
        if in_view:
            cv2.imwrite(str(ds["base"] / "blurred_frame.png"), cv2.cvtColor(f.image, cv2.COLOR_RGB2BGR))
    assert in_view >= 25 and blurred == in_view, f"{blurred}/{in_view} frames with the true head fully blurred"
    # the original shows the face unblurred (the test could fail): its head box is not constant
    with SessionReader(ds["sdir"]) as r:
        f = next(f for f in r.iter_frames("color") if true_head_box(truth, f.sequence) is not None)
        x0, y0, x1, y1 = true_head_box(truth, f.sequence)
        assert not faceblur.blurred_mask(f.image)[y0:y1, x0:x1].any()
    t = report(ds["out"])["per_trial"][0]
    c = t["colour"]
    with SessionReader(ds["sdir"]) as r:
        n_bg = r.topics["/kinect/background/color/image_raw"].count
    assert n_bg > 0 and c["dropped"]["background clip: no head position is known for it"] == n_bg
    trial_dropped = [d for d in t["dropped_colour_frames"] if d["topic"] == "/kinect/color/image_raw"]
    assert len(trial_dropped) <= 2, trial_dropped  # only frames before ground truth and tracking start
    assert c["published"] == len(published)


def test_checksum_mismatch_and_truncated_file_are_caught(ds: dict, tmp_path: Path) -> None:
    a = tmp_path / "flip"
    shutil.copytree(ds["out"], a)
    p = a / TRIAL / "groundtruth.mcap"
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0xFF
    p.write_bytes(bytes(b))
    code, so, _ = run_cli(["dataset", "verify", str(a)])
    assert code == 1 and f"{p}: checksum mismatch" in so
    t = tmp_path / "trunc"
    shutil.copytree(ds["out"], t)
    p = t / TRIAL / "capture.mcap"
    with open(p, "r+b") as fh:
        fh.truncate(p.stat().st_size * 6 // 10)
    code, so, _ = run_cli(["dataset", "verify", str(t)])
    assert code == 1 and f"{p}: checksum mismatch" in so and "half-written" in so
    # a file added after the export
    (t / TRIAL / "notes.txt").write_text("x")
    code, so, _ = run_cli(["dataset", "verify", str(t)])
    assert code == 1 and "notes.txt: not listed in SHA256SUMS" in so


def test_interrupted_export_resumes(ds: dict, tmp_path: Path) -> None:
    out = tmp_path / "rel"
    args = ["dataset", "export", str(ds["root"]), str(out), "--key", str(ds["key"])]
    proc = subprocess.Popen(KINLAB + args, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    part = out / ".kinlab-export" / "work" / TRIAL / "capture.mcap"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 300 and proc.poll() is None:
        if part.is_file() and part.stat().st_size > 0:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the export ended before it could be interrupted"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(30)
    assert not (out / TRIAL).exists()  # nothing half-written under a real name
    code, so, _ = run_cli(["dataset", "verify", str(out)])
    assert code == 1 and "unfinished export" in so
    code, _, err = run_cli(args[:3] + [str(tmp_path / "other"), "--key", str(ds["key"])])
    assert code == 0, err
    code, _, err = run_cli(args)  # the same command again: resumes
    assert code == 0 and "resuming the unfinished export" in err, err
    assert not (out / ".kinlab-export").exists()
    assert run_cli(["dataset", "verify", str(out), "--key", str(ds["key"])])[0] == 0

    def sums(d: Path) -> dict:
        return dict(reversed(ln.split("  ", 1)) for ln in (d / "SHA256SUMS").read_text().splitlines())

    a, b = sums(out), sums(ds["out"])
    trial_files = [k for k in b if k.startswith(TRIAL + "/")]
    assert len(trial_files) == 6 and all(a[k] == b[k] for k in trial_files)  # same bytes as uninterrupted
    code, _, err = run_cli(args)  # finished: a second run refuses
    assert code == 2 and "already exists" in err


def test_exported_trial_postprocesses_and_tracks_to_the_same_result(ds: dict, tmp_path: Path) -> None:
    from capture.sessionreader import SessionReader

    rel = ds["out"] / TRIAL
    cal = rel / "calibration.yaml"
    # track the published trial (capture, ground truth, subject, calibration as published)
    tr = tmp_path / "track" / TRIAL
    tr.mkdir(parents=True)
    for n in ("capture.mcap", "groundtruth.mcap", "subject.yaml"):
        shutil.copy2(rel / n, tr / n)
    code, _, err = run_cli(["track", str(tr), "--calibration", str(cal), "--no-video"])
    assert code == 0, err[-3000:]
    mine = json.loads((tr / "report" / "metrics.json").read_text())
    orig = json.loads((ds["sdir"] / "report" / "metrics.json").read_text())
    assert np.isfinite(orig["oae"]) and mine["oae"] == orig["oae"], (mine["oae"], orig["oae"])
    assert mine["oae_still"] == orig["oae_still"]
    # post-process the published raw data (capture + MOCAP export) again: the same joints
    pp = tmp_path / "pp" / TRIAL
    pp.mkdir(parents=True)
    for n in ("capture.mcap", "mocap.trc"):
        shutil.copy2(rel / n, pp / n)
    code, _, err = run_cli(["postproc", str(pp), "--calibration", str(cal)])
    assert code == 0, err[-3000:]

    def joints(p: Path) -> np.ndarray:
        with SessionReader(p, "groundtruth.mcap") as r:
            return np.array([[m.msg.x, m.msg.y, m.msg.z] for m in r.iter_messages(["/groundtruth/joints"])])

    a, b = joints(pp), joints(ds["sdir"])
    assert a.shape == b.shape and np.allclose(a, b, equal_nan=True, atol=1e-9)


def test_colour_drop_publishes_depth_only(ds: dict, tmp_path: Path) -> None:
    from capture.sessionreader import SessionReader

    out = tmp_path / "depth_only"
    code, _, err = run_cli(
        ["dataset", "export", str(ds["root"]), str(out), "--key", str(ds["key"]), "--colour", "drop"]
    )
    assert code == 0, err
    with SessionReader(out / TRIAL) as r:
        tp = r.topics
        assert "/kinect/color/image_raw" not in tp and "/kinect/background/color/image_raw" not in tp
        with SessionReader(ds["sdir"]) as o:
            assert tp["/kinect/depth/image_raw"].count == o.topics["/kinect/depth/image_raw"].count > 0
            for a, b in zip(r.iter_frames("depth"), o.iter_frames("depth"), strict=True):
                assert a.sequence == b.sequence and np.array_equal(a.image, b.image)  # depth unchanged
    assert run_cli(["dataset", "verify", str(out), "--key", str(ds["key"])])[0] == 0


def test_a_detected_face_outside_the_head_box_is_blurred_and_reported(ds: dict, tmp_path: Path) -> None:
    """The second opinion's handling: a detector (standing in for OpenCV's, absent from the 5.x wheel)
    that reports a face in the top-left corner, far from the head."""
    from capture.sessionreader import SessionReader
    from dataset.export import ExportOptions, export

    def corner_face(rgb: np.ndarray) -> list[tuple[float, float, float, float]]:
        return [(20.0, 20.0, 40.0, 40.0)]

    out = tmp_path / "rel"
    rep = export(ds["root"], out, ExportOptions(key=ds["key"], progress=False), detector=corner_face)
    c = rep["per_trial"][0]["colour"]
    assert c["published"] > 0 and c["detector_hits_outside_head_box"] == c["published"]
    with SessionReader(out / TRIAL) as r:
        for f in r.iter_frames("color"):
            assert faceblur.is_blurred(f.image, faceblur.Box(16, 16, 64, 64)), f.sequence
    with SessionReader(ds["out"] / TRIAL) as r:  # without the detector that corner is the room, unblurred
        assert not any(faceblur.is_blurred(f.image, faceblur.Box(16, 16, 64, 64)) for f in r.iter_frames("color"))


def test_colour_keep_fails_verify_unless_faces_are_allowed(ds: dict, tmp_path: Path) -> None:
    out = tmp_path / "faces"
    code, _, err = run_cli(
        ["dataset", "export", str(ds["root"]), str(out), "--key", str(ds["key"]), "--colour", "keep"]
    )
    assert code == 0, err
    code, so, _ = run_cli(["dataset", "verify", str(out), "--key", str(ds["key"])])
    assert code == 1 and "is not blurred" in so and "published without a head position" in so
    code, so, _ = run_cli(["dataset", "verify", str(out), "--key", str(ds["key"]), "--allow-faces"])
    assert code == 0, so
