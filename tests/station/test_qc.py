"""Quick QC after a trial: a passing trial and failing ones (hands out of view, a silent sync box, a link
lost mid-trial, dropped frames, a crashed recording, poor MOCAP coverage), through `kinlab record` + `kinlab qc`."""

from __future__ import annotations

import json
import shutil
import signal
import threading
import time

import numpy as np
import pytest
from station_helpers import REPO, run_cli, run_sub

from labsim.mocapclock import MocapClock
from labsim.syncbox import PtySyncBox
from station.qc import QCReport


def _record(out, device, *extra):
    r = run_sub(["record", out, "--device", device, "--no-status", *extra])
    assert (out / "capture.mcap").is_file(), r.stderr
    return r


def _qc(capsys, session):
    code, out, err = run_cli(["qc", session, "--json"], capsys)
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A short sim trial (arms still low) with the virtual sync box at 200 Hz."""
    d = tmp_path_factory.mktemp("qc") / "S1_M02_T1"
    with PtySyncBox(MocapClock(rate_hz=200.0)) as box:
        _record(d, "sim:motion=M02,seconds=1.2,background=0.3", "--background", "0.3", "--mocap", f"serial:{box.port}")
    return d


def test_a_good_trial_passes(good, capsys):
    q = _qc(capsys, good)
    assert q["verdict"] == "ok" and q["line"] == "OK", q
    assert q["depth_written"] == q["depth_expected"] >= 30 and q["dropped"] == 0
    assert q["sync_frames"] > 20 and abs(q["sync_frames"] - q["sync_expected"]) <= 0.02 * q["sync_expected"] + 1
    assert q["person_share"] == 1.0 and q["border_share"] == 0.0 and q["absent_max_s"] == 0.0
    assert q["frames_checked"] >= 10 and q["mocap_coverage"] is None
    assert QCReport.from_dict(json.loads((good / "qc.json").read_text())).line == "OK"


def test_hands_above_the_image_suggest_a_redo(tmp_path, capsys):
    # M02 (hands touching above the head): with the virtual lab's camera the hands leave the image at the top
    d = tmp_path / "S1_M02_T2"
    _record(d, "sim:motion=M02,seconds=3.4,background=0.3", "--background", "0.3")
    q = _qc(capsys, d)
    assert q["verdict"] == "redo", q
    assert "head or hands above the image" in q["line"] and q["border_edges"].get("top", 0) >= 3
    assert 0.05 < q["border_share"] < 0.5 and q["person_share"] == 1.0


def test_a_silent_sync_box_suggests_a_redo(tmp_path, capsys):
    d = tmp_path / "S1_M02_T3"
    with PtySyncBox(MocapClock(start_latency_ns=10**13)) as box:  # acks the trigger, never reports a frame
        _record(d, "pattern:fps=0,frames=20", "--mocap", f"serial:{box.port}")
    q = _qc(capsys, d)
    assert q["verdict"] == "redo" and q["sync_frames"] == 0
    assert "sent no frame reports" in q["line"]


def test_a_link_lost_mid_trial_suggests_a_redo(tmp_path, capsys):
    d = tmp_path / "lost"
    with PtySyncBox(MocapClock(rate_hz=200.0)) as box:

        def pull():  # the cable is pulled after 60 MOCAP frames
            t_end = time.monotonic() + 30
            while box.frames_sent < 60 and time.monotonic() < t_end:
                time.sleep(0.01)
            box.close()

        th = threading.Thread(target=pull, daemon=True)
        th.start()
        r = _record(d, "pattern", "--seconds", "1.5", "--mocap", f"serial:{box.port}")
        th.join()
    assert "MOCAP link was lost" in r.stderr
    q = _qc(capsys, d)
    assert q["verdict"] == "redo" and "MOCAP link lost" in q["line"] and q["mocap_lost"]
    assert q["dropped"] == 0 and q["frames_checked"] == 0
    assert any("no background clip" in n for n in q["notes"])


def test_dropped_frames_suggest_a_redo(tmp_path, capsys):
    d = tmp_path / "drops"
    _record(d, "pattern:fps=0,frames=60,skip_every=5")
    q = _qc(capsys, d)
    assert q["verdict"] == "redo" and q["dropped"] >= 10 and "depth frames dropped" in q["line"]
    assert q["depth_expected"] == q["depth_written"] + q["dropped"]


def test_a_crashed_recording_suggests_a_redo(tmp_path, capsys):
    import os
    import subprocess
    import sys

    d = tmp_path / "crash"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.Popen(
        [sys.executable, "-m", "kinlab", "record", d, "--device", "pattern", "--no-status"],
        env=env,
        stderr=subprocess.DEVNULL,
    )
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and not (
        (d / "capture.mcap").is_file() and (d / "capture.mcap").stat().st_size > 20e6
    ):
        time.sleep(0.1)
    p.send_signal(signal.SIGKILL)
    p.wait()
    q = _qc(capsys, d)
    assert q["verdict"] == "redo" and not q["complete"] and "did not close" in q["line"]
    assert q["depth_written"] > 5


def test_mocap_coverage_of_the_vendor_file(good, tmp_path, capsys):
    from capture.mocapfile import write_mocap
    from capture.mocapfile.markers import MarkerData

    rng = np.random.default_rng(0)
    pos = rng.uniform(-500, 1500, (400, 26, 3))
    for share, verdict in ((0.03, "ok"), (0.3, "redo")):
        d = tmp_path / f"cov{share}"
        shutil.copytree(good, d)
        p = pos.copy()
        p[rng.random(p.shape[:2]) < share] = np.nan
        write_mocap(
            MarkerData(positions=p, labels=tuple(f"M{i}" for i in range(26)), rate_hz=200.0, first_frame=1),
            d / "mocap.trc",
        )
        q = _qc(capsys, d)
        assert abs(q["mocap_coverage"] - (1 - share)) < 0.02 and q["verdict"] == verdict, q
    assert "only 70 % of marker samples present" in q["line"]


def test_qc_of_something_that_is_no_session(tmp_path, capsys):
    code, _, err = run_cli(["qc", tmp_path], capsys)
    assert code == 2 and err.startswith("kinlab: error: quick QC:") and "Traceback" not in err
    (tmp_path / "capture.mcap").write_text("not mcap")
    code, _, err = run_cli(["qc", tmp_path], capsys)
    assert code == 2 and "not an MCAP file" in err


def test_text_report(good, capsys):
    code, out, _ = run_cli(["qc", good, "--no-write"], capsys)
    assert code == 0 and out.splitlines()[0].endswith(": OK") and "MOCAP:" in out and "person:" in out
