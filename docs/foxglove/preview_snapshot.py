"""A picture of what the live preview sends (docs/img/preview_live_track.png), for docs/recording.md.

Foxglove itself is not available on this offline machine, so this draws what a Foxglove client receives,
the way the live-preview layout (docs/foxglove/live-preview.json) shows it: ``kinlab record --preview
--track`` on the virtual lab's sim device, a Foxglove WebSocket client (tests/capture/foxglove_client.py)
subscribed to the preview; the picture is one tick's ``/preview/color`` and ``/preview/depth`` JPEGs as
received, the ``/preview/track`` ImageAnnotations of that depth frame (decoded from the protobuf bytes
received and drawn over the depth, as the Image panel draws them) and the two status panels' JSON.

    .venv/bin/python docs/foxglove/preview_snapshot.py [OUT.png]
"""

from __future__ import annotations

import json
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "capture"))
from foxglove_client import collect, jpeg_in  # noqa: E402

SIM = "sim:subject=S1,motion=M02,trial=1,seconds=60,background=1,seed=3"
TOPICS = ["/preview/color", "/preview/depth", "/preview/status", "/preview/track", "/preview/track/status"]


def _fields(buf: bytes):
    """(field number, wire type, value) of a protobuf message (value: int, bytes or the 8/4 raw bytes)."""
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, i = _varint(buf, i)
        elif wt == 1:
            v, i = buf[i : i + 8], i + 8
        elif wt == 2:
            n, i = _varint(buf, i)
            v, i = buf[i : i + n], i + n
        elif wt == 5:
            v, i = buf[i : i + 4], i + 4
        else:
            raise ValueError(f"protobuf wire type {wt}")
        yield num, wt, v


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    out = shift = 0
    while True:
        b = buf[i]
        i += 1
        out |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return out, i


def _doubles(msg: bytes) -> dict[int, float]:
    return {n: struct.unpack("<d", v)[0] for n, wt, v in _fields(msg) if wt == 1}


def decode_annotations(payload: bytes) -> list[dict]:
    """foxglove.ImageAnnotations -> its PointsAnnotations: type, points (x, y), outline colour, thickness."""
    out = []
    for num, _, v in _fields(payload):
        if num != 2:  # 1 circles, 2 points, 3 texts
            continue
        a: dict = {"type": 0, "points": [], "color": (1.0, 1.0, 1.0, 1.0), "thickness": 1.0}
        for n, wt, w in _fields(v):
            if n == 2:
                a["type"] = w
            elif n == 3:
                p = _doubles(w)
                a["points"].append((p.get(1, 0.0), p.get(2, 0.0)))
            elif n == 4:
                c = _doubles(w)
                a["color"] = tuple(c.get(k, 0.0) for k in (1, 2, 3, 4))
            elif n == 7 and wt == 1:
                a["thickness"] = struct.unpack("<d", w)[0]
        out.append(a)
    return out


def draw(depth_bgr: np.ndarray, anns: list[dict], scale: int) -> np.ndarray:
    img = cv2.resize(depth_bgr, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    for a in anns:
        r, g, b, _ = a["color"]
        col = (int(255 * b), int(255 * g), int(255 * r))
        pts = [(int(round(x * scale)), int(round(y * scale))) for x, y in a["points"]]
        if a["type"] == 4:  # LINE_LIST: pairs
            for p, q in zip(pts[0::2], pts[1::2]):
                cv2.line(img, p, q, col, max(1, int(a["thickness"] * scale / 2)), cv2.LINE_AA)
        else:  # POINTS
            for p in pts:
                cv2.circle(img, p, 3 * scale, col, -1, cv2.LINE_AA)
    return img


def text_panel(lines: list[str], width: int, title: str) -> np.ndarray:
    h = 22 * (len(lines) + 1) + 10
    img = np.full((h, width, 3), 250, np.uint8)
    cv2.putText(img, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (90, 60, 0), 1, cv2.LINE_AA)
    for k, ln in enumerate(lines):
        cv2.putText(img, ln, (8, 42 + 22 * k), cv2.FONT_HERSHEY_PLAIN, 1.05, (20, 20, 20), 1, cv2.LINE_AA)
    return img


def main(out_png: Path) -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    tmp = Path(tempfile.mkdtemp(prefix="kinlab-snap-"))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    argv = [sys.executable, "-m", "kinlab", "record", str(tmp / "S1_M02_T1"), "--device", SIM, "--background", "1"]
    argv += ["--no-status", "--preview", f"127.0.0.1:{port}", "--preview-rate", "5", "--track"]
    p = subprocess.Popen(argv, env=env, cwd=REPO, stderr=subprocess.PIPE, text=True)
    got: dict[str, list] = {t: [] for t in TOPICS}
    pick = None
    try:
        t_end = time.monotonic() + 400
        while pick is None and time.monotonic() < t_end and p.poll() is None:
            g = collect(f"ws://127.0.0.1:{port}", TOPICS, 5.0)
            for t in TOPICS:
                got[t] += g["messages"][t]
            depth = {m[1]: m[2] for m in got["/preview/depth"]}  # log time = the frame's receive time
            for _, t_ns, payload in reversed(got["/preview/track"]):
                anns = decode_annotations(payload)
                if t_ns in depth and any(a["points"] for a in anns):
                    pick = (t_ns, anns, depth[t_ns])
                    break
    finally:
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
    if pick is None:
        print(f"no skeleton arrived with its depth frame; recorder said:\n{err[-2000:]}", file=sys.stderr)
        return 1
    t_ns, anns, depth_payload = pick
    color = min(got["/preview/color"], key=lambda m: abs(m[1] - t_ns))
    status = max((m for m in got["/preview/status"] if m[0] <= color[0] + 10**9), key=lambda m: m[0], default=None)
    track = [json.loads(m[2]) for m in got["/preview/track/status"] if json.loads(m[2]).get("frame_t_ns") == t_ns]
    scale = 2
    c_img = cv2.resize(jpeg_in(color[2]), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    d_img = draw(jpeg_in(depth_payload), anns, scale)
    top = np.hstack([c_img, np.full((c_img.shape[0], 8, 3), 40, np.uint8), d_img])
    st = json.loads(status[2]) if status else {}
    rec_lines = [f"{k}: {json.dumps(v)}" for k, v in st.items() if k not in ("frames",)][:9]
    tr = track[0] if track else {}
    tr_lines = [
        f"{k}: {json.dumps(tr.get(k))}"
        for k in ("state", "status", "body", "offered", "tracked", "dropped", "skeletons", "fps", "latency_ms")
    ]
    w = top.shape[1] // 2 - 4
    left = text_panel(rec_lines, w, "/preview/status (recorder)")
    right = text_panel(tr_lines, top.shape[1] - w - 8, "/preview/track/status (live tracker)")
    h = max(left.shape[0], right.shape[0])
    bottom = np.hstack([_pad(left, h), np.full((h, 8, 3), 40, np.uint8), _pad(right, h)])
    cv2.imwrite(str(out_png), np.vstack([top, np.full((8, top.shape[1], 3), 40, np.uint8), bottom]))
    n = {t: len(v) for t, v in got.items()}
    print(f"{out_png}: frame {t_ns}, {sum(len(a['points']) for a in anns)} annotation points; received {n}")
    return 0


def _pad(img: np.ndarray, h: int) -> np.ndarray:
    if img.shape[0] >= h:
        return img[:h]
    return np.vstack([img, np.full((h - img.shape[0], img.shape[1], 3), 250, np.uint8)])


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "docs" / "img" / "preview_live_track.png"))
