"""Protocol files: the thesis default, round trip, and every bad input through the CLI (line and key named)."""

from __future__ import annotations

import pytest
from station_helpers import run_cli

from station.motions import THESIS_MOTIONS
from station.protocol import Protocol, default_protocol, load_protocol, parse_protocol


def test_default_protocol_is_the_thesis_design():
    p = default_protocol()
    plan = p.plan()
    assert len(THESIS_MOTIONS) == 22 and len(plan) == 66  # §6.4.3: 22 motions, three trials each
    assert [t.session_name("S1") for t in plan[:4]] == ["S1_M01_T1", "S1_M01_T2", "S1_M01_T3", "S1_M02_T1"]
    assert plan[3].instruction.startswith("Raise arms sideways touching hands above head.")
    assert "chair" in next(t for t in plan if t.motion == "M20").instruction


def test_protocol_round_trip_and_options(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "subject: S7\noutput: day1\ndevice: 'sim:motion={motion},trial={trial}'\nmocap: serial:/dev/ttyUSB0\n"
        "trials: 2\nduration_s: 12\nmotions:\n  - M2\n  - {motion: m13, trials: [1, 3], duration_s: 8,"
        " instruction: Squat twice}\n"
    )
    p = load_protocol(f)
    assert Protocol.from_dict(p.to_dict()) == p
    assert p.output == str(tmp_path / "day1")
    assert [(t.motion, t.trial, t.duration_s) for t in p.plan()] == [
        ("M02", 1, 12.0),
        ("M02", 2, 12.0),
        ("M13", 1, 8.0),
        ("M13", 3, 8.0),
    ]
    assert p.device_for(p.plan()[2]) == "sim:motion=M13,trial=1"
    assert p.plan()[2].instruction == "Squat twice"


BAD = [
    ("subject: S1\nmotions:\n  - M02\n  - M23\n", ":4: key 'motions[1]': unknown motion 'M23'"),
    (
        "subject: S1\nmotions:\n  - M02\n  - {motion: M2, trials: [2]}\n",
        ":4: key 'motions[1]': duplicate trial: M02 trial 2 is already planned at line 3",
    ),
    (
        "subject: S1\nmotions:\n  - {motion: M05, trials: [1, 2, 1]}\n",
        ":3: key 'motions[0].trials': duplicate trial 1 (already listed at line 3)",
    ),
    ("subject: S1\ntrails: 3\nmotions: [M01]\n", ":2: key 'trails': unknown key; did you mean 'trials'?"),
    ("subject: S1\nmotions:\n  - {motion: M01, trial: 2}\n", ":3: key 'motions[0].trial': unknown key"),
    ("subject: S1\nbackground_s: two\nmotions: [M01]\n", ":2: key 'background_s': 'two' is not a number"),
    ("subject: S1\ntrials: 0\nmotions: [M01]\n", ":2: key 'trials': 0: need at least 1 trial"),
    ("subject: S1\ndevice: 'sim:motion={moton}'\nmotions: [M01]\n", ":2: key 'device': unknown placeholder {moton}"),
    ("subject: S 1\nmotions: [M01]\n", ":1: key 'subject': 'S 1': use letters"),
    ("subject: S1\nmotions: []\n", ":2: key 'motions': must be a non-empty list"),
    ("subject: S1\nsubject: S2\nmotions: [M01]\n", ":2: key 'subject' appears twice (first at line 1)"),
    ("subject: S1\nmotions: [M01\n", "not valid YAML"),
    ("motions: [M01]\n", "key 'subject' is missing"),
    ("", "the file is empty"),
]


@pytest.mark.parametrize("text,msg", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_protocol_via_cli(tmp_path, capsys, text, msg):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    code, out, err = run_cli(["protocol", "show", f], capsys)
    assert code == 2, err
    assert err.startswith(f"kinlab: error: {f}") and msg in err, err
    assert "Traceback" not in err


def test_missing_protocol_file(tmp_path, capsys):
    code, _, err = run_cli(["check", tmp_path / "nope.yaml", "--fast"], capsys)
    assert code == 2 and "protocol file" in err and "not found" in err and "kinlab protocol init" in err


def test_protocol_init_writes_a_loadable_file_and_never_overwrites(tmp_path, capsys):
    f = tmp_path / "day.yaml"
    code, _, err = run_cli(["protocol", "init", f, "--subject", "S4", "--mocap", "serial:/dev/ttyUSB0"], capsys)
    assert code == 0, err
    p = load_protocol(f)
    assert p.subject == "S4" and p.mocap == "serial:/dev/ttyUSB0" and len(p.plan()) == 66
    code, out, _ = run_cli(["protocol", "show", f], capsys)
    assert code == 0 and "S4_M22_T3" in out
    code, _, err = run_cli(["protocol", "init", f], capsys)
    assert code == 2 and "does not overwrite" in err


def test_parse_protocol_names_the_source():
    from station.errors import ProtocolError

    with pytest.raises(ProtocolError, match=r"^lab\.yaml:1: key 'subject'"):
        parse_protocol("subject: [S1]\nmotions: [M01]\n", "lab.yaml")


def test_preview_address(tmp_path, capsys):
    p = parse_protocol("subject: S1\npreview: 9001\nmotions: [M01]\n", "p.yaml")
    assert p.preview == "127.0.0.1:9001"
    f = tmp_path / "p.yaml"
    f.write_text("subject: S1\nmotions: [M01]\npreview: here:there\n")
    code, _, err = run_cli(["protocol", "show", f], capsys)
    assert code == 2 and ":3: key 'preview': 'here:there': give HOST:PORT" in err
