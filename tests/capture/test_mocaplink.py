"""The serial sync-box link through pyserial against a pseudo-terminal peer (docs/syncbox-protocol.md)."""

from __future__ import annotations

import os
import time

import pytest
from helpers import run_cli
from syncbox_peer import SyncBoxPeer

from capture.mocaplink import MocapLinkError, open_mocap_link
from capture.records import SyncEvent
from capture.sessionreader import SessionReader
from capture.syncbox import parse_line


@pytest.fixture
def peer():
    p = SyncBoxPeer(rate_hz=200)
    yield p
    p.close()


def _collect(link, seconds):
    out = []
    t = time.monotonic()
    while time.monotonic() - t < seconds:
        out += link.poll()
    return out


def test_trigger_frames_stop_with_host_times(peer):
    link = open_mocap_link(f"serial:{peer.port}")
    info = link.open()
    assert info["box"] == "HELLO kinlab-syncbox 1" and info["baud"] == "115200"
    t0 = time.time_ns()
    trig = link.trigger()
    assert trig.kind == "trigger" and trig.host_time_ns >= t0
    evs = _collect(link, 0.3)
    evs += link.stop()
    link.close()
    assert peer.received[:2] == ["HELLO", "START"] and peer.received[-1] == "STOP"
    assert evs[0].kind == "trigger" and evs[0].text == "ack" and evs[0].box_time_us >= 0
    frames = [e for e in evs if e.kind == "frame"]
    assert [e.mocap_frame for e in frames] == list(range(1, len(frames) + 1))  # every frame, in order
    assert len(frames) > 20
    assert all(a.host_time_ns <= b.host_time_ns for a, b in zip(frames, frames[1:]))
    assert all(a.box_time_us < b.box_time_us for a, b in zip(frames, frames[1:]))
    assert evs[-1].kind == "stop" and evs[-1].box_time_us > frames[-1].box_time_us
    assert sum(e.kind == "frame" for e in evs) == peer.sent_frames


def test_port_vanishing_gives_one_lost_event(peer):
    link = open_mocap_link(f"serial:{peer.port}")
    link.open()
    link.trigger()
    before = _collect(link, 0.1)
    peer.vanish()
    after = _collect(link, 0.2)
    assert any(e.kind == "frame" for e in before)
    lost = [e for e in after if e.kind == "lost"]
    assert len(lost) == 1 and "vanished" in lost[0].text
    assert link.stop() == []  # nothing more from a vanished port
    link.close()


def test_open_errors_name_the_port_and_what_to_do(tmp_path):
    with pytest.raises(MocapLinkError, match=r"cannot open serial port /nonexistent/tty.*--mocap none"):
        open_mocap_link("serial:/nonexistent/tty").open()
    m, s = os.openpty()  # a port where nothing answers
    try:
        with pytest.raises(MocapLinkError, match="no answer to HELLO"):
            open_mocap_link(f"serial:{os.ttyname(s)}", hello_timeout_s=0.3).open()
    finally:
        os.close(m)
        os.close(s)
    other = SyncBoxPeer(hello="HELLO some-other-gadget 3")
    try:
        with pytest.raises(MocapLinkError, match="not a kinlab sync box"):
            open_mocap_link(f"serial:{other.port}").open()
    finally:
        other.close()
    with pytest.raises(MocapLinkError, match="unknown MOCAP link"):
        open_mocap_link("usb:3")
    assert open_mocap_link("none") is None


@pytest.mark.parametrize(
    "line, want",
    [
        ("F 12 34567", SyncEvent("frame", 5, 12, 34567)),
        ("T 100", SyncEvent("trigger", 5, -1, 100, "ack")),
        ("X 900", SyncEvent("stop", 5, -1, 900, "ack")),
        ("E marker cameras not ready", SyncEvent("error", 5, -1, -1, "marker cameras not ready")),
        ("HELLO kinlab-syncbox 1", None),
        ("F twelve 3", SyncEvent("error", 5, -1, -1, "unparsed line from sync box: 'F twelve 3'")),
    ],
)
def test_parse_line(line, want):
    assert parse_line(line, 5) == want


def test_record_with_sync_box_logs_every_mocap_frame(tmp_path, peer, capsys):
    code, _, err = run_cli(
        [
            "record",
            tmp_path / "s",
            "--device",
            "pattern",
            "--seconds",
            "0.6",
            "--mocap",
            f"serial:{peer.port}",
            "--no-status",
        ],
        capsys,
    )
    assert code == 0, err
    with SessionReader(tmp_path / "s") as r:
        sync = r.sync_events()
        assert r.metadata["mocap"]["box"].startswith("HELLO kinlab-syncbox")
    kinds = [e.kind for e in sync]
    assert kinds[0] == "trigger" and kinds[-1] == "stop" and "lost" not in kinds
    frames = [e.mocap_frame for e in sync if e.kind == "frame"]
    assert frames == list(range(1, len(frames) + 1)) and len(frames) == peer.sent_frames
    assert len(frames) > 60  # 200 Hz over 0.6 s


def test_port_vanishes_mid_trial_recording_continues(tmp_path, peer, capsys):
    peer.vanish_after_frames = 100  # the cable is pulled 0.5 s into the trial, however long the device took to open
    code, _, err = run_cli(
        [
            "record",
            tmp_path / "s",
            "--device",
            "pattern",
            "--seconds",
            "1.5",
            "--mocap",
            f"serial:{peer.port}",
            "--no-status",
        ],
        capsys,
    )
    assert code == 0, err
    assert "MOCAP link was lost" in err and "recording continued" in err
    with SessionReader(tmp_path / "s") as r:
        sync = r.sync_events()
        ev = r.events()
        n = len([s for s in r.frame_stamps("depth")])
    assert [e.kind for e in sync].count("lost") == 1 and sync[-1].kind == "lost"
    assert any(e.code == "mocap_lost" and e.level == "warning" for e in ev)
    assert n >= 40  # the Kinect side recorded the whole 1.5 s
