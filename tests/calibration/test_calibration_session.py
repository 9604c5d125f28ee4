"""Calibration sessions through capture.sessionreader and capture.sessionwriter: colour frames from capture.mcap, results into a new calibration.mcap."""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
import pytest
import yaml

from capture import topics
from capture.sessionreader import SessionReader
from capture.sessionwriter import SessionWriter
from labsim.calibscene import CalibrationWorld
from tests.calibration.conftest import run_cli


def _write_session(folder, frames, depth: bool = False):
    folder.mkdir(parents=True, exist_ok=True)
    with SessionWriter(folder / "capture.mcap") as w:
        for f in frames:
            if depth:
                w.write_image(
                    topics.DEPTH,
                    f.depth,
                    encoding="16UC1",
                    stamp_ns=f.host_time_ns,
                    log_time_ns=f.host_time_ns,
                    sequence=f.frame_index,
                )
            w.write_image(
                topics.COLOR,
                f.rgb,
                encoding="rgb8",
                stamp_ns=f.host_time_ns,
                log_time_ns=f.host_time_ns + 1000,
                sequence=f.frame_index,
            )
    return folder


def _digest(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def ext_session(tmp_path_factory):
    d = tmp_path_factory.mktemp("sess") / "calib_2026-12-12"
    w = CalibrationWorld("extrinsics", seed=31, placements=3, hold_s=0.3, move_s=0.3)
    _write_session(d, w.kinect_frames(), depth=True)
    w.write_mocap(d / "mocap.trc")
    return d, w


@pytest.fixture(scope="module")
def calibrated(lab, ext_session):
    d, w = ext_session
    before = _digest(d / "capture.mcap")
    code, out, err = run_cli(
        [
            "calibrate",
            "extrinsics",
            d,
            "--board",
            lab["board"],
            "--intrinsics",
            lab["intrinsics"],
            "-o",
            d / "calibration.yaml",
        ]
    )
    return d, w, before, code, err


def test_extrinsics_from_session_writes_calibration_mcap(lab, calibrated):
    d, w, before, code, err = calibrated
    assert code == 0, err
    assert _digest(d / "capture.mcap") == before  # raw capture never rewritten
    with SessionReader(d, name="calibration.mcap") as r:
        info = r.camera_info("/calibration/color/camera_info")
        tf = list(r.iter_messages(["/tf_static"]))
    cal = yaml.safe_load((d / "calibration.yaml").read_text())
    np.testing.assert_allclose(np.asarray(info.k).reshape(3, 3)[0, 0], cal["camera_matrix"]["data"][0])
    assert info.distortion_model == "plumb_bob" and info.width == 640
    tr = tf[0].msg.transforms[0]
    assert tr.header.frame_id == topics.WORLD_FRAME and tr.child_frame_id == topics.COLOR_FRAME
    t_mm = np.array([tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z]) * 1000
    np.testing.assert_allclose(t_mm, cal["T_world_camera"]["translation_mm"], atol=1e-6)
    assert np.linalg.norm(t_mm - w.T_world_camera.t) < 2.0
    for p in cal["placements"]:  # registered depth (a clean plane render here) agrees with the calibrated plane
        assert p["depth_plane_mm"]["pixels"] > 500 and abs(p["depth_plane_mm"]["median"]) < 2.0
    # outputs go where -o says: a second run into another folder works and leaves the session as it was
    other = d.parent / "second"
    other.mkdir()
    listing = sorted(q.name for q in d.iterdir())
    code, _, err = run_cli(
        [
            "calibrate",
            "extrinsics",
            d,
            "--board",
            lab["board"],
            "--intrinsics",
            lab["intrinsics"],
            "-o",
            other / "calibration.yaml",
        ]
    )
    assert code == 0, err
    assert (other / "calibration.yaml").is_file() and (other / "calibration.mcap").is_file()
    assert sorted(q.name for q in d.iterdir()) == listing and _digest(d / "capture.mcap") == before
    # an -o that would land on an input (capture.yaml -> capture.mcap) is refused before any work
    code, _, err = run_cli(
        [
            "calibrate",
            "extrinsics",
            d,
            "--board",
            lab["board"],
            "--intrinsics",
            lab["intrinsics"],
            "-o",
            d / "capture.yaml",
        ]
    )
    assert code == 2 and "would overwrite an input" in err and _digest(d / "capture.mcap") == before


def test_intrinsics_from_session(lab, tmp_path):
    from calibration.inputs import open_frames

    src = open_frames([lab["intr_frames"]])

    class F:  # PNG frames of the intrinsics run, written into a session as the recorder would
        def __init__(self, i, img):
            self.frame_index, self.rgb, self.host_time_ns = i, img, 1_000_000_000 + i * 33_333_333

    _write_session(tmp_path / "intr", (F(i, img) for i, (_, img) in enumerate(src.open())))
    code, out, err = run_cli(
        ["calibrate", "intrinsics", tmp_path / "intr", "--board", lab["board"], "-o", tmp_path / "i.yaml", "--json"]
    )
    assert code == 0, err
    a = yaml.safe_load((tmp_path / "i.yaml").read_text())
    b = yaml.safe_load(lab["intrinsics"].read_text())  # same frames as PNGs, --sequence: same answer
    np.testing.assert_allclose(a["camera_matrix"]["data"], b["camera_matrix"]["data"], rtol=1e-9)
    assert any("frame " in v["label"] for v in a["views"])


def test_check_on_trial(calibrated, tmp_path):
    d, w, _, code, err = calibrated
    assert code == 0, err
    code, out, err = run_cli(["calibrate", "check", d / "calibration.yaml", d, "-o", tmp_path / "chk", "--frames", "3"])
    assert code == 0, err
    pngs = sorted((tmp_path / "chk").glob("check_*.png"))
    assert len(pngs) == 3 and "inside the image" in out
    img = cv2.imread(str(pngs[0]))
    assert img.shape == (480, 640, 3)
