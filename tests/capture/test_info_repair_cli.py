"""``kinlab info`` and ``kinlab repair``: output and bad input through the CLI."""

from __future__ import annotations

import json

import pytest
from helpers import run_cli


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from kinlab.__main__ import main

    out = tmp_path_factory.mktemp("s") / "S1_M01_T1"
    main(["record", str(out), "--device", "pattern:frames=10", "--subject", "S1", "--no-status"])
    return out


def test_info_text_and_json(session, capsys):
    code, out, _ = run_cli(["info", session], capsys)
    assert code == 0 and "depth" in out and "10 frames" in out and "subject=S1" in out
    code, out, _ = run_cli(["info", session / "capture.mcap", "--json"], capsys)
    s = json.loads(out)
    assert s["streams"]["depth"]["count"] == 10 and s["metadata"]["recording"]["stop_reason"] == "device_end"
    assert s["topics"]["/kinect/depth/image_raw"]["count"] == 10 and "frames" not in s["streams"]["depth"]


def test_repair_of_a_complete_file_copies_everything(session, tmp_path, capsys):
    code, _, err = run_cli(["repair", session, "-o", tmp_path / "copy"], capsys)
    assert code == 0 and "source was complete" in err
    code, out, _ = run_cli(["info", tmp_path / "copy", "--json"], capsys)
    a = json.loads(run_cli(["info", session, "--json"], capsys)[1])
    b = json.loads(out)
    rep = b["metadata"].pop("repair")  # the repair's own record: nothing lost
    assert rep["messages_lost"] == "0" and rep["damaged_ranges"] == "0" and b["complete"]
    assert a["topics"] == b["topics"] and a["metadata"] == b["metadata"] and a["streams"] == b["streams"]


@pytest.mark.parametrize(
    "cmd, word",
    [
        (["info", "{tmp}/nothing"], "no session file at"),
        (["info", "{tmp}/not_mcap.mcap"], "is not an MCAP file"),
        (["repair", "{tmp}/nothing", "-o", "{tmp}/o.mcap"], "no session file at"),
        (["repair", "{session}", "-o", "{session}/capture.mcap"], "never rewrites the original"),
        (["repair", "{session}", "-o", "{session}"], "already exists"),
    ],
)
def test_info_repair_bad_input(session, tmp_path, capsys, cmd, word):
    (tmp_path / "not_mcap.mcap").write_bytes(b"hello world, not mcap")
    before = (session / "capture.mcap").read_bytes()
    code, _, err = run_cli([c.format(tmp=tmp_path, session=session) for c in cmd], capsys)
    assert code == 2 and word in err and "Traceback" not in err
    assert (session / "capture.mcap").read_bytes() == before
