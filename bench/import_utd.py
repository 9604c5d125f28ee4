"""UTD-MHAD import: speed, and the handedness evidence over every sequence (docs/importers.md).

Imports ../shared/data/utd_mhad (or DIR) with `kinlab import utd-mhad` into a temporary folder,
reads every session back and prints: frames/s of the import; the share of the 14 reference
joints that K projects onto a non-zero (person) pixel of the stored depth image, and the same
share for the mirrored column (what a wrong handedness would give); the SDK's right toe minus
right ankle depth (negative: toes nearer, the person faces the camera); in how many sequences
the right wrist travels farther than the left (the dataset's actions are right-handed), plus
an overlay PNG (joints R red, L blue) of one sequence. Usage::

    .venv/bin/python bench/import_utd.py [DIR] [--overlay /tmp/overlay.png]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _session_stats(s: Path):
    from capture import topics
    from capture.sessionreader import SessionReader

    with SessionReader(s) as r:
        D = np.stack([f.image for f in r.iter_frames("depth")])
        K = np.array(r.camera_info(topics.DEPTH_INFO).k).reshape(3, 3)
    with SessionReader(s, "groundtruth.mcap") as g:
        js = [m.msg for m in g.iter_messages([topics.GT_JOINTS])]
        raw = [m.msg for m in g.iter_messages([topics.GT_REFERENCE_RAW])]
    J = np.stack([np.stack([m.x, m.y, m.z], 1) for m in js])
    rn = list(raw[0].names)
    RR = np.stack([np.stack([m.x, m.y, m.z], 1) for m in raw])
    uv = np.einsum("ij,tkj->tki", K, J)
    u = np.round(uv[..., 0] / uv[..., 2]).astype(int)
    v = np.round(uv[..., 1] / uv[..., 2]).astype(int)
    W = D.shape[2]
    ok = (u >= 0) & (u < W) & (v >= 0) & (v < D.shape[1])
    t, k = np.nonzero(ok)
    hit = float(np.mean(D[t, v[t, k], u[t, k]] > 0))
    hit_m = float(np.mean(D[t, v[t, k], (W - 1) - u[t, k]] > 0))
    dz = float(np.median(RR[:, rn.index("right_foot"), 2] - RR[:, rn.index("right_ankle"), 2]))
    tr = np.linalg.norm(J.max(0) - J.min(0), axis=1)
    return hit, hit_m, dz, bool(tr[6] > tr[7]), D, K, js


def overlay(D, K, js, frames, out: Path, title: str) -> None:
    import cv2

    tiles = []
    for fi in frames:
        d = D[fi].astype(float)
        m = d > 0
        vis = np.zeros(d.shape + (3,), np.uint8)
        if m.any():
            lo, hi = np.percentile(d[m], [1, 99])
            g = np.clip(255 - (d - lo) / (hi - lo + 1e-9) * 200, 40, 255)
            vis[m] = np.stack([g[m]] * 3, 1).astype(np.uint8)
        vis = cv2.resize(vis, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
        P = np.stack([js[fi].x, js[fi].y, js[fi].z], 1)
        uv = (K @ P.T).T
        uv = uv[:, :2] / uv[:, 2:] * 2
        for name, (x, y) in zip(js[fi].names, uv):
            col = (0, 0, 255) if name.startswith("R") else ((255, 0, 0) if name.startswith("L") else (0, 200, 0))
            cv2.circle(vis, (int(round(x)), int(round(y))), 4, col, -1)
            cv2.putText(vis, name, (int(x) + 5, int(y) - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.35, col, 1)
        cv2.putText(
            vis, f"{title} frame {fi} (R red, L blue)", (5, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 255, 255), 1
        )
        tiles.append(vis)
    cv2.imwrite(str(out), np.concatenate(tiles, 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", nargs="?", default=str(Path(__file__).resolve().parents[2] / "shared" / "data" / "utd_mhad"))
    ap.add_argument("--overlay", default="/tmp/utd_overlay_S1_A03_T1.png")
    a = ap.parse_args()
    from capture.cli_import import import_utd_mhad

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "utd"
        t0 = time.perf_counter()
        summ = import_utd_mhad(Path(a.src), out)
        dt = time.perf_counter() - t0
        n = sum(s["frames"] for s in summ)
        rows = [(s["name"], *_session_stats(out / s["name"])) for s in summ]
        sel = next((r for r in rows if r[0] == "S1_A03_T1"), rows[0])
        overlay(sel[5], sel[6], sel[7], [0, len(sel[7]) // 3, len(sel[7]) // 2], Path(a.overlay), sel[0])
    hits = [r[1] for r in rows]
    hm = [r[2] for r in rows]
    dz = [r[3] for r in rows]
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    print(f"import: {len(summ)} sequences, {n} frames in {dt:.1f} s ({n / dt:.0f} frames/s, incl. progress output)")
    print(
        f"joints on the person: median {np.median(hits):.3f}, min {min(hits):.3f}; mirrored column: median"
        f" {np.median(hm):.3f}, max {max(hm):.3f}"
    )
    print(
        f"right toe - right ankle depth: median {np.median(dz) * 1000:.0f} mm (negative: facing the camera),"
        f" {sum(d < 0 for d in dz)}/{len(dz)} sequences negative"
    )
    print(f"right wrist travels farther than left: {sum(r[4] for r in rows)}/{len(rows)} sequences")
    print(f"overlay: {a.overlay}")


if __name__ == "__main__":
    main()
