"""``kinlab record --device openni`` (a live sensor) records in a child process too, like an .oni
(capture/onichild.py): a native crash of the OpenNI2 runtime or its driver while recording (fault
injection: SIGSEGV sent to the child, as the Kinect driver under load has died in ``populateFrame``) is one
``kinlab: error:`` naming the device, exit 2, never a core dump of kinlab. The frames written before the
crash stay in the unclosed capture.mcap (they cannot be recorded again), which every later stage calls
incomplete and ``kinlab repair`` makes whole. The live sensor is libfreenect's Kinect driver under fakenect
fed real Kinect frames (tests/capture/test_kinect_fakenect.py)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import psutil
from helpers import REPO
from test_kinect_fakenect import freenect_driver, make_kinect  # noqa: F401  (fixture)
from test_oni_child_crash import _record_child


def test_runtime_crash_while_recording_a_live_sensor_is_a_clean_error_and_keeps_the_frames(
    tmp_path, test_data, freenect_driver
):
    env, _ = make_kinect(tmp_path, test_data, freenect_driver, repeat=25)  # 10 s of frames
    out = tmp_path / "S1_M02_T1"
    p = subprocess.Popen(
        [sys.executable, "-m", "kinlab", "record", str(out), "--device", "openni", "--seconds", "30", "--no-status"],
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        child = _record_child(psutil.Process(p.pid))
        t_end = time.monotonic() + 90
        while not (out / "capture.mcap").is_file() and time.monotonic() < t_end and p.poll() is None:
            time.sleep(0.05)
        time.sleep(1.5)  # some frames recorded
        child.send_signal(signal.SIGSEGV)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 2, err  # never a signal, never a core dump of kinlab
    lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "recording from device 'openni': the OpenNI2 runtime crashed (SIGSEGV) during the recording" in lines[0]
    assert f"kinlab repair {out}" in lines[0], lines[0]
    assert (out / "capture.mcap").is_file()  # the frames before the crash are kept ...
    info = subprocess.run(
        [sys.executable, "-m", "kinlab", "info", str(out), "--json"], env=env, cwd=REPO, capture_output=True, text=True
    )
    assert info.returncode == 0, info.stderr
    assert json.loads(info.stdout)["complete"] is False  # ... and called incomplete, never a whole recording
