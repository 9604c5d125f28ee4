"""`kinlab record --preview … --track`: the tracker's live skeleton in the preview (station/livetrack.py).

The virtual lab's sim device records a trial through the real recorder while a real Foxglove
WebSocket client (websockets) reads the skeleton channels: skeleton annotations and joint
status arrive, and the recorder records every frame (0 dropped, 0 late).
"""

from __future__ import annotations

import json
import signal
import socket
import time

import numpy as np
import pytest
from foxglove_client import collect
from helpers import popen_cli, run_cli

from capture.info import summarise


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# From a fresh clone the live worker (niced by 10) first compiles the tracker's numba kernels: on a
# loaded 2-core machine that outlasted a 60 s take (the status stayed `background`, 0 frames tracked).
# The take is long enough for that; the test stops it (Ctrl-C) as soon as 3 skeletons came.
@pytest.mark.timeout(900)
def test_live_skeleton_reaches_a_foxglove_client_and_the_recorder_drops_nothing(tmp_path):
    port = _free_port()
    out = tmp_path / "S1_M02_T1"
    sim = "sim:subject=S1,motion=M02,trial=1,seconds=400,background=1,seed=3"
    p = popen_cli(
        ["record", out, "--device", sim, "--background", "1", "--no-status"]
        + ["--preview", f"127.0.0.1:{port}", "--preview-rate", "5", "--track"]
    )
    topics = ["/preview/track", "/preview/track/status"]
    got = {"channels": {}, "messages": {t: [] for t in topics}}
    try:  # read in windows (a client that reconnects) until 3 skeletons came, then stop the recording (Ctrl-C)
        deadline = time.monotonic() + 500
        while time.monotonic() < deadline and p.poll() is None:
            # the first connection waits for the recorder to start (from a fresh clone it first compiles
            # the tracker's numba kernels, ~20 s CPU, longer on a loaded machine)
            g = collect(f"ws://127.0.0.1:{port}", topics, 5.0, connect_timeout=180.0)
            got["channels"].update(g["channels"])
            for t in topics:
                got["messages"][t] += g["messages"][t]
            if sum(json.loads(m[2])["state"] == "tracking" for m in got["messages"]["/preview/track/status"]) >= 3:
                break
        p.send_signal(signal.SIGINT)
    except OSError as exc:  # no preview server came up: say what the recorder said
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
        raise AssertionError(f"no preview server on port {port} ({exc}); recorder said: {err[-3000:]}") from None
    except BaseException:
        p.kill()
        p.communicate(timeout=120)
        raise
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert got["channels"]["/preview/track"]["schemaName"] == "foxglove.ImageAnnotations"
    status = [json.loads(m[2]) for m in got["messages"]["/preview/track/status"]]
    assert status and "error" not in {s["state"] for s in status}, status[-3:]
    tracked = [s for s in status if s["state"] == "tracking" and s["joints_m"]]
    assert len(tracked) >= 3, [s["state"] for s in status]
    assert status[0]["state"] in ("background", "no_person", "body")  # the empty room first, then the body fit
    assert "depth" in tracked[0]["body"] or "default adult" in tracked[0]["body"]
    for s in tracked:
        J = np.array(s["joints_m"], float)  # (14, 3) camera frame, metres: head above the hips, a person in the room
        assert J.shape == (14, 3) and np.isfinite(J).all()
        assert 1.0 < np.median(J[:, 2]) < 5.0 and J[0, 1] < J[[8, 9], 1].mean() - 0.3
    # each skeleton message carries the depth frame's timestamp; annotations are non-empty while tracking
    ann = got["messages"]["/preview/track"]
    assert len(ann) >= len(tracked)
    assert max(len(m[2]) for m in ann) > 200  # 18 bones + 14 joints of points, not an empty annotation
    # (the client reads in 5 s windows, so an annotation's status may fall between two windows)
    assert len({m[1] for m in ann} & {s["frame_t_ns"] for s in tracked}) >= 2
    assert "live tracker (tracking)" in err and "frames dropped to it (busy)" in err
    s = summarise(out)
    assert s["drops"] == {} and "dropped 0, late 0" in err
    assert s["streams"]["depth"]["count"] > 0 and s["pairing"]["unpaired_depth"] == 0


def test_track_needs_the_preview(tmp_path, capsys):
    code, _, err = run_cli(["record", tmp_path / "x", "--device", "pattern", "--seconds", "1", "--track"], capsys)
    assert code == 2 and "--track" in err and "add --preview HOST:PORT" in err and not (tmp_path / "x").exists()
    assert "Traceback" not in err
