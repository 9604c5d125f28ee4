"""Left/right identity of the legs on one simulated trial: per frame, the legs' error against the true
legs and against the true legs with left and right exchanged (a swap shows as the second far below
the first), with the OAE of the run. Benchmark only (reads the virtual lab's ``truth/``).

    .venv/bin/python bench/track_legs.py TRIAL_DIR [--set stance=1 --set recheck_every=5 ...] [--frames N]
        [--per-frame] [--npz out.npz]

``--set KEY=VALUE`` overrides a field of the default ``PFConfig`` (numbers, true/false).
Prints the machine's load and the CPU time of the tracking beside the figures.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import track_sim  # noqa: E402

from capture.jointset import JOINTS  # noqa: E402
from tracker import metrics, runner  # noqa: E402
from tracker import pf as pfm  # noqa: E402

_LEGS = [JOINTS.index(j) for j in ("RK", "LK", "RA", "LA")]
_SWAP = [JOINTS.index(j) for j in ("LK", "RK", "LA", "RA")]


def _parse_sets(sets: list[str]) -> dict:
    types = {f.name: f.type for f in fields(pfm.PFConfig)}
    out: dict = {}
    for s in sets:
        k, v = s.split("=", 1)
        if k not in types:
            raise SystemExit(f"--set {k}: not a PFConfig field")
        t = str(types[k])
        out[k] = v.lower() in ("1", "true", "yes") if t == "bool" else int(v) if t == "int" else float(v)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("trial", type=Path)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--per-frame", action="store_true")
    ap.add_argument("--npz", type=Path, default=None)
    a = ap.parse_args()
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    cfg = replace(pfm.PFConfig(), **_parse_sets(a.set))
    inp, facts = track_sim.load_trial(a.trial, Path("/tmp/kinlab_bench_track"))
    fr = list(track_sim.frames(a.trial))[: a.frames]
    c0 = time.process_time()
    res = runner.track(inp, fr, runner.TrackOptions(pf=cfg, seed=a.seed))
    cpu = time.process_time() - c0
    g = runner.gt_array(inp, res.frames)
    s = metrics.score(res.joints, g)
    e_legs = np.linalg.norm(res.joints[:, _LEGS] - g[:, _LEGS], axis=-1).mean(axis=1)
    e_swap = np.linalg.norm(res.joints[:, _LEGS] - g[:, _SWAP], axis=-1).mean(axis=1)
    swapped = np.isfinite(e_legs) & (e_swap < 0.5 * e_legs) & (e_legs > 0.15)
    inv = res.status == 0
    s_in = metrics.score(res.joints[inv], g[inv]) if inv.any() else None
    if a.per_frame:
        for i in range(len(res.frames)):
            print(f"{i:3d} status {res.status[i]}  legs {e_legs[i] * 100:5.1f}  exchanged {e_swap[i] * 100:5.1f}")
    jae = " ".join(f"{j} {v * 100:.1f}" for j, v in zip(JOINTS, s.jae))
    print(
        f"{a.trial.name} {' '.join(a.set) or 'default'}: OAE {s.oae * 100:.2f} cm"
        f" (in view {s_in.oae * 100 if s_in else float('nan'):.2f}), within 10 cm {s.within_10cm:.2f},"
        f" legs swapped in {int(swapped.sum())} of {len(res.frames)} frames, legs {np.nanmean(e_legs) * 100:.1f} cm;"
        f" re-initialised {int(np.sum(res.status == 3))}; CPU {cpu:.1f} s ({len(fr) / cpu:.1f} frames per CPU s),"
        f" load {os.getloadavg()[0]:.2f}"
    )
    print(f"  JAE: {jae}")
    if a.npz:
        np.savez(a.npz, joints=res.joints, truth=g, states=res.states, status=res.status, points=res.points)


if __name__ == "__main__":
    main()
