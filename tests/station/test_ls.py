"""`kinlab ls ROOT`: sessions newest first with QC verdict, take status and stages done."""

from __future__ import annotations

import json

from station_helpers import run_cli, run_sub

from station.journal import Take, write_take_file
from station.ls import SessionRow
from station.qc import QCReport, quick_qc, write_report


def test_ls_newest_first_with_qc_take_and_stages(tmp_path, capsys):
    root = tmp_path / "day"
    for name, dev in (("S1_M01_T1", "pattern:fps=0,frames=20"), ("S1_M01_T2", "pattern:fps=0,frames=30,skip_every=5")):
        r = run_sub(
            [
                "record",
                root / name,
                "--device",
                dev,
                "--subject",
                "S1",
                "--motion",
                "M01",
                "--trial",
                name[-1],
                "--no-status",
            ]
        )
        assert r.returncode == 0, r.stderr
    rep = quick_qc(root / "S1_M01_T2")
    write_report(rep, root / "S1_M01_T2")
    assert QCReport.from_dict(json.loads((root / "S1_M01_T2" / "qc.json").read_text())) == rep
    write_take_file(root, Take("S1_M01_T2", "M01", 2, 1, status="redo", qc=rep.line, verdict=rep.verdict))
    (root / "S1_M01_T1" / "groundtruth.mcap").write_bytes(b"")
    (root / "notes").mkdir()  # a folder that is no session is not listed
    code, out, err = run_cli(["ls", root, "--json"], capsys)
    assert code == 0, err
    rows = [SessionRow.from_dict(d) for d in json.loads(out)]
    assert [r.name for r in rows] == ["S1_M01_T2", "S1_M01_T1"]  # newest first
    t2, t1 = rows
    assert (t2.subject, t2.motion, t2.trial, t2.qc, t2.take) == ("S1", "M01", "2", "REDO", "redo")
    assert t2.dropped >= 5 and t2.complete
    assert t1.qc == "" and t1.take == "" and t1.stages == ("gt",) and t1.dropped == 0 and t1.depth_frames == 20
    assert SessionRow.from_dict(t1.to_dict()) == t1
    code, out, _ = run_cli(["ls", root], capsys)
    assert code == 0 and "2 sessions," in out and "newest" in out and "REDO" in out


def test_ls_of_a_missing_folder(tmp_path, capsys):
    code, _, err = run_cli(["ls", tmp_path / "nope"], capsys)
    assert code == 2 and "is not a folder" in err
