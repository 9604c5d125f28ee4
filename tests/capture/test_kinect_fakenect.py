"""The Microsoft Kinect v1 path without hardware: libfreenect's OpenNI2 driver (scripts/build_freenect_driver.sh,
built with FAKENECT=1: scripts/freenect_fakenect_patch.py) inside the real OpenNI2 runtime, under libfreenect's
own playback library fakenect (Debian libfreenect-bin), fed a dump made from real Kinect depth and colour
(the carried kinect_room_12frames.oni, depth converted to the Kinect's raw 11-bit disparity).

`kinlab check` finds the Kinect, `kinlab record --device openni` records from it, and the dump's end is
reported as the device stopping. Skipped (with the reason) where the patched driver or fakenect is not
there: building the driver takes minutes (2 min 25 s here at load ~60), so CI does not build it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fakenect_dump import mm_to_raw, raw_to_mm, write_dump
from helpers import REPO

from capture.info import summarise
from capture.sessionreader import SessionReader

FAKENECT_LIB = Path("/usr/lib/x86_64-linux-gnu/fakenect/libfreenect.so.0.5")
INSTALLED = Path("/usr/lib/x86_64-linux-gnu/OpenNI2/Drivers/libFreenectDriver.so.0")
RUNTIME = Path("/usr/lib/x86_64-linux-gnu/libOpenNI2.so.0")
HOWTO = "build it: FAKENECT=1 BUILD_ONLY=1 KEEP_BUILD=/tmp/fn bash scripts/build_freenect_driver.sh, then set KINLAB_FREENECT_DRIVER=/tmp/fn/build/lib/OpenNI2-FreenectDriver/libFreenectDriver.so.0.5.3"


def _driver() -> Path:
    p = Path(os.environ.get("KINLAB_FREENECT_DRIVER", INSTALLED))
    if not p.is_file():
        pytest.skip(f"libfreenect's OpenNI2 driver is not built ({p} missing); {HOWTO}")
    if b"FAKENECT_PATH" not in p.read_bytes():
        pytest.skip(f"{p} was built without fakenect support; {HOWTO}")
    if not FAKENECT_LIB.is_file():
        pytest.skip(f"fakenect is not installed ({FAKENECT_LIB} missing): apt-get install libfreenect-bin")
    return p


@pytest.fixture
def kinect(tmp_path, test_data):
    """(environment with the fakenect Kinect, the dump's expected depth frames in mm)."""
    drv = _driver()
    redist = tmp_path / "redist"  # a runtime folder holding only the freenect driver (OPENNI2_REDIST64)
    (redist / "OpenNI2" / "Drivers").mkdir(parents=True)
    (redist / "libOpenNI2.so").symlink_to(RUNTIME)
    (redist / "OpenNI2" / "Drivers" / "libFreenectDriver.so.0").symlink_to(drv)
    npz = tmp_path / "room.npz"  # the real recording's frames, read by the OpenNI2 runtime alone
    oni = test_data / "oni" / "kinect_room_12frames.oni"
    subprocess.run([sys.executable, str(REPO / "tests/capture/oni_dump.py"), str(oni), str(npz)], check=True)
    z = np.load(npz)
    depth, color = z["depth_img"], z["color_img"]
    k = 5  # 12 real frames played 5 times: 2 s at 30 Hz
    write_dump(tmp_path / "dump", np.concatenate([depth] * k), np.concatenate([color] * k))
    env = dict(
        os.environ,
        PYTHONPATH=str(REPO),
        OPENNI2_REDIST64=str(redist),
        FAKENECT_PATH=str(tmp_path / "dump"),
        LD_PRELOAD=str(FAKENECT_LIB),
    )
    return env, np.stack([raw_to_mm(mm_to_raw(d)) for d in depth])


def _kinlab(args, env, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "kinlab", *map(str, args)],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_kinlab_check_finds_the_kinect(kinect, tmp_path):
    env, _ = kinect
    r = _kinlab(["check", "--device", "openni", "--json"], env)
    assert r.returncode == 0 and "{" in r.stdout, f"exit {r.returncode}: {r.stdout} {r.stderr}"
    out = r.stdout[r.stdout.index("{") :]
    sensor = next(c for c in json.loads(out)["checks"] if c["name"] == "sensor")
    assert sensor["status"] == "pass" and "Kinect" in sensor["detail"] and "30" in sensor["detail"], r.stdout + r.stderr


def test_record_from_the_kinect_and_the_dump_end_is_the_device_stopping(kinect, tmp_path):
    env, expected = kinect
    out = tmp_path / "S1_M02_T1"
    r = _kinlab(["record", out, "--device", "openni", "--seconds", "20", "--no-status"], env)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "recording stopped early" in r.stderr and "delivered no frame for 2 s" in r.stderr
    s = summarise(out)
    stops = [e for e in s["events"] if "device_stalled" in str(e)]
    assert stops, s["events"]  # the session itself records why it ended
    n = s["streams"]["depth"]["count"]
    assert 20 <= n <= 60 and s["drops"] == {} and s["pairing"]["unpaired_depth"] == 0
    with SessionReader(out) as rd:
        frames = [f.image for f in rd.iter_frames("/kinect/depth/image_raw")]
    assert len(frames) == n
    for img in frames:  # each one of the real frames, through raw disparity and the driver's conversion (±1 mm)
        err = [np.abs(img.astype(int) - e.astype(int)).max() for e in expected]
        assert min(err) <= 1, min(err)
    assert (frames[0] > 0).mean() > 0.7  # ~76 % valid depth in the real recording
