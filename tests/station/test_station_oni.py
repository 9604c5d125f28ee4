"""The station recording from an .oni (protocol device ``openni:FILE.oni``): each take is a child
``kinlab record``, which plays the file back in its own child (capture/onichild.py), so a native crash
of the OpenNI2 runtime on a damaged recording is a failed take with kinlab's one-line message — the
station goes on, no session folder is left, the .oni is unchanged — and a good file is an ordinary take."""

from __future__ import annotations

from station_helpers import Terminal, accept_and_complete, failed_take, nothing_recorded, quit_station, write_protocol


def _damaged(test_data, tmp_path):
    """The carried real recording with 4 bytes of its first frame's header overwritten (0x7fffffff at byte
    1363): the real OpenNI2 runtime dies on it with SIGSEGV (tests/capture/test_oni_child_crash.py)."""
    b = bytearray((test_data / "oni" / "kinect_room_12frames.oni").read_bytes())
    b[1363:1367] = bytes.fromhex("7fffffff")
    bad = tmp_path / "damaged.oni"
    bad.write_bytes(bytes(b))
    return bad, bytes(b)


def test_a_runtime_crash_on_the_protocols_oni_is_a_failed_take_and_the_station_goes_on(tmp_path, test_data):
    bad, content = _damaged(test_data, tmp_path)
    proto = write_protocol(tmp_path / "day.yaml", device=f"openni:{bad}", motions=["M02"], trials=1, background_s=0)
    term = Terminal(["station", proto, "--no-checks"], tmp_path, cols=400)
    try:
        msg = failed_take(term, "M02", "S1_M02_T1")
        assert msg.startswith("kinlab: error: ") and f"recording {bad}: the OpenNI2 runtime crashed (SIGSEGV)" in msg, (
            msg
        )
        quit_station(term)
        assert "Traceback" not in term.text and "core dumped" not in term.text, term.text[-3000:]
    finally:
        term.close()
    evs = nothing_recorded(tmp_path / "out", "S1_M02_T1")
    assert "OpenNI2 runtime crashed (SIGSEGV)" in evs[1]["error"]
    assert bad.read_bytes() == content


def test_a_good_oni_is_an_ordinary_take(tmp_path, test_data):
    """The station plays the file at its real speed (a stream's frames the reader is late for are skipped by
    the runtime and counted as dropped); its end is the device's end, not a stall. The runtime's
    timing-dependent crash on an intact file (about 1 in 10 at load 35 here) is a failed take: the
    operator presses space again, as the message says."""
    oni = test_data / "oni" / "kinect_room_12frames.oni"
    proto = write_protocol(tmp_path / "day.yaml", device=f"openni:{oni}", motions=["M02"], trials=1, background_s=0)
    term = Terminal(["station", proto, "--no-checks"], tmp_path, cols=400)
    try:
        term.expect(r"NEXT  M02 trial 1 .*-> S1_M02_T1\n", timeout=90)
        for _attempt in range(4):
            term.expect(r"\[space\] start")
            term.send(" ")
            m = term.expect(r"DONE  S1_M02_T1  .*\nQC    (.*)\n|NOT RECORDED: ([^\n]*)\n", timeout=180)
            if m.group(2) is None:
                break
            assert "OpenNI2 runtime crashed" in m.group(2), m.group(2)  # the runtime's crash, contained
        else:
            raise AssertionError("4 takes of an intact .oni crashed the runtime")
        assert "stopped early" not in term.text and "no frame for" not in term.text, term.text[-2000:]
        accept_and_complete(term)
    finally:
        term.close()
    from mcap.reader import make_reader

    with open(tmp_path / "out" / "S1_M02_T1" / "capture.mcap", "rb") as fh:  # the mcap library, CRCs checked
        n = sum(
            ch.topic == "/kinect/depth/image_raw" for _, ch, _ in make_reader(fh, validate_crcs=True).iter_messages()
        )
    assert 6 <= n <= 12  # real speed: the runtime skips what the reader was late for (counted as dropped)
