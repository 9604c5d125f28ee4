"""Benchmark: how fast labsim simulates a trial (Kinect frames + MOCAP), and where the time goes.

Usage: .venv/bin/python bench/sim_speed.py [--seconds 60] [--motion M02] [--repeats 1]
Prints wall time per stage, per-frame medians and the ratio to real time, plus `uptime`.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from labsim import kinect, raycast  # noqa: E402
from labsim.world import TrialWorld  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--motion", default="M02")
    ap.add_argument("--subject", default="S1")
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args()
    print(
        f"machine: {os.cpu_count()} cores; load: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}"
    )
    # warm-up (numba compile, cached on disk)
    w = TrialWorld(a.subject, a.motion, seed=99, seconds=0.2)
    for _ in w.kinect_frames():
        pass
    w.trigger(w.rig.exposure_ns(0))
    w.write_mocap(Path(tempfile.mkdtemp()) / "w.trc")
    totals = []
    cpu = []
    for r in range(a.repeats):
        w = TrialWorld(a.subject, a.motion, seed=r, seconds=a.seconds)
        st = {"render": [], "depth_model": [], "colour": [], "other": []}
        rig = w.rig
        rig.static_buffers()
        t_all = time.perf_counter()
        c_all = time.process_time()
        for n in range(w.n_frames):
            t0 = time.perf_counter()
            tm = float(w._motion_time(rig.exposure_ns(n)))
            prims = w.body_prims_camera(tm)
            zs, ms, ns = rig.static_buffers()
            z, mat, nrm = zs.copy(), ms.copy(), ns.copy()
            t1 = time.perf_counter()
            raycast.render(rig.rays, rig.optics, prims, z, mat, nrm)
            t2 = time.perf_counter()
            rng = np.random.default_rng((1, n))
            kinect.depth_artifacts(z, mat, nrm, rig.rays, rig.ir, rig.model, rng)
            t3 = time.perf_counter()
            rig.colour.frame(z, mat, nrm, z < zs, rng, 1 / 30)
            t4 = time.perf_counter()
            st["other"].append(t1 - t0)
            st["render"].append(t2 - t1)
            st["depth_model"].append(t3 - t2)
            st["colour"].append(t4 - t3)
        t_k = time.perf_counter() - t_all
        c_k = time.process_time() - c_all
        # the real path once more for the frame iterator overhead check (short)
        w.trigger(w.rig.exposure_ns(0) + 20_000_000)
        t0 = time.perf_counter()
        c0 = time.process_time()
        d = Path(tempfile.mkdtemp())
        w.write_mocap(d / "m.trc")
        t_m = time.perf_counter() - t0
        t0 = time.perf_counter()
        w.write_mocap(d / "m.c3d")
        w.write_truth(d / "truth")
        t_w = time.perf_counter() - t0
        n_mocap = len(w.mocap_frames())
        c_m = time.process_time() - c0
        total = t_k + t_m + t_w
        totals.append(total)
        print(f"run {r}: {w.n_frames} Kinect frames, {n_mocap} MOCAP frames, trial {w.duration_s:.1f} s")
        for k, v in st.items():
            print(f"  kinect {k:12s} median {1000 * np.median(v):6.2f} ms/frame, total {sum(v):6.1f} s")
        print(f"  kinect all      {t_k:6.1f} s ({1000 * t_k / w.n_frames:.1f} ms/frame)")
        print(f"  mocap (pose, occlusion, noise, TRC) {t_m:6.1f} s; C3D + truth {t_w:5.1f} s")
        print(
            f"  total {total:6.1f} s wall = {total / w.duration_s:.2f} x real time; "
            f"CPU time of this process {c_k + c_m:6.1f} s = {(c_k + c_m) / w.duration_s:.2f} x real time"
        )
        cpu.append((c_k + c_m) / w.duration_s)
    print(
        f"median total {np.median(totals):.1f} s for {a.seconds:.0f} s of trial = {np.median(totals) / a.seconds:.2f} x real time "
        f"(wall); CPU {np.median(cpu):.2f} x real time; load after: "
        f"{subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}"
    )


if __name__ == "__main__":
    main()
