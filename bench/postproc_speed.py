"""Post-processing speed on a 90 s trial (200 Hz MOCAP = 18000 frames, 2700 Kinect depth frames).

Target (issue 5, again issue 15 item 5): ``kinlab postproc`` in < 10 s (median of 3) on this machine. The trial
is the virtual lab's when given (``--session DIR`` with capture.mcap, mocap.*, calibration.yaml), else a synthetic
one from tests/postproc/postproc_synth.py (spheres in front of a wall; generation not timed).
Prints the capture's layout (depth in chunks of its own, as the recorder writes since issue 15: the scan then
reads only the small topics and the kept depth frames), the median wall and CPU time (every thread, user +
system) of ``--runs`` runs, the load before, after each run and after, and the per-stage wall split of the last. On a shared machine the wall time measures the load:
compare CPU times, and wall times only at a low load.

    .venv/bin/python bench/postproc_speed.py [--runs 3] [--session DIR] [--calibration calibration.yaml]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--session", type=Path, default=None)
    ap.add_argument("--duration", type=float, default=90.0)
    ap.add_argument(
        "--calibration", type=Path, default=None, help="calibration.yaml (default: SESSION/calibration.yaml)"
    )
    a = ap.parse_args()
    from postproc.groundtruth import Options, run

    tmp = Path(tempfile.mkdtemp(prefix="kinlab_speed_"))
    try:
        if a.session is None:
            sys.path.insert(0, str(REPO / "tests" / "postproc"))
            from postproc_synth import make_session

            sess = tmp / "S1_M01_T1"
            t = time.perf_counter()
            make_session(sess, np.random.default_rng(0), duration_s=a.duration, mocap_extra_s=1.0)
            print(f"synthetic {a.duration:g} s trial generated in {time.perf_counter() - t:.1f} s (not timed)")
            calib = sess / "calibration.yaml"
        else:
            sess = a.session
            calib = a.calibration or sess / "calibration.yaml"
        from capture import topics
        from capture.sessionreader import SessionReader

        with SessionReader(sess) as r:  # the layout decides what the scan reads (docs/postproc.md, speed)
            ct = r.chunk_topics() or []
        own = bool(ct) and not any(topics.DEPTH in t and len(t) > 1 for t in ct)
        print(
            f"capture.mcap: {len(ct)} chunks, depth in chunks of its own: {'yes' if own else 'no'} "
            "(older recordings: no; bench/capture_relayout.py rewrites one as the recorder writes today)"
        )
        times, cpus, loads = [], [], [os.getloadavg()[0]]
        rep = {}
        user = system = 0.0
        for _i in range(a.runs):
            t, c, o = time.perf_counter(), time.process_time(), os.times()
            rep = run(sess, Options(calibration=calib, force=True, progress=False))
            times.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)  # every thread of the process: what the stage costs, whatever the load
            e = os.times()
            user, system = user + e.user - o.user, system + e.system - o.system
            loads.append(os.getloadavg()[0])
        print(
            f"machine: {os.cpu_count()} cores, load {loads[0]:.2f} before, {loads[-1]:.2f} after "
            f"(after each run: {', '.join(f'{x:.1f}' for x in loads[1:])}; uptime load, shared)"
        )
        print(
            f"MOCAP {rep['mocap']['frames']} frames @ {rep['mocap']['rate_hz']:g} Hz, Kinect {rep['kinect']['frames']} frames"
        )
        print(
            f"kinlab postproc: median {statistics.median(times):.2f} s over {a.runs} runs "
            f"(all: {', '.join(f'{x:.2f}' for x in times)}); target < 10 s"
        )
        print(
            f"CPU time (all threads): median {statistics.median(cpus):.2f} s (all: {', '.join(f'{x:.2f}' for x in cpus)}); "
            f"user {user / a.runs:.2f} s + system {system / a.runs:.2f} s a run"
        )
        print("stages (last run, wall):", rep["timings"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
