"""Live preview over the Foxglove WebSocket protocol: a real client (websockets, foxglove.websocket.v1)
receives depth, colour and status while `kinlab record --preview` records; clients that flap or never
read cost the recording nothing; a port in use is a clear error."""

from __future__ import annotations

import json
import socket

import numpy as np
from foxglove_client import collect, jpeg_in
from helpers import popen_cli, run_cli

from capture.preview import colourise_depth, parse_address


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _summary(d):
    from capture.info import summarise

    return summarise(d)


def test_a_foxglove_client_sees_the_live_recording(tmp_path):
    port = _free_port()
    out = tmp_path / "S1_M02_T1"
    p = popen_cli(
        [
            "record",
            out,
            "--device",
            "pattern",
            "--seconds",
            "8",
            "--no-status",
            "--preview",
            f"127.0.0.1:{port}",
            "--preview-rate",
            "5",
        ]
    )
    try:
        got = collect(f"ws://127.0.0.1:{port}", ["/preview/depth", "/preview/color", "/preview/status"], 8.0, enough=6)
        # a flapping client and one that subscribes and then never reads
        for _ in range(5):
            collect(f"ws://127.0.0.1:{port}", ["/preview/depth"], 0.05)
        collect(f"ws://127.0.0.1:{port}", ["/preview/depth", "/preview/color"], 1.0, read=False)
    finally:
        _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert got["server"]["name"] == "kinlab record"
    assert got["channels"]["/preview/depth"]["schemaName"] == "foxglove.CompressedImage"
    depth, color, status = (got["messages"][t] for t in ("/preview/depth", "/preview/color", "/preview/status"))
    assert len(depth) >= 5 and len(color) >= 5 and len(status) >= 5
    img = jpeg_in(depth[-1][2])
    assert img is not None and img.shape == (240, 320, 3)
    assert jpeg_in(color[-1][2]).shape == (240, 320, 3)
    st = json.loads(status[-1][2])
    assert st["phase"] == "trial" and st["dropped"] == 0 and st["preview_sent"] > 0
    lat = [(now - t) / 1e6 for now, t, _ in depth]
    assert all(v > 0 for v in lat)  # log time = when the recorder received the frame
    assert "preview sent" in err and "latency" in err
    s = _summary(out)
    assert s["streams"]["depth"]["count"] >= 235 and s["drops"] == {} and s["pairing"]["unpaired_depth"] == 0


def test_port_in_use_is_a_clear_error(tmp_path, capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        code, _, err = _run(
            ["record", tmp_path / "x", "--device", "pattern", "--seconds", "1", "--preview", f"127.0.0.1:{port}"],
            capsys,
        )
    assert code == 2 and f"cannot listen on 127.0.0.1:{port}" in err and "--preview HOST:PORT" in err
    assert not (tmp_path / "x").exists()


def test_bad_preview_address(tmp_path, capsys):
    code, _, err = _run(["record", tmp_path / "x", "--device", "pattern", "--preview", "localhost:http"], capsys)
    assert code == 2 and "--preview 'localhost:http'" in err and not (tmp_path / "x").exists()


def _run(args, capsys):
    return run_cli(args, capsys)


def test_parse_address_and_colour_map():
    assert parse_address("") == ("127.0.0.1", 8765)
    assert parse_address("9000") == ("127.0.0.1", 9000) and parse_address("0.0.0.0:81") == ("0.0.0.0", 81)
    d = np.array([[0, 500, 4500]], np.uint16)
    c = colourise_depth(d)
    assert c.shape == (1, 3, 3) and (c[0, 0] == 0).all() and not (c[0, 1] == c[0, 2]).all()
