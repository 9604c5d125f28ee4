"""Issue 15: the virtual Kinect's drift and stamp latency belong to its serial and host (as real hardware),
the calibration scenes share the trial's clock model, and the sync-gesture scene."""

from __future__ import annotations

import numpy as np
import pytest

from kinlab.__main__ import main
from labsim.calibscene import CalibrationWorld
from labsim.errors import LabsimError
from labsim.kinect import KinectClock, device_host_timing


def test_timing_is_a_function_of_serial_and_host_only() -> None:
    a = device_host_timing("A00366A00001045A", "lab-pc")
    assert a == device_host_timing("A00366A00001045A", "lab-pc")
    other_dev = device_host_timing("A00366A00002045A", "lab-pc")
    other_host = device_host_timing("A00366A00001045A", "lab-pc-2")
    assert other_dev != a and other_host[1] != a[1]
    assert other_host[0] == a[0]  # the crystal's drift is the device's, whatever the host
    lats = [device_host_timing(f"SER{i}", "h")[1] for i in range(200)]
    assert 10e6 <= min(lats) and max(lats) <= 18e6 and np.std(lats) > 1.5e6  # spread over 10–18 ms
    c1 = KinectClock.random(np.random.default_rng(1), device_serial="S", host="H")
    c2 = KinectClock.random(np.random.default_rng(2), device_serial="S", host="H")
    assert (c1.latency_min_ns, c1.drift_ppm) == (c2.latency_min_ns, c2.drift_ppm)
    assert c1.device_offset_us != c2.device_offset_us
    with pytest.raises(LabsimError, match="device serial and host"):
        device_host_timing("", "lab-pc")


def test_gesture_scene_moves_and_reports_the_mocap_clock() -> None:
    w = CalibrationWorld("gesture", seed=3, gesture_s=1.5, device_serial="S", host="H")
    assert w.n_frames >= 40 and set(w._phase) == {"gesture"}
    t = [np.asarray(w.board_pose_camera(i).t) for i in range(w.n_frames)]
    step = np.linalg.norm(np.diff(t, axis=0), axis=1)
    assert (step[1:-1] > 1.0).mean() > 0.8  # moving nearly all the time (no holds)
    assert w.mocap_link_events(0, 2 * 10**18) == []  # nothing before the trigger
    t0 = int(w.kinect_exposure_ns()[0]) + 2_000_000
    w.trigger(t0)
    ev = w.mocap_link_events(t0, int(w.kinect_exposure_ns()[-1]) + 10**9)
    frames = [e.mocap_frame for e in ev if e.kind == "frame"]
    assert sorted(frames) == list(range(1, w.mocap_n_frames + 1))  # every frame once (in receive order)
    # MOCAP sample j lies at its true host time on the Kinect's frame axis
    h = w.mocap_host_ns()
    j = np.array([0, len(h) // 3])  # within the Kinect recording (MOCAP runs 0.4 s past its end)
    k = w.mocap_frame_to_kinect(j)
    expo = w.kinect_exposure_ns()
    assert np.interp(k, np.arange(w.n_frames), expo) == pytest.approx(h[j], abs=1e3)
    with pytest.raises(LabsimError, match="already triggered"):
        w.trigger(t0)
    with pytest.raises(LabsimError, match="gesture_s"):
        CalibrationWorld("gesture", gesture_s=0.1)


def test_cli_empty_device_serial_is_refused(capsys, tmp_path) -> None:
    with pytest.raises(SystemExit) as e:
        main(["sim", "trial", str(tmp_path / "o"), "--device-serial", "", "--seconds", "0.5"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "device_serial/host" in err and "Traceback" not in err
