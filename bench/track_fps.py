"""Tracking speed on one core: frames/s of detection + filter per configuration, on simulated trials.

Wall-clock fps depends on how loaded the (shared) machine is; CPU-time fps (process time of
the tracking thread) does not count the time the process waited for a core. Both are
printed, medians over ``--repeats`` runs, with the load average.

    .venv/bin/python bench/track_fps.py DATASET [--trials 3] [--frames 90] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import track_sim  # noqa: E402

from tracker import runner  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--configs", default="thesis,all")
    a = ap.parse_args()
    trials = sorted(p.parent.parent for p in a.dataset.glob("*/truth/truth.json"))[: a.trials]
    print(f"machine: {os.cpu_count()} cores shared with other engineers, load {os.getloadavg()[0]:.2f}")
    for c in a.configs.split(","):
        cfg, reach, init = track_sim.CONFIGS[c]
        wall, cpu, det, filt = [], [], [], []
        for d in trials:
            inp, _ = track_sim.load_trial(d, Path("/tmp/kinlab_bench_track"))
            fr = list(track_sim.frames(d))[: a.frames]
            for r in range(a.repeats):
                res = runner.track(inp, fr, runner.TrackOptions(pf=cfg, init=init, seed=r, reach_gate=reach))
                wall.append(res.fps)
                cpu.append(res.fps_cpu)
                det.append(np.median(res.detect_s) * 1000)
                filt.append(np.median(res.filter_s) * 1000)
        print(
            f"{c:<8} wall {np.median(wall):5.1f} fps   CPU-time {np.median(cpu):5.1f} fps   "
            f"(median detection {np.median(det):.1f} ms, filter {np.median(filt):.1f} ms per frame; "
            f"{len(wall)} runs)  particles {cfg.particles}",
            flush=True,
        )
    print(f"load now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
