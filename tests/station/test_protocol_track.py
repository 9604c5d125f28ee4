"""The protocol's ``track`` key: the station records with ``kinlab record --preview … --track``; bad values
name the line and key."""

from __future__ import annotations

import io
import os

from station_helpers import run_cli

from station.app import Keys, Station
from station.protocol import Protocol, parse_protocol


def test_track_goes_to_the_recorder_and_round_trips(tmp_path):
    p = parse_protocol(f"subject: S1\noutput: {tmp_path}\npreview: 9001\ntrack: true\nmotions: [M01]\n", "p.yaml")
    assert p.track and Protocol.from_dict(p.to_dict()) == p
    with open(os.devnull) as null:
        keys = Keys(null)
        argv = Station(p, run_checks=False, out=io.StringIO(), keys=keys).record_argv(p.plan()[0], "S1_M01_T1")
        assert argv[argv.index("--preview") + 1] == "127.0.0.1:9001" and "--track" in argv
        off = parse_protocol(f"subject: S1\noutput: {tmp_path}\npreview: 9001\nmotions: [M01]\n", "p.yaml")
        st = Station(off, run_checks=False, out=io.StringIO(), keys=keys)
        assert not off.track and "--track" not in st.record_argv(off.plan()[0], "S1_M01_T1")


def test_track_bad_input_names_line_and_key(tmp_path, capsys):
    f = tmp_path / "p.yaml"
    f.write_text("subject: S1\nmotions: [M01]\ntrack: true\n")
    code, _, err = run_cli(["protocol", "show", f], capsys)
    assert code == 2 and ":3: key 'track': the live skeleton is shown in the preview: set 'preview' too" in err
    f.write_text("subject: S1\npreview: 9001\nmotions: [M01]\ntrack: yes please\n")
    code, _, err = run_cli(["protocol", "show", f], capsys)
    assert code == 2 and ":4: key 'track': 'yes please': give true or false" in err
