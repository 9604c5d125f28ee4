"""Camera-to-World accuracy in the virtual lab: errors vs number of placements and vs MOCAP noise, per solver.

Intrinsics are *estimated* from one simulated intrinsics run (as a user would), then for
each configuration and seed an extrinsics run is rendered, detected and solved; errors are
against labsim's truth (rotation °, translation mm, true markers reprojected px RMS), plus
the leave-one-placement-out marker residual (mm, the figure a user sees without truth).
Medians over seeds. Usage::

    .venv/bin/python bench/calib_accuracy.py [--seeds 3] [--placements 1 2 4 8] [--noise 0.1 0.3 1.0 2.0]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def _errors(fit, cam, world):
    from calibration.world import rotation_angle_deg

    T = world.T_world_camera
    rot = rotation_angle_deg(fit.R @ np.asarray(T.R).T)
    trans = float(np.linalg.norm(fit.t - np.asarray(T.t)))
    Tcw = T.inverse()
    d = []
    for key in world.keys:
        Pw = T.compose(key).apply(world.board.marker_points)
        d.append(np.linalg.norm(cam.project((Pw - fit.t) @ fit.R) - world.optics.project(Tcw.apply(Pw)), axis=1))
    d = np.concatenate(d)
    return rot, trans, float(np.sqrt((d**2).mean()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--placements", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--noise", type=float, nargs="+", default=[0.1, 0.3, 1.0, 2.0])
    ap.add_argument("--noise-placements", type=int, default=4)
    args = ap.parse_args()

    from calibration.board import board_from_dict
    from calibration.extrinsics import calibrate_extrinsics, detect_all
    from calibration.intrinsics import calibrate_intrinsics
    from capture.mocapfile.markers import MarkerData
    from labsim.calibscene import CalibrationWorld

    t0 = time.time()
    wi = CalibrationWorld("intrinsics", seed=1000)
    board = board_from_dict(wi.board.to_dict(), "bench")
    ri = calibrate_intrinsics(((str(f.frame_index), f.rgb) for f in wi.kinect_frames()), board, sequence=True)
    cam = ri.camera
    o = wi.optics
    print(
        f"intrinsics from {ri.n_used} views: RMS {ri.rms_px:.3f} px, fx {100 * (cam.fx / o.fx - 1):+.3f} %, "
        f"fy {100 * (cam.fy / o.fy - 1):+.3f} %, cx {cam.cx - o.cx:+.2f} px, cy {cam.cy - o.cy:+.2f} px"
    )

    rows = {}  # (sweep, value, method) -> list of (rot, trans, px, loo)

    def run(K, seed, noise_list, sweep):
        w0 = CalibrationWorld(
            "extrinsics", seed=seed, placements=K, mocap_noise_mm=noise_list[0], hold_s=0.5, move_s=0.5
        )
        corners, labels, _, first = detect_all(((str(f.frame_index), f.rgb) for f in w0.kinect_frames()), board, cam)
        for nz in noise_list:
            w = CalibrationWorld("extrinsics", seed=seed, placements=K, mocap_noise_mm=nz, hold_s=0.5, move_s=0.5)
            m = w._mocap  # the export as written to the TRC file (same arrays)
            mo = MarkerData(m["xyz"], tuple(m["names"]), w.mocap_rate_hz, source="sim")
            res = calibrate_extrinsics(corners, labels, mo, board, cam, first_image=first)
            for method, rep in res.solvers.items():
                rot, trans, px = _errors(rep.fit, cam, w)
                loo = float(np.median(rep.loo_rms_mm)) if rep.loo_rms_mm else float("nan")
                key = (sweep, K if sweep == "placements" else nz, method)
                rows.setdefault(key, []).append((rot, trans, px, loo))

    for K in args.placements:
        for s in range(args.seeds):
            run(K, 100 + s, [0.3], "placements")
    for s in range(args.seeds):
        run(args.noise_placements, 200 + s, args.noise, "noise")

    def table(sweep, title, unit):
        print(f"\n### {title}\n")
        print(f"| {unit} | solver | rotation ° | translation mm | reprojection px | leave-one-out mm |")
        print("|---|---|---|---|---|---|")
        for (sw, v, m), vals in sorted(rows.items(), key=lambda kv: (kv[0][1], kv[0][2])):
            if sw != sweep:
                continue
            a = np.median(np.asarray(vals), axis=0)
            mx = np.max(np.asarray(vals), axis=0)
            print(
                f"| {v:g} | {m} | {a[0]:.4f} (max {mx[0]:.4f}) | {a[1]:.2f} (max {mx[1]:.2f}) | {a[2]:.3f} | "
                f"{'n/a' if np.isnan(a[3]) else f'{a[3]:.2f}'} |"
            )

    table("placements", f"vs number of placements (MOCAP noise 0.3 mm, medians of {args.seeds} seeds)", "placements")
    table("noise", f"vs MOCAP noise σ ({args.noise_placements} placements, medians of {args.seeds} seeds)", "noise mm")
    load = os.getloadavg()
    print(
        f"\nmachine: {platform.machine()}, {os.cpu_count()} cores, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
        f"wall {time.time() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()
