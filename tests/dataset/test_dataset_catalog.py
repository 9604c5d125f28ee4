"""Catalog, layout, calibration assignment and their bad input (no Dask here; tests/dataset/test_dataset_batch.py
runs the cluster). Sessions are real capture.mcap files written by capture's SessionWriter (metadata only)."""

from __future__ import annotations

import json
import os
import sqlite3
from pathlib import Path

import pytest
from dataset_helpers import calibration_yaml, run_cli, tiny_session

from dataset import calibs as cb
from dataset.calibs import Assignment, CalibInfo
from dataset.catalog import scan
from dataset.facts import SessionFacts, read_facts
from dataset.fileinfo import FileSig, signature
from dataset.stages import StageResult, StageTask


def test_records_round_trip() -> None:
    f = SessionFacts("trial", "S1", "M2", 1, "2026-12-12T10:00:00+00:00", False, 1.5, 45, 2, "A00", "0.1.0")
    assert SessionFacts.from_dict(json.loads(json.dumps(f.to_dict()))) == f
    s = FileSig(10, 123, "ab" * 32)
    assert FileSig.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    c = CalibInfo("c/calibration.yaml", "2026-12-12T09:00:00+00:00", "x", False, "b", 1.2, 0.3, 0.2)
    assert CalibInfo.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    t = StageTask("/r", "S1_M02_T1", "postproc", "c/calibration.yaml", {"capture.mcap": s.to_dict()}, False, "0.1")
    assert StageTask.from_dict(json.loads(json.dumps(t.to_dict()))) == t
    r = StageResult("S1_M02_T1", "track", "failed", "boom", "input", 3, 1.0, 0.5, "h", 7)
    assert StageResult.from_dict(json.loads(json.dumps(r.to_dict()))) == r


def test_signature_reuses_hash_only_while_size_and_mtime_match(tmp_path: Path) -> None:
    p = tmp_path / "f.bin"
    p.write_bytes(b"abc")
    s1 = signature(p)
    fake = FileSig(s1.size, s1.mtime_ns, "0" * 64)
    assert signature(p, known=fake) is fake  # unchanged size+mtime: not re-hashed
    p.write_bytes(b"abcd")
    assert signature(p, known=fake).sha256 == signature(p).sha256 != "0" * 64


def _cal(path: str, when: str, virtual: bool = False) -> CalibInfo:
    return CalibInfo(path, when, "test", virtual, "", float("nan"), float("nan"), float("nan"))


def test_assignment_by_day_and_time(tmp_path: Path) -> None:
    cals = [
        _cal("c_am/calibration.yaml", "2026-12-12T08:00:00+00:00"),
        _cal("c_pm/calibration.yaml", "2026-12-12T13:00:00+00:00"),
        _cal("c_next/calibration.yaml", "2026-12-13T09:00:00+00:00"),
    ]
    a = cb.assign(
        {
            "A": ("2026-12-12T10:00:00+00:00", False),
            "B": ("2026-12-12T15:00:00+00:00", False),
            "C": ("2026-12-13T08:00:00+00:00", False),
            "D": ("2026-12-14T10:00:00+00:00", False),
            "E": ("2026-12-13T08:30:00+00:00", False),
        },
        cals,
        {"E": "c_pm/calibration.yaml"},
        tmp_path,
    )
    assert a["A"].calibration == "c_am/calibration.yaml" and "08:00:00" in a["A"].reason
    assert a["B"].calibration == "c_pm/calibration.yaml"
    # before the first calibration of its day: an error naming both
    assert a["C"].calibration == "" and "C" in a["C"].error and "c_next/calibration.yaml" in a["C"].error
    assert "before the first calibration of its day" in a["C"].error
    # a day without calibration: error, with the latest earlier one as a hint, nothing guessed
    assert a["D"].calibration == "" and "no calibration recorded on 2026-12-14" in a["D"].error
    assert "c_next/calibration.yaml" in a["D"].error
    assert a["E"] == Assignment("c_pm/calibration.yaml", "override in overrides.yaml")


def test_assignment_virtual_clock(tmp_path: Path) -> None:
    one = [_cal("c/calibration.yaml", "2025-12-12T00:40:00+00:00", True)]
    assert (
        cb.assign({"S": ("2026-03-21T23:23:07+00:00", True)}, one, {}, tmp_path)["S"].calibration
        == "c/calibration.yaml"
    )
    two = one + [_cal("d/calibration.yaml", "2025-12-12T00:40:00+00:00", True)]
    a = cb.assign({"S": ("2026-03-21T23:23:07+00:00", True)}, two, {}, tmp_path)["S"]
    assert a.calibration == "" and "overrides.yaml" in a.error and "2 calibrations" in a.error


def test_scan_status_and_incremental(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    calibration_yaml(root / "calib_am" / "calibration.yaml", date="2026-12-12T08:00:00+00:00")
    tiny_session(root / "S1_M02_T1", trial=1, started_at="2026-12-12T10:00:00+00:00")
    tiny_session(root / "S1_M02_T2", trial=2, started_at="2026-12-12T07:00:00+00:00")  # before the calibration
    (root / "notes").mkdir()
    (root / "notes" / "readme.txt").write_text("x")
    (root / "orphan").mkdir()
    (root / "orphan" / "mocap.trc").write_text("x")
    f = read_facts(root / "S1_M02_T1")
    assert (f.subject, f.motion, f.trial, f.drops, f.virtual_clock) == ("S1", "M2", 1, 2, False)
    code, out, err = run_cli(["dataset", "status", str(root), "--json"])
    assert code == 0, err
    doc = json.loads(out)
    rows = {s["path"]: s for s in doc["sessions"]}
    assert rows["S1_M02_T1"]["calibration"] == "calib_am/calibration.yaml"
    st = rows["S1_M02_T1"]["stages"]
    # a frameless capture has no MOCAP export: postproc is blocked with the capture room's message, track waits
    assert st["postproc"]["state"] == "blocked" and "mocap.trc" in st["postproc"]["reason"]
    assert st["track"]["state"] == "blocked"
    assert rows["S1_M02_T2"]["calibration"] == ""
    assert any("S1_M02_T2" in p and "calib_am" in p and "before the first calibration" in p for p in doc["problems"])
    sk = {s["path"]: s["reason"] for s in doc["skipped"]}
    assert "not a session folder" in sk["notes"] and "mocap.trc but no capture.mcap" in sk["orphan"]
    # incremental: nothing re-hashed the second time, the changed file only after a change
    r1 = scan(root, progress=False)
    assert r1.hashed_bytes == 0
    cap = root / "S1_M02_T1" / "capture.mcap"
    os.utime(cap, ns=(cap.stat().st_atime_ns, cap.stat().st_mtime_ns + 10**9))
    assert scan(root, progress=False).hashed_bytes == cap.stat().st_size
    # the catalog is only an index: delete it, scan again, same answer
    (root / "kinlab.sqlite").unlink()
    code, out2, _ = run_cli(["dataset", "status", str(root), "--json"])
    assert code == 0 and json.loads(out2)["sessions"] == doc["sessions"]


def test_duplicate_claims_are_blocked(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    calibration_yaml(root / "c" / "calibration.yaml", date="2026-12-12T08:00:00+00:00")
    tiny_session(root / "S1_M02_T1", trial=1)
    tiny_session(root / "S1_M02_T1_copy", trial=1)
    code, out, err = run_cli(["dataset", "status", str(root), "--json"])
    assert code == 0, err
    doc = json.loads(out)
    msg = next(p for p in doc["problems"] if "claimed by" in p)
    assert "S1 M2 trial 1" in msg and "S1_M02_T1" in msg and "S1_M02_T1_copy" in msg
    for s in doc["sessions"]:
        assert s["stages"]["postproc"]["state"] == "blocked" and "claimed by" in s["stages"]["postproc"]["reason"]
    code, _, err = run_cli(["dataset", "run", str(root), "--workers", "1"])
    assert code == 1 and "claimed by" in err and "nothing to do" in err


def test_newer_catalog_is_refused(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    tiny_session(root / "S1_M02_T1")
    assert run_cli(["dataset", "scan", str(root)])[0] == 0
    con = sqlite3.connect(root / "kinlab.sqlite")
    con.execute("UPDATE meta SET value='99' WHERE key='schema'")
    con.execute("UPDATE meta SET value='9.0.0' WHERE key='written_by'")
    con.commit()
    con.close()
    code, _, err = run_cli(["dataset", "status", str(root)])
    assert code == 2
    assert "kinlab: error:" in err and "kinlab.sqlite" in err and "9.0.0" in err and "schema 99" in err
    assert "delete" in err and "Traceback" not in err


def test_foreign_sqlite_and_not_a_folder(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    root.mkdir()
    con = sqlite3.connect(root / "kinlab.sqlite")
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    code, _, err = run_cli(["dataset", "scan", str(root)])
    assert code == 2 and "not a kinlab catalog" in err
    code, _, err = run_cli(["dataset", "scan", str(tmp_path / "nope")])
    assert code == 2 and "not a folder" in err


def test_bad_override_file_and_bad_options(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    tiny_session(root / "S1_M02_T1")
    (root / "overrides.yaml").write_text("calibration: [1, 2\n")
    code, _, err = run_cli(["dataset", "status", str(root)])
    assert code == 2 and "overrides.yaml" in err and "not valid YAML" in err
    (root / "overrides.yaml").write_text("calibration:\n  S1_M02_T1: nowhere/calibration.yaml\n")
    code, out, err = run_cli(["dataset", "status", str(root), "--json"])
    assert code == 0
    assert any("nowhere/calibration.yaml" in p for p in json.loads(out)["problems"])
    code, _, err = run_cli(["dataset", "run", str(root), "--stages", "postproc,dance"])
    assert code == 2 and "--stages" in err and "postproc, track" in err
    code, _, err = run_cli(["dataset", "select", str(root), "--override", "S1M2=S1_M02_T1"])
    assert code == 2 and "SUBJECT/MOTION=SESSION" in err


@pytest.mark.timeout(60)
def test_unreachable_scheduler_is_a_clear_error(tmp_path: Path) -> None:
    import socket

    root = tmp_path / "ds"
    sim = root / "S1_M02_T1"
    tiny_session(sim)
    (sim / "mocap.trc").write_text("not really\n")
    calibration_yaml(root / "c" / "calibration.yaml", date="2026-12-12T08:00:00+00:00")
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    code, _, err = run_cli(["dataset", "run", str(root), "--scheduler", f"tcp://127.0.0.1:{port}"])
    assert code == 2, err
    assert f"tcp://127.0.0.1:{port}" in err and "no Dask scheduler answered within 5 s" in err
    assert "nothing was started" in err and "Traceback" not in err
    assert not (sim / ".kinlab" / "postproc.json").exists()
