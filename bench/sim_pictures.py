"""Pictures of simulated trials: depth (colour-mapped), colour image with the MOCAP markers projected.

Writes small PNGs under docs/img/ (or --out): for each (subject, motion, time) one image
with the Kinect depth on the left and the colour image on the right; the exported MOCAP
markers of the nearest MOCAP frame are projected with the true camera (green: labelled,
red: unlabelled phantom, grey ring: labelled marker missing in that frame).

Usage: .venv/bin/python bench/sim_pictures.py [--out docs/img]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from labsim.world import TrialWorld  # noqa: E402

CMU = REPO / "tests" / "data" / "cmu"  # carried (tests/data/SOURCES.md)
SHOTS = [
    ("S1", "M02", 1, [2.5, 5.0]),
    ("S3", "M20", 1, [5.5]),
    ("S2", "M18", 2, [4.0]),
    ("S4", f"amc:{CMU / '14.asf'}:{CMU / '14_24.amc'}", 1, [6.0]),
]


def depth_colour(d: np.ndarray) -> np.ndarray:
    img = cv2.applyColorMap(np.clip((d.astype(float) - 500) / 4100 * 255, 0, 255).astype(np.uint8), cv2.COLORMAP_JET)
    img[d == 0] = 0
    return img


def shot(subject: str, motion: str, trial: int, times: list[float], out: Path) -> list[Path]:
    w = TrialWorld(subject, motion, trial=trial, seed=7, seconds=max(times) + 0.5)
    want = {int(round(t * w.fps)) for t in times}
    frames = {}
    for i, f in enumerate(w.kinect_frames()):
        if i in want:
            frames[i] = f
    w.trigger(w.rig.exposure_ns(0) - 50_000_000)
    tmp = Path(tempfile.mkdtemp())
    w.write_mocap(tmp / "m.trc")
    w.write_truth(tmp / "truth")
    mt = np.load(tmp / "truth" / "mocap_truth.npz")
    names = list(mt["exported_names"])
    K = len(w.marker_names)
    Tcw = w.T_world_camera.inverse()
    paths = []
    for i, f in sorted(frames.items()):
        t = w.rig.exposure_ns(i)
        j = int(np.argmin(np.abs(mt["exposure_host_ns"] - t)))
        X = mt["exported_xyz_mm"][j]
        uv = w.optics.project(Tcw.apply(np.nan_to_num(X, nan=0.0)))
        uv_true = w.optics.project(Tcw.apply(mt["markers_mm"][j]))
        rgb = f.rgb[:, :, ::-1].copy()
        for k in range(len(names)):
            if np.isfinite(X[k]).all():
                col = (0, 255, 0) if k < K else (0, 0, 255)
                cv2.circle(rgb, tuple(np.round(uv[k]).astype(int)), 3, col, -1)
            elif k < K:
                cv2.circle(rgb, tuple(np.round(uv_true[k]).astype(int)), 4, (160, 160, 160), 1)
        img = np.hstack([depth_colour(f.depth), rgb])
        img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
        label = f"{subject} {w.motion_name[:28]} t={i / w.fps:.1f}s frame {f.frame_index}"
        cv2.putText(img, label, (6, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
        tag = w.motion_name.split(":")[-1].replace(".amc", "") if w.motion_name.startswith("amc:") else w.motion_name
        p = out / f"sim_{subject}_{tag}_f{f.frame_index:04d}.png"
        cv2.imwrite(str(p), img)
        paths.append(p)
    return paths


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(REPO / "docs" / "img"))
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for s, m, tr, ts in SHOTS:
        for p in shot(s, m, tr, ts, out):
            print(f"wrote {p}")


if __name__ == "__main__":
    main()
