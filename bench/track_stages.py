"""Where the tracker's time goes: CPU ms per frame of each stage of ``runner.track`` (one thread).

Sessions made by ``kinlab import utd-mhad`` (real 320×240 depth, reference-initialised) and/or
virtual-lab trials (``kinlab sim trial``, 640×480, with their background clip and truth
calibration, as bench/track_sim.py loads them). Stages are timed with ``time.process_time``
around the named functions (``>``: part of the stage above it; each wrapper costs a few µs); the
total is the runner's own CPU time per frame, so ``frames per CPU second`` is comparable with
bench/track_real.py and bench/track_fps.py. Prints the machine's load (CPU time on a shared
machine is inflated by contention too: compare runs made at the same load, alternating).

    .venv/bin/python bench/track_stages.py [--utd /tmp/utd S1_A12_T1,S2_A05_T1] [--sim DATASET --trials 2]
        [--frames 60]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from tracker import cues, initpose, kernels, refine, runner  # noqa: E402
from tracker import detect as dt  # noqa: E402
from tracker import pf as pfm  # noqa: E402

STAGES = (
    (dt, "detect", "detect"),
    (dt, "foreground", "> foreground"),
    (kernels, "m_maps", "> m1 map"),
    (dt, "geodesic_parts", "> geodesic parts"),
    (dt, "tier2", "> tier-2 hands"),
    (cues, "cloud_points", "cloud points"),
    (initpose, "from_truth", "init"),
    (pfm.ParticleFilter, "step", "filter step"),
    (pfm.ParticleFilter, "_weigh", "> weighting"),
    (refine, "refine", "> refinement"),
    (pfm.ParticleFilter, "limb_hypotheses", "limb hypotheses"),
    (pfm.ParticleFilter, "recheck", "re-check"),
)


def _instrument(acc: dict) -> None:
    for obj, name, label in STAGES:
        f = getattr(obj, name)

        def g(*a, _f=f, _label=label, **k):
            c = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                acc[_label] += time.process_time() - c

        setattr(obj, name, g)


def _run(label: str, work, frames: int, acc: dict) -> None:
    acc.clear()
    nf, cpu = 0, 0.0
    for k, (inp, fr) in enumerate(work):
        if k == 0:  # compile / load the kernels outside the figures
            runner.track(inp, fr[:4], runner.TrackOptions(seed=0))
            acc.clear()
        r = runner.track(inp, fr[:frames], runner.TrackOptions(seed=0))
        nf += len(r.frames)
        cpu += float(np.sum(r.cpu_s))
    print(f"{label}: {nf} frames, {nf / cpu:.1f} frames per CPU second ({cpu / nf * 1e3:.2f} ms/frame)")
    for _, _, lab in STAGES:
        print(f"    {lab:<20s} {acc[lab] / nf * 1e3:6.2f} ms/frame")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--utd", nargs=2, metavar=("ROOT", "SESSIONS"), help="imported UTD-MHAD folder, names a,b,...")
    ap.add_argument("--sim", type=Path, help="folder of virtual-lab trials")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--frames", type=int, default=60)
    a = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from threadpoolctl import threadpool_limits

    print(f"# bench/track_stages.py: {os.cpu_count()} cores (shared), load {os.getloadavg()[0]:.1f}")
    jobs = []
    if a.utd:
        from capture.session import SessionReader
        from tracker import inputs

        work = []
        for name in a.utd[1].split(","):
            s = Path(a.utd[0]) / name
            inp = inputs.load(s, None, None, need_gt=True, subject_from="reference")
            with SessionReader(s) as r:
                work.append((inp, list(r.iter_frames("depth"))))
        jobs.append(("UTD-MHAD 320x240", work))
    if a.sim:
        import track_sim

        work = []
        for d in sorted(p.parent.parent for p in a.sim.glob("*/truth/truth.json"))[: a.trials]:
            inp, _ = track_sim.load_trial(d, Path("/tmp/kinlab_bench_track"))
            work.append((inp, list(track_sim.frames(d))))
        jobs.append(("virtual lab 640x480", work))
    if not jobs:
        print("nothing to do: give --utd and/or --sim", file=sys.stderr)
        return 2
    acc: dict = defaultdict(float)
    _instrument(acc)
    with threadpool_limits(1):
        for label, work in jobs:
            _run(label, work, a.frames, acc)
    print(f"# load now {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
