"""A strip of frames of a tracked session for the docs: depth (grey), the reference skeleton
(red), the tracked skeleton (blue), frame number and the frame's mean joint error.

    .venv/bin/python bench/track_strip.py SESSION [SESSION ...] -o docs/img/strip.png [--frames 6] [--scale 2]

Each session becomes one row (cropped to the body); the rows are stacked.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

EDGES = [
    ("H", "N"),
    ("N", "RS"),
    ("N", "LS"),
    ("RS", "RE"),
    ("RE", "RW"),
    ("LS", "LE"),
    ("LE", "LW"),
    ("N", "RH"),
    ("N", "LH"),
    ("RH", "LH"),
    ("RH", "RK"),
    ("RK", "RA"),
    ("LH", "LK"),
    ("LK", "LA"),
]


def _draw(img, uv, col, s):
    import cv2

    from tracker import skeleton as sk

    ix = {j: i for i, j in enumerate(sk.EVAL_JOINTS)}
    for a, b in EDGES:
        p, q = uv[ix[a]], uv[ix[b]]
        if np.all(np.isfinite([*p, *q])):
            cv2.line(img, (int(p[0] * s), int(p[1] * s)), (int(q[0] * s), int(q[1] * s)), col, 2, cv2.LINE_AA)
    for name in ("RW", "RA"):  # mark the right side
        p = uv[ix[name]]
        if np.all(np.isfinite(p)):
            cv2.circle(img, (int(p[0] * s), int(p[1] * s)), 4, col, -1)


def row(session: Path, n: int, scale: int) -> np.ndarray:
    import cv2

    from capture import topics
    from capture.sessionreader import SessionReader
    from tracker import inputs
    from tracker.detect import project
    from tracker.outputs import read_tracked_joints

    frames, J = read_tracked_joints(session)
    gt = inputs.read_ground_truth(session) or {}
    K, D = inputs.capture_camera(session) if not (session / "calibration.yaml").exists() else (None, None)
    if K is None:
        from calibration.calibfile import load_calibration

        cal = load_calibration(inputs.find_calibration(session, None))
        K, D = cal.camera.K, cal.camera.D
    pick = set(int(frames[i]) for i in np.linspace(0, len(frames) - 1, n).astype(int))
    tiles, boxes, labels = [], [], []
    with SessionReader(session) as r:
        for f in r.iter_frames(topics.DEPTH):
            k = int(f.sequence)
            if k not in pick:
                continue
            d = f.image.astype(float)
            m = d > 0
            g = np.zeros(d.shape, np.uint8)
            if m.any():
                g[m] = np.clip(255 - (d[m] - d[m].min()) / (np.ptp(d[m]) + 1) * 170, 60, 255)
            img = cv2.resize(
                cv2.cvtColor(g, cv2.COLOR_GRAY2BGR), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST
            )
            i = int(np.flatnonzero(frames == k)[0])
            G = gt.get(k)
            err = float(np.nanmean(np.linalg.norm(J[i] - G, axis=1))) if G is not None else float("nan")
            if G is not None:
                _draw(img, project(G, K, D), (40, 40, 230), scale)
            _draw(img, project(J[i], K, D), (230, 140, 30), scale)
            labels.append(f"#{k}  {err * 100:.1f} cm")
            rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
            boxes.append(
                (rows[0], rows[-1], cols[0], cols[-1]) if rows.size else (0, d.shape[0] - 1, 0, d.shape[1] - 1)
            )
            tiles.append(img)
    r0 = max(min(b[0] for b in boxes) - 25, 0) * scale
    r1 = min(max(b[1] for b in boxes) + 10, tiles[0].shape[0] // scale) * scale
    c0 = max(min(b[2] for b in boxes) - 40, 0) * scale
    c1 = min(max(b[3] for b in boxes) + 40, tiles[0].shape[1] // scale) * scale
    crops = [np.ascontiguousarray(t[r0:r1, c0:c1]) for t in tiles]
    for c, text in zip(crops, labels):
        cv2.putText(c, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    out = np.hstack(crops)
    cv2.putText(
        out, session.name, (6, out.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (200, 255, 200), 1, cv2.LINE_AA
    )
    return out


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sessions", nargs="+", type=Path)
    ap.add_argument("-o", type=Path, required=True)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--scale", type=int, default=2)
    a = ap.parse_args(argv)
    rows = [row(s, a.frames, a.scale) for s in a.sessions]
    w = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, w - r.shape[1]), (0, 0))) for r in rows]
    a.o.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(a.o), np.vstack(rows))
    print(a.o)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
