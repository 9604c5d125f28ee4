"""``kinlab track`` on imported sessions (``kinlab import``): no calibration.yaml (the capture's
CameraInfo), no subject.yaml (bones from the reference skeleton or from depth), segmented depth,
and the still-pose baseline in the outputs — on a rendered body (truth) and on real UTD-MHAD
depth (the Kinect SDK skeleton as reference)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import render as rd

from tracker import skeleton as sk

KINLAB = [sys.executable, "-m", "kinlab"]


def _run(*args, cwd=None):
    return subprocess.run([*KINLAB, *args], capture_output=True, text=True, timeout=600, cwd=cwd)


@pytest.fixture(scope="module")
def png_session(tmp_path_factory):
    """A rendered person raising the right arm, imported as a PNG folder with intrinsics and joints."""
    import cv2

    tmp = tmp_path_factory.mktemp("png")
    dims = sk.default_dims(1.75)
    T = 16
    X = np.repeat(sk.rest_state(tz=2.8)[None], T, axis=0)
    X[:, sk.DOF["rsho_z"]] = 0.3 + 1.2 * np.sin(np.linspace(0, np.pi, T))
    P = sk.forward_kinematics(X, dims)
    (tmp / "depth").mkdir()
    for i in range(T):
        d = rd.render(P[i], wall_mm=9000)
        d[d >= 9000] = 0
        cv2.imwrite(str(tmp / "depth" / f"{i:04d}.png"), d)
    K = rd.K
    (tmp / "cam.yaml").write_text(
        f"fx: {K[0, 0]}\nfy: {K[1, 1]}\ncx: {K[0, 2]}\ncy: {K[1, 2]}\nwidth: {rd.W}\nheight: {rd.H}\n"
    )
    J = P[:, sk.EVAL_INDEX]
    np.savez(tmp / "joints.npz", joints=J, names=np.array(sk.EVAL_JOINTS))
    out = tmp / "S9_M01_T1"
    r = _run(
        "import",
        "png",
        str(tmp / "depth"),
        "-o",
        str(out),
        "--intrinsics",
        str(tmp / "cam.yaml"),
        "--joints",
        str(tmp / "joints.npz"),
        "--segmented",
        "--subject",
        "S9",
        "--motion",
        "M01",
    )
    assert r.returncode == 0, r.stderr
    return out


def test_imported_session_tracks_without_calibration_or_subject_file(png_session):
    r = _run("track", str(png_session), "--no-video", "--force", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert "CameraInfo" in doc["camera"] and "groundtruth.mcap" in doc["subject_from"]
    assert doc["status_counts"]["partly out of view"] == 0  # segmented: the whole image is the view window
    assert doc["oae"] is not None and doc["oae_still"] is not None
    assert doc["moving_joints"] and "RW" in doc["moving_joints"]
    assert doc["oae"] < doc["oae_still"] and doc["oae_moving"] < 0.5 * doc["oae_still_moving"]
    r = _run("evaluate", str(png_session))
    assert r.returncode == 0 and "still-pose baseline" in r.stdout, r.stdout + r.stderr


def test_imported_session_tracks_with_no_reference_at_all(png_session):
    r = _run("track", str(png_session), "--no-video", "--force", "--json", "--init", "auto", "--subject-from", "depth")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert "depth alone" in doc["subject_from"]
    assert doc["oae"] < 0.12  # scored against the rendered truth, bones and start measured from depth only


def test_unknown_subject_source_is_refused(png_session):
    r = _run("track", str(png_session), "--no-video", "--force", "--subject-from", "mocap")
    assert r.returncode == 2 and "kinlab: error:" in r.stderr and "--subject-from" in r.stderr
    assert "Traceback" not in r.stderr


def test_real_utd_sequence_beats_the_still_pose(shared_file, tmp_path):
    """Real Kinect v1 depth of a person (UTD-MHAD a3 'wave', subject 1): the tracker must beat
    holding its own first-frame pose, overall and on the moving joints."""
    mat = shared_file("utd_mhad/a3_s1_t1_depth.mat")
    out = tmp_path / "utd"
    r = _run("import", "utd-mhad", str(mat), "-o", str(out))
    assert r.returncode == 0, r.stderr
    s = (
        next(p for p in out.iterdir() if (p / "capture.mcap").is_file())
        if not (out / "capture.mcap").is_file()
        else out
    )
    r = _run("track", str(s), "--no-video", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["oae"] < doc["oae_still"] and doc["oae_moving"] < doc["oae_still_moving"], doc
    assert doc["oae"] < 0.09
