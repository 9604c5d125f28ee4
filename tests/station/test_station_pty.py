"""The station driven through a pseudo-terminal like an operator at an SSH terminal: a whole protocol of
5 motions x 2 trials (+1 skipped) against the sim device and the virtual sync box, with a redo, a note, a
skip and a resume after SIGKILL; the sessions have the format of `kinlab record`'s."""

from __future__ import annotations

import json
import os
import re
import signal
import time

import pytest
from station_helpers import (
    Terminal,
    failed_take,
    nothing_recorded,
    quit_station,
    recorder_pids,
    run_sub,
    sim_device,
    write_protocol,
)

from capture.sessionreader import SessionReader
from labsim.mocapclock import MocapClock
from labsim.syncbox import PtySyncBox
from station.journal import read_take_file

MOTIONS = ["M01", "M02", "M03", "M05", "M13"]


def _take(term: Terminal, motion: str, trial: int, session: str, key: str = "\r", seen: bool = False) -> str:
    if not seen:
        term.expect(rf"NEXT  {motion} trial {trial}\b.*-> {session}\n")
    term.expect(r"\[space\] start")
    term.send(" ")
    term.expect(r"RECORDING")
    m = term.expect(rf"DONE  {session}  .*\nQC    (.*)\n", timeout=90)
    term.expect(r"\[enter\] accept")
    term.send(key)
    return m.group(1)


def _signal(pids: list[int], sig: int) -> None:
    for pid in pids:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:  # it had ended already
            pass


# 13 recordings in child processes: ~50 s alone, 200 s at load 20 on 2 cores; the default 300 s would fail it
# on a shared machine although every step is waited for with its own timeout
@pytest.mark.timeout(900)
def test_a_whole_protocol_with_redo_skip_note_and_resume_after_sigkill(tmp_path):
    with PtySyncBox(MocapClock(rate_hz=200.0)) as box:
        proto = write_protocol(
            tmp_path / "day.yaml",
            device=sim_device(0.4, 0.2),
            background_s=0.2,
            mocap=f"serial:{box.port}",
            motions=MOTIONS + [{"motion": "M22", "trials": [1]}],
            trials=2,
            operator="ana",
        )
        root = tmp_path / "out"
        term = Terminal(["station", proto, "--window", "0.4"], tmp_path)
        try:
            term.expect(r"NEXT  M01 trial 1 .*-> S1_M01_T1\n", timeout=90)
            term.expect(r"checks: 5 pass, 2 warn, 0 fail")  # calibration and subject file not named: warnings
            assert _take(term, "M01", 1, "S1_M01_T1", seen=True) == "OK"
            # trial 2: a redo (the take is kept and marked), then a note on the new take
            _take(term, "M01", 2, "S1_M01_T2", key="r")
            term.expect(r"NEXT  M01 trial 2 \(take 2\)\s+-> S1_M01_T2_take2")
            term.expect(r"S1_M01_T2 kept and marked 'redo'")
            term.send(" ")
            term.expect(r"DONE  S1_M01_T2_take2")
            term.expect(r"\[enter\] accept")
            term.send("n")
            term.expect(r"note \(Enter ends")
            term.send("subject sneezed at the end\r")
            term.expect(r"note  subject sneezed at the end")
            term.send("\r")
            for motion in ("M02",):
                for trial in (1, 2):
                    _take(term, motion, trial, f"S1_{motion}_T{trial}")
            # M03 trial 1: the station is killed (SIGKILL) while recording
            term.expect(r"NEXT  M03 trial 1\b")
            term.expect(r"\[space\] start")
            term.send(" ")
            # the take is 0.6 s of virtual time: it can start and end between two refreshes of the screen (seen
            # from a fresh clone: "starting the recorder ..." then "quick QC"), so the test watches the recorder
            # itself. Once its capture holds a first chunk boundary (frames and their stamps: > 64 kB; the
            # header alone is a few kB) it is frozen (SIGSTOP): it cannot end the take before the station
            # dies; the SIGTERM the dying station sends it waits for SIGCONT, then it closes as usual
            frozen: list[int] = []
            cap = root / "S1_M03_T1" / "capture.mcap"
            t_end = time.monotonic() + 60
            while not frozen and time.monotonic() < t_end:
                pids = recorder_pids(root / "S1_M03_T1")
                if pids and cap.exists() and cap.stat().st_size > 65536:
                    _signal(pids, signal.SIGSTOP)
                    frozen = pids
                else:
                    time.sleep(0.01)
            assert frozen, "the recorder of S1_M03_T1 never started writing"
            term.kill()
            _signal(frozen, signal.SIGCONT)
            t_end = time.monotonic() + 90  # the recorder gets SIGTERM from the dying station and closes
            while recorder_pids(root / "S1_M03_T1") and time.monotonic() < t_end:
                time.sleep(0.1)
            assert not recorder_pids(root / "S1_M03_T1")
            # resume in a new terminal from the state in the output folder
            term = Terminal(["station", proto, "--no-checks"], tmp_path)
            term.expect(r"NEXT  M03 trial 1 \(take 2\)\s+-> S1_M03_T1_take2\n", timeout=60)
            term.expect(r"last  S1_M03_T1 \(interrupted\)")
            term.expect(r"resumed: take S1_M03_T1 was interrupted \(kept, marked interrupted\)")
            _take(term, "M03", 1, "S1_M03_T1_take2", seen=True)
            _take(term, "M03", 2, "S1_M03_T2")
            for motion in ("M05", "M13"):
                for trial in (1, 2):
                    _take(term, motion, trial, f"S1_{motion}_T{trial}")
            term.expect(r"NEXT  M22 trial 1\b")
            term.expect(r"\[space\] start")
            term.send("s")
            term.expect(r"PROTOCOL COMPLETE: 10 trials accepted, 1 skipped, 1 redo takes, 1 interrupted takes kept")
            assert term.wait(timeout=90) == 0
        finally:
            term.close()

    accepted = [f"S1_{m}_T{t}" for m in MOTIONS for t in (1, 2)]
    accepted[1], accepted[4] = "S1_M01_T2_take2", "S1_M03_T1_take2"
    folders = sorted(p.name for p in root.iterdir() if p.is_dir())
    assert folders == sorted(accepted + ["S1_M01_T2", "S1_M03_T1"])
    status = {f: read_take_file(root / f)["status"] for f in folders}
    assert status.pop("S1_M01_T2") == "redo" and status.pop("S1_M03_T1") == "interrupted"
    assert set(status.values()) == {"accepted"}
    assert read_take_file(root / "S1_M01_T2_take2")["notes"] == ["subject sneezed at the end"]
    # the interrupted take was closed cleanly by the recorder (SIGTERM from the dying station) or, if the
    # kill came while it was closing, is a readable crashed file; either way it is kept untouched
    with SessionReader(root / "S1_M03_T1") as r:
        assert r.topics["/kinect/frame_stamps"].count > 0  # killed in its background clip or its trial
    # every accepted session: QC report, MOCAP sync events, the metadata kinlab record writes
    for name in accepted:
        qc = json.loads((root / name / "qc.json").read_text())
        assert qc["verdict"] == "ok" and qc["sync_frames"] > 0, (name, qc)
        with SessionReader(root / name) as r:
            md = r.metadata
            motion, trial = name.split("_")[1], name.split("_")[2][1]
            assert (md["session"]["subject"], md["session"]["motion"], md["session"]["trial"]) == ("S1", motion, trial)
            assert md["session"]["operator"] == "ana" and md["mocap"]["spec"] == f"serial:{box.port}"
    # same format as kinlab record: the same topics, types and metadata records and keys
    ref = tmp_path / "ref"
    with PtySyncBox(MocapClock(rate_hz=200.0)) as box2:
        r = run_sub(
            [
                "record",
                ref,
                "--device",
                sim_device(0.4, 0.2, "S1").format(motion="M13", trial=2),
                "--subject",
                "S1",
                "--motion",
                "M13",
                "--trial",
                "2",
                "--operator",
                "ana",
                "--mocap",
                f"serial:{box2.port}",
                "--background",
                "0.2",
                "--no-status",
            ]
        )
        assert r.returncode == 0, r.stderr
    with SessionReader(ref) as a, SessionReader(root / "S1_M13_T2") as b:
        assert {t: i.typename for t, i in a.topics.items()} == {t: i.typename for t, i in b.topics.items()}
        assert {k: sorted(v) for k, v in a.metadata.items()} == {k: sorted(v) for k, v in b.metadata.items()}
        for t in ("/kinect/depth/image_raw", "/kinect/color/image_raw", "/kinect/frame_stamps"):
            assert a.topics[t].count == b.topics[t].count
        da = {m.sequence: m.msg.data.tobytes() for m in a.iter_messages(["/kinect/depth/image_raw"])}
        db = {m.sequence: m.msg.data.tobytes() for m in b.iter_messages(["/kinect/depth/image_raw"])}
        assert da == db  # the same virtual-lab frames, byte for byte
    # kinlab ls shows them, newest first, with the QC verdict and the take status
    r = run_sub(["ls", root, "--json"])
    rows = json.loads(r.stdout)
    assert len(rows) == 12 and {x["take"] for x in rows} == {"accepted", "redo", "interrupted"}
    assert sum(x["qc"] == "OK" for x in rows) >= 10


def test_sensor_unplugged_the_station_says_so_and_waits(tmp_path):
    proto = write_protocol(tmp_path / "day.yaml", device="openni", motions=["M02"], trials=1)  # no sensor here
    term = Terminal(["station", proto, "--no-checks"], tmp_path)
    try:
        msg = failed_take(term, "M02", "S1_M02_T1", timeout=60)
        assert re.match(r"kinlab: error: .*no OpenNI2 device found", msg), msg
        term.expect(r"press \[space\] to try again")
        quit_station(term)
    finally:
        term.close()
    nothing_recorded(tmp_path / "out", "S1_M02_T1")
