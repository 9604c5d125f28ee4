"""CPU time of the detector per frame: real 320×240 (UTD-MHAD) and virtual-lab 640×480, two configs alternating.

Each frame is detected with every configuration in turn inside one process (so the shared
machine's load hits all alike); CPU time (``time.process_time``) per call, medians printed,
with the ratio. Default configurations: ``new`` (DetectConfig(): the detector's default, the body-part forest's
hands scored by tracker/hands.py), ``shape`` (hand_source="shape": the geodesic detector's own hands, the tracker's) and ``lsc`` (the thesis'
Tier-1/Tier-2 path on the 4-pixel grid: method=lsc, cell_mm=0).

    .venv/bin/python bench/track_detect_time.py [--utd ../shared/data/utd_mhad] [--sim DATASET]
        [--actions 1-27:3] [--frames 40]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "tracker"))
import utd_load  # noqa: E402

from tracker import detect as dt  # noqa: E402

CONFIGS = {
    "new": dt.DetectConfig(),  # the default: the forest's hands, scored (tracker/hands.py)
    "shape": dt.DetectConfig(hand_source="shape"),  # the geodesic detector's own hands (before the forest)
    "lsc": dt.DetectConfig(method="lsc", cell_mm=0.0),
}


def time_frames(frames, K, bg, dist=None) -> dict[str, np.ndarray]:
    out = {k: [] for k in CONFIGS}
    prev = {k: np.full((5, 3), np.nan) for k in CONFIGS}
    for f in frames:
        for k, cfg in CONFIGS.items():
            c0 = time.process_time()
            r = dt.detect(f, K, bg, prev[k], None, cfg, dist)
            out[k].append(time.process_time() - c0)
            prev[k] = np.where(np.isfinite(r.endpoints), r.endpoints, prev[k])
    return {k: np.array(v) * 1000 for k, v in out.items()}


def report(label: str, t: dict[str, np.ndarray]) -> None:
    med = {k: float(np.median(v)) for k, v in t.items()}
    print(
        f"{label}: "
        + ", ".join(f"{k} median {med[k]:.2f} ms (p90 {np.percentile(t[k], 90):.2f})" for k in t)
        + f"; new/shape {med['new'] / med['shape']:.2f}, new/lsc {med['new'] / med['lsc']:.2f}; {len(t['new'])} frames",
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--utd", type=Path, default=ROOT.parent / "shared" / "data" / "utd_mhad")
    ap.add_argument("--sim", type=Path, default=None, help="folder of `kinlab sim trial` sessions")
    ap.add_argument("--actions", default="1-27:3", help="first-last:stride")
    ap.add_argument("--frames", type=int, default=40, help="frames per sequence")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared); CPU time per detect() call")
    rng, _, stride = a.actions.partition(":")
    lo, _, hi = rng.partition("-")
    # warm-up: compile the kernels outside the timing
    z = np.zeros((240, 320), np.uint16)
    z[60:200, 140:180] = 2800
    for cfg in CONFIGS.values():
        dt.detect(z, utd_load.K, None, None, None, cfg)
    if a.utd.is_dir():
        t = {k: [] for k in CONFIGS}
        for act in range(int(lo), int(hi or lo) + 1, int(stride or 1)):
            for s in (1, 2):
                depth, _ = utd_load.load(a.utd, act, s)
                r = time_frames(depth[: a.frames], utd_load.K, None)
                for k in t:
                    t[k].extend(r[k])
        report("UTD-MHAD 320x240", {k: np.array(v) for k, v in t.items()})
    if a.sim is not None:
        sys.path.insert(0, str(ROOT / "bench"))
        import simlab

        from calibration.calibfile import load_calibration
        from capture import topics
        from capture.sessionreader import SessionReader

        tmp = Path("/tmp/kinlab_bench_detect_time")
        tmp.mkdir(exist_ok=True)
        t = {k: [] for k in CONFIGS}
        for d in sorted(p.parent.parent for p in a.sim.glob("*/truth/truth.json")):
            cal = load_calibration(simlab.calibration_from_truth(d, tmp / f"{d.name}_calib.yaml"))
            with SessionReader(d) as r:
                bg = dt.background_model(np.stack([f.image for f in r.iter_frames(topics.BG_DEPTH)]))
                frames = [f.image for f in r.iter_frames("depth")][: a.frames]
            res = time_frames(frames, cal.camera.K, bg, cal.camera.D)
            for k in t:
                t[k].extend(res[k])
        report("virtual lab 640x480", {k: np.array(v) for k, v in t.items()})
    print(f"load now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
