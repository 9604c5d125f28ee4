"""The Microsoft Kinect v1 path without hardware: libfreenect's OpenNI2 driver (scripts/build_freenect_driver.sh,
built with FAKENECT=1: scripts/freenect_fakenect_patch.py) inside the real OpenNI2 runtime, under libfreenect's
own playback library fakenect (Debian libfreenect-bin), fed a dump made from real Kinect depth and colour
(the carried kinect_room_12frames.oni, depth converted to the Kinect's raw 11-bit disparity).

`kinlab check` finds the Kinect, `kinlab record --device openni` and the station record from it, and the
dump's end is reported as the device stopping. The driver is built once by the session fixture
(``FAKENECT=1 BUILD_ONLY=1 CACHE=.venv/kinlab-freenect bash scripts/build_freenect_driver.sh``: about
2 min 20 s the first time, then cached under .venv, so a second run takes no time); the tests are skipped,
with the script's own message, only where it cannot be built (not root, no Debian source or packages).
``KINLAB_FREENECT_DRIVER=PATH`` uses a driver built elsewhere instead.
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
RUNTIME = Path("/usr/lib/x86_64-linux-gnu/libOpenNI2.so.0")
CACHE = Path(os.environ.get("KINLAB_FREENECT_CACHE", REPO / ".venv" / "kinlab-freenect"))
BUILD = f"FAKENECT=1 BUILD_ONLY=1 CACHE={CACHE} bash scripts/build_freenect_driver.sh"
BUILD_TIMEOUT_S = 1800  # 2 min 17 s - 2 min 25 s at load ~50 on the 2-core machine


@pytest.fixture(scope="session")
def freenect_driver() -> Path:
    """The fakenect-capable driver: $KINLAB_FREENECT_DRIVER, else built (or found cached) in CACHE."""
    if os.environ.get("KINLAB_FREENECT_DRIVER"):
        p = Path(os.environ["KINLAB_FREENECT_DRIVER"])
        if not p.is_file():
            pytest.fail(f"KINLAB_FREENECT_DRIVER={p}: no such file; unset it to build the driver ({BUILD})")
    else:
        r = subprocess.run(
            ["bash", str(REPO / "scripts" / "build_freenect_driver.sh")],
            env=dict(os.environ, FAKENECT="1", BUILD_ONLY="1", CACHE=str(CACHE)),
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=BUILD_TIMEOUT_S,
        )
        if r.returncode != 0:
            why = " | ".join((r.stderr.strip() or r.stdout.strip()).splitlines()[-3:])
            pytest.skip(f"libfreenect's OpenNI2 driver cannot be built here ({BUILD}: exit {r.returncode}: {why})")
        p = CACHE / "libFreenectDriver.so.0"
    assert b"FAKENECT_PATH" in p.read_bytes(), f"{p} was built without fakenect support ({BUILD})"
    if not FAKENECT_LIB.is_file():  # the build script installs it (libfreenect-bin)
        pytest.skip(f"fakenect is not installed ({FAKENECT_LIB} missing): apt-get install libfreenect-bin")
    return p


def make_kinect(tmp_path: Path, test_data: Path, drv: Path, repeat: int) -> tuple[dict, np.ndarray]:
    """(environment with the fakenect Kinect, the dump's expected depth frames in mm); the 12 real frames
    played ``repeat`` times (at 30 Hz: 0.4 s each time)."""
    redist = tmp_path / "redist"  # a runtime folder holding only the freenect driver (OPENNI2_REDIST64)
    (redist / "OpenNI2" / "Drivers").mkdir(parents=True)
    (redist / "libOpenNI2.so").symlink_to(RUNTIME)
    (redist / "OpenNI2" / "Drivers" / "libFreenectDriver.so.0").symlink_to(drv)
    npz = tmp_path / "room.npz"  # the real recording's frames, read by the OpenNI2 runtime alone
    oni = test_data / "oni" / "kinect_room_12frames.oni"
    subprocess.run([sys.executable, str(REPO / "tests/capture/oni_dump.py"), str(oni), str(npz)], check=True)
    z = np.load(npz)
    depth, color = z["depth_img"], z["color_img"]
    write_dump(tmp_path / "dump", depth, color, repeat=repeat)
    env = dict(
        os.environ,
        PYTHONPATH=str(REPO),
        OPENNI2_REDIST64=str(redist),
        FAKENECT_PATH=str(tmp_path / "dump"),
        LD_PRELOAD=str(FAKENECT_LIB),
    )
    return env, np.stack([raw_to_mm(mm_to_raw(d)) for d in depth])


@pytest.fixture
def kinect(tmp_path, test_data, freenect_driver):
    """The fakenect Kinect with a 2 s dump (12 real frames played 5 times)."""
    return make_kinect(tmp_path, test_data, freenect_driver, repeat=5)


def _few_device_gaps(summary: dict, n: int) -> None:
    """No frame lost by kinlab; the device may skip a few. OpenNI2 keeps one frame per stream: a frame the
    recorder's pump thread has not read when the next arrives (33 ms later; seen at load ~20 on the 2-core
    machine) is replaced, and the recorder counts the skipped device index as a device gap, as it must."""
    reasons = {r for by_reason in summary["drops"].values() for r in by_reason}
    assert reasons <= {"device_gap"}, summary["drops"]
    gaps = max((sum(d.values()) for d in summary["drops"].values()), default=0)
    assert gaps <= max(2, n // 10), summary["drops"]
    # a depth frame without its colour: its colour frame was skipped by the device (seen: 2 unpaired = the 2
    # colour gaps, load ~30), or it is one of the first, as each stream ignores the first 1 s after its own
    # start under fakenect (patch item 6) and the two streams start one after the other
    colour_gaps = sum(summary["drops"].get("color", {}).values())
    assert summary["pairing"]["unpaired_depth"] <= colour_gaps + 3, summary["pairing"]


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
    assert r.returncode == 0, f"exit {r.returncode}: {r.stdout} {r.stderr}"
    assert "OpenNI2-FreenectDriver: Using libfreenect" in r.stderr  # the driver's own chatter, not in the JSON
    sensor = next(c for c in json.loads(r.stdout)["checks"] if c["name"] == "sensor")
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
    assert 20 <= n <= 60
    _few_device_gaps(s, n)
    with SessionReader(out) as rd:
        frames = [f.image for f in rd.iter_frames("/kinect/depth/image_raw")]
    assert len(frames) == n
    for img in frames:  # each one of the real frames, through raw disparity and the driver's conversion (±1 mm)
        err = [np.abs(img.astype(int) - e.astype(int)).max() for e in expected]
        assert min(err) <= 1, min(err)
    assert (frames[0] > 0).mean() > 0.7  # ~76 % valid depth in the real recording


def test_the_station_records_from_the_kinect_until_the_dump_ends(tmp_path, test_data, freenect_driver, monkeypatch):
    """The station (through a pseudo-terminal) checks the fakenect Kinect, records a trial from it that the
    operator never stops: the dump's end stops the recorder, the take is kept and the QC line says why."""
    sys.path.insert(0, str(REPO / "tests" / "station"))
    from station_helpers import Terminal, accept_and_complete, write_protocol

    env, _ = make_kinect(tmp_path, test_data, freenect_driver, repeat=10)  # 4 s of frames per process
    for k in ("OPENNI2_REDIST64", "FAKENECT_PATH", "LD_PRELOAD"):
        monkeypatch.setenv(k, env[k])  # the station's children (check, record) inherit the Kinect
    proto = write_protocol(tmp_path / "day.yaml", device="openni", background_s=0.5, motions=["M02"], trials=1)
    term = Terminal(["station", proto, "--window", "0.4"], tmp_path)
    try:
        term.expect(r"NEXT  M02 trial 1 .*-> S1_M02_T1\n", timeout=120)
        term.expect(r"checks: \d+ pass, \d+ warn, 0 fail")  # the sensor check passed on the Kinect
        term.expect(r"\[space\] start")
        term.send(" ")
        term.expect(r"RECORDING")
        m = term.expect(r"DONE  S1_M02_T1  .*\nQC    ([^\n]*(\n [^\n]*)*)\n", timeout=120)
        qc = m.group(1).replace("\n", "")
        assert "recording stopped early" in qc and "delivered no frame for 2 s" in qc, qc
        accept_and_complete(term)
    finally:
        term.close()
    session = tmp_path / "out" / "S1_M02_T1"
    s = summarise(session)
    assert any("device_stalled" in str(e) for e in s["events"]), s["events"]
    n = s["streams"]["depth"]["count"]
    assert n >= 20, s
    _few_device_gaps(s, n)
    with SessionReader(session) as rd:
        md = rd.metadata
        assert (md["session"]["subject"], md["session"]["motion"]) == ("S1", "M02")
        assert "Kinect" in json.dumps(md["device"]), md["device"]
        assert rd.topics["/kinect/background/depth/image_raw"].count >= 5  # the background clip (0.5 s)
    assert json.loads((session / "qc.json").read_text())["verdict"] in ("ok", "redo")
