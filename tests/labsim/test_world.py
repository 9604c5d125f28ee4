"""A simulated trial end to end: determinism, clocks, MOCAP file vs sync events, truth vs artefacts, bad input."""

import json

import ezc3d
import numpy as np
import pytest

from labsim.errors import LabsimError
from labsim.kinectrig import KinectFrame
from labsim.mocapfiles import read_trc
from labsim.world import TrialWorld


def _run(tmp, seed=0, motion="M03", seconds=0.5, **kw):
    w = TrialWorld("S1", motion, seed=seed, seconds=seconds, **kw)
    frames = list(w.kinect_frames())
    w.trigger(frames[2].host_time_ns)
    tmp.mkdir(parents=True, exist_ok=True)
    w.write_mocap(tmp / "mocap.trc")
    w.write_mocap(tmp / "mocap.c3d")
    w.write_truth(tmp / "truth")
    return w, frames


def test_same_seed_identical_different_seed_differs(tmp_path):
    _, a = _run(tmp_path / "a", seed=3)
    _, b = _run(tmp_path / "b", seed=3)
    _, c = _run(tmp_path / "c", seed=4)
    assert all(x == y for x, y in zip(a, b)) and len(a) == len(b) == 15
    for f in ("mocap.trc", "mocap.c3d"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
        assert (tmp_path / "a" / f).read_bytes() != (tmp_path / "c" / f).read_bytes()
    assert not np.array_equal(a[5].depth, c[5].depth) and not np.array_equal(a[5].rgb, c[5].rgb)
    assert a[5].host_time_ns != c[5].host_time_ns


def test_frame_record_roundtrip(tmp_path):
    w = TrialWorld("S2", "M01", seed=1, seconds=0.1)
    f = next(iter(w.kinect_frames()))
    assert KinectFrame.from_dict(f.to_dict()) == f
    assert f.depth.shape == (480, 640) and f.depth.dtype == np.uint16
    assert f.rgb.shape == (480, 640, 3) and f.rgb.dtype == np.uint8


def test_kinect_timing(tmp_path):
    w = TrialWorld("S1", "M03", seed=2, seconds=1.0, background_seconds=0.2)
    fr = list(w.kinect_frames())
    assert [f.phase for f in fr[:7]] == ["background"] * 6 + ["trial"]
    assert [f.frame_index for f in fr] == list(range(1, 37))
    dts = np.diff([f.device_timestamp_us for f in fr])
    assert abs(np.median(dts) - 33333) < 200 and dts.std() > 5  # 30 Hz with jitter
    hts = np.array([f.host_time_ns for f in fr])
    assert np.all(np.diff(hts) > 0)
    # device clock is not the host clock: offsets differ by far more than a frame
    assert abs(hts[0] / 1000 - fr[0].device_timestamp_us) > 1e6
    # host arrival is after the true exposure (one-sided latency)
    assert np.all(hts - w.kinect_exposure_ns() > 0)


def test_mocap_file_matches_link_events_and_truth(tmp_path):
    w, fr = _run(tmp_path, seed=5, motion="M02", seconds=1.0)
    ev = w.mocap_link_events(fr[0].host_time_ns, fr[-1].host_time_ns + 2_000_000_000)
    assert ev[0].kind == "trigger"
    fev = [e for e in ev if e.kind == "frame"]
    trc = read_trc(tmp_path / "mocap.trc")
    c3d = ezc3d.c3d(str(tmp_path / "mocap.c3d"))
    assert trc.frames[0] == fev[0].mocap_frame == 1 and trc.frames[-1] == fev[-1].mocap_frame
    assert c3d["header"]["points"]["first_frame"] + 1 == trc.frames[0]
    assert c3d["parameters"]["POINT"]["RATE"]["value"][0] == trc.rate_hz == 200.0
    truth = json.loads((tmp_path / "truth" / "truth.json").read_text())
    mc = truth["mocap_clock"]
    # the first frame arrives at the host after the MOCAP start latency plus receive latency
    assert fev[0].host_time_ns - mc["trigger_host_ns"] >= mc["start_latency_ns"]
    # exported labelled markers = true markers + sub-mm noise where visible
    t = np.load(tmp_path / "truth" / "mocap_truth.npz")
    K = len(w.marker_names)
    assert list(trc.names[:K]) == list(w.marker_names)
    err = trc.xyz[:, :K] - t["markers_mm"]
    ok = np.isfinite(err).all(axis=2)
    assert ok.mean() > 0.5
    assert np.median(np.abs(err[ok])) < 1.0
    assert np.array_equal(~ok, ~t["visible"]) or truth["mocap_injections"]


def test_truth_joints_lie_on_the_depth_body(tmp_path):
    """Virtual-lab oracle: true joints projected with the true intrinsics land on body pixels whose
    depth is a few cm in front of the joint centre (depth suppression, thesis §6.3)."""
    w, fr = _run(tmp_path, seed=0, motion="M03", seconds=0.5)
    k = np.load(tmp_path / "truth" / "kinect_joints.npz")
    Jc = k["joints_camera_mm"][10]
    uv = w.optics.project(Jc)
    f = fr[10]
    hits = 0
    for j in (0, 1, 8, 9):  # head, neck, hips: facing the camera
        u, v = np.round(uv[j]).astype(int)
        d = f.depth[v - 2 : v + 3, u - 2 : u + 3]
        d = d[d > 0]
        if d.size:
            hits += 1
            assert 20 < Jc[j, 2] - np.median(d) < 200
    assert hits >= 3


def test_chair_in_scene_for_m20():
    w = TrialWorld("S3", "M20", seed=0, seconds=0.1)
    assert w.scene.chair is not None and len(w.scene.boxes) > 8
    assert TrialWorld("S3", "M03", seed=0, seconds=0.1).scene.chair is None


def test_amc_motion_world(test_data):
    cmu = test_data / "cmu"
    w = TrialWorld("S4", f"amc:{cmu / '35.asf'}:{cmu / '35_01.amc'}", seed=0, seconds=0.2)
    assert w.motion_name.startswith("amc:35.asf")
    assert len(list(w.kinect_frames())) == 6


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(subject="S7"), "unknown subject"),
        (dict(motion="M99"), "unknown motion"),
        (dict(motion="amc:only.asf"), "amc:SKELETON.asf:MOTION.amc"),
        (dict(motion="amc:/nope.asf:/nope.amc"), "does not exist"),
        (dict(seed=-1), "seed"),
        (dict(trial=0), "trial"),
        (dict(seconds=-2.0), "seconds"),
        (dict(mocap_rate_hz=-200.0), "mocap_rate_hz"),
        (dict(background_seconds=-1.0), "background_seconds"),
        (dict(markerset="vicon"), "unknown marker set"),
    ],
)
def test_bad_parameters(kw, msg):
    args = dict(subject="S1", motion="M01")
    args.update(kw)
    with pytest.raises(LabsimError, match=msg):
        TrialWorld(**args)


def test_mocap_before_trigger_and_double_trigger(tmp_path):
    w = TrialWorld("S1", "M01", seconds=0.2)
    with pytest.raises(LabsimError, match="trigger"):
        w.write_mocap(tmp_path / "m.trc")
    assert w.mocap_link_events(0, 10**18) == []
    w.trigger(w.rig.exposure_ns(0))
    with pytest.raises(LabsimError, match="already triggered"):
        w.trigger(w.rig.exposure_ns(1))
    with pytest.raises(LabsimError, match="format"):
        w.write_mocap(tmp_path / "m.txt")
