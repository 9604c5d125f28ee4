"""Post-processing against the virtual lab's hidden truth (issue 5 done-when), several seeds.

Part A — whole pipeline: ``kinlab sim trial`` (the real recorder through the virtual-lab
adapter), an *ideal* calibration.yaml built from truth/truth.json (so that calibration error does
not mix in; pass --calibration for a real one), ``kinlab postproc``; then against truth/:
  * MOCAP clock offset error (host time of MOCAP frames vs their true exposure) for the
    first-frame method, the lower envelope and the sync-box-anchored fit, and drift error;
  * alignment error at the Kinect frames: the MOCAP time the ground truth was interpolated at
    vs the MOCAP time at the frame's true exposure — before and after the refinement (this is
    what the refinement corrects: the link latency and the Kinect stamps' own latency);
  * joints at Kinect times vs the true joints where postproc flags them measured (RMS, mm).
Part B — cleaning under heavy faults: TrialWorld with high phantom / swap / flicker rates,
``postproc.clean`` on the exported file; phantoms removed, real samples rejected, swaps
repaired, marker error after cleaning vs the true markers.

    .venv/bin/python bench/postproc_virtual.py [--seeds 0 1 2] [--seconds 12] [--motion M02]
    .venv/bin/python bench/postproc_virtual.py --seeds 10 11 12 13 14 --seconds 8 --motions M02 M04 M14 M16   # Part A only
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
KINLAB = [sys.executable, "-m", "kinlab"]


def ideal_calibration(truth_json: Path, out: Path) -> None:
    import yaml

    t = json.loads(truth_json.read_text())
    i = t["intrinsics"]
    M = np.array(t["T_world_camera_mm"])
    doc = {
        "camera_info": {
            "image_width": i["width"],
            "image_height": i["height"],
            "camera_matrix": {"data": [i["fx"], 0, i["cx"], 0, i["fy"], i["cy"], 0, 0, 1]},
            "distortion_model": "plumb_bob",
            "distortion_coefficients": {"data": i["dist_k1_k2_p1_p2_k3"]},
        },
        "T_world_camera": {"matrix": M.tolist()},
    }
    out.write_text(yaml.safe_dump(doc))


def part_a(seed: int, motion: str, seconds: float, work: Path, calibration: Path | None) -> dict:
    from capture.sessionreader import SessionReader
    from postproc.clock import ClockFit

    sess = work / f"S1_{motion}_s{seed}"
    t = time.perf_counter()
    subprocess.run(
        KINLAB
        + [
            "sim",
            "trial",
            str(sess),
            "--motion",
            motion,
            "--seed",
            str(seed),
            "--seconds",
            str(seconds),
            "--mocap-format",
            "c3d" if seed % 2 else "trc",
        ],
        check=True,
        capture_output=True,
        cwd=REPO,
    )
    t_sim = time.perf_counter() - t
    cal = calibration or (work / f"ideal_{seed}.yaml")
    if calibration is None:
        ideal_calibration(sess / "truth" / "truth.json", cal)
    t = time.perf_counter()
    r = subprocess.run(
        KINLAB + ["postproc", str(sess), "--calibration", str(cal), "--json"], capture_output=True, text=True, cwd=REPO
    )
    t_pp = time.perf_counter() - t
    if r.returncode:
        raise SystemExit(f"postproc failed on {sess}: {r.stderr}")
    rep = json.loads(r.stdout)
    truth = json.loads((sess / "truth" / "truth.json").read_text())
    mt = np.load(sess / "truth" / "mocap_truth.npz")
    kt = np.load(sess / "truth" / "kinect_joints.npz")
    frames, expo = mt["mocap_frame"].astype(np.float64), mt["exposure_host_ns"].astype(np.float64)
    out: dict = {
        "seed": seed,
        "motion": motion,
        "sim_s": round(t_sim, 1),
        "postproc_s": round(t_pp, 2),
        "postproc_internal_s": rep["timings"]["total_s"],
        "base": rep["clock"]["base"],
    }
    for key, name in (("first_frame", "first_frame"), ("lower_envelope", "envelope"), ("box_anchored", "box")):
        d = rep["clock"][key]
        if d is None:
            continue
        f = ClockFit.from_dict({**d, "refinement_ns": 0.0})
        out[f"offset_err_ms_{name}"] = float(np.mean(f.host_ns(frames) - expo) / 1e6)
        if name != "first_frame":
            out[f"drift_err_ppm_{name}"] = float(f.drift_ppm - truth["mocap_clock"]["drift_ppm"])
    final = ClockFit.from_dict(rep["clock"]["final"])
    unref = ClockFit.from_dict({**rep["clock"]["final"], "refinement_ns": 0.0})
    # alignment at the Kinect frames: MOCAP frame used vs MOCAP frame at the true exposure
    with SessionReader(sess) as rr:
        st = {s.frame_index: s.stamp_ns for s in rr.frame_stamps("depth")}
    fi = kt["frame_index"]
    trial = kt["in_trial"]
    stamps = np.array([st.get(int(f), np.nan) for f in fi], dtype=np.float64)
    ok = trial & np.isfinite(stamps) & (kt["exposure_host_ns"] > expo[0]) & (kt["exposure_host_ns"] < expo[-1])
    true_frame = np.interp(kt["exposure_host_ns"][ok].astype(np.float64), expo, frames)
    rate = rep["mocap"]["rate_hz"]
    out["align_err_ms_unrefined"] = float(np.mean(unref.mocap_frame(stamps[ok]) - true_frame) / rate * 1e3)
    out["align_err_ms_refined"] = float(np.mean(final.mocap_frame(stamps[ok]) - true_frame) / rate * 1e3)
    ffit = ClockFit.from_dict({**rep["clock"]["first_frame"], "refinement_ns": 0.0})
    out["align_err_ms_first_frame"] = float(np.mean(ffit.mocap_frame(stamps[ok]) - true_frame) / rate * 1e3)
    ref = rep["refinement"]
    out["refinement_ms"] = ref["offset_ms"] if ref else None
    out["refinement_sigma_ms"] = ref["sigma_ms"] if ref else None
    out["refinement_applied"] = bool(ref and ref["applied"])
    # what the refinement would have left had it been applied (the truth's refinement is the unrefined error)
    out["refinement_err_ms"] = (out["align_err_ms_unrefined"] - ref["offset_ms"]) if ref else None
    for k in ("sigma_boot_ms", "halves_ms", "depth_only_ms"):
        if ref and k in ref:
            out[f"refinement_{k}"] = ref[k]
    out["warnings"] = [w for w in rep.get("warnings", []) if "refinement" in w]
    out["kinect_stamp_minus_exposure_ms"] = float(np.mean(stamps[ok] - kt["exposure_host_ns"][ok]) / 1e6)
    # joints
    from kinlab.truth_eval import joint_errors

    e, _frames, n_all = joint_errors(sess)
    n_meas = int(np.isfinite(e).sum())
    out["joint_rms_mm"] = float(np.sqrt(np.mean(e**2)))
    out["joint_p99_mm"] = float(np.percentile(e, 99))
    out["joint_measured_frac"] = n_meas / max(n_all, 1)
    inj = truth.get("mocap_injections", [])
    out["injected"] = {k: sum(1 for i in inj if i["kind"] == k) for k in ("phantom", "swap", "flicker")}
    out["cleaning"] = {k: rep["cleaning"][k] for k in ("phantom_columns", "swaps_repaired", "rejected_percent")}
    shutil.rmtree(sess, ignore_errors=True)
    return out


def part_b(seed: int, motion: str, seconds: float) -> dict:
    from labsim.mocapsys import MocapNoiseModel
    from labsim.world import TrialWorld
    from postproc.clean import clean
    from postproc.markerset import THESIS26
    from postproc.mocapfile import read_mocap

    model = MocapNoiseModel(phantom_rate_hz=2.0, swap_rate_per_min=20.0, flicker_rate_hz=0.3)
    w = TrialWorld("S1", motion, seed=seed, seconds=seconds, mocap_model=model)
    w.trigger(int(w.t0_motion_ns - 0.2e9))
    tmp = Path(tempfile.mkdtemp())
    try:
        f = w.write_mocap(tmp / "mocap.trc")
        w.write_truth(tmp / "truth")
        truth = json.loads((tmp / "truth" / "truth.json").read_text())
        mt = np.load(tmp / "truth" / "mocap_truth.npz")
        d = read_mocap(f)
        t = time.perf_counter()
        cr = clean(d, THESIS26)
        dt = time.perf_counter() - t
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    inj = truth["mocap_injections"]
    ph = [i["column"] for i in inj if i["kind"] == "phantom"]
    sw = [i for i in inj if i["kind"] == "swap"]
    names = list(cr.data.labels)
    true_m = mt["markers_mm"]
    vis = mt["visible"]
    measured = np.isfinite(d.subset(names).positions).all(axis=2)
    real = measured & vis
    # a swap is repaired when a found swap covers its frames (where both markers were seen)
    found = [(s[0], s[1], s[2], s[3]) for s in cr.swaps]
    rep_ok = 0
    sw_seen = 0
    for s in sw:
        a, b = names.index(s["a"]), names.index(s["b"])
        i0, i1 = s["frames"]
        both = measured[i0:i1, a] & measured[i0:i1, b]
        if not both.any():
            continue
        sw_seen += 1
        if any({x[0], x[1]} == {s["a"], s["b"]} and x[2] <= i0 + 3 and x[3] >= i1 - 3 for x in found):
            rep_ok += 1
    after = cr.data.positions
    mask = np.isin(cr.status, [1, 6])
    err = np.linalg.norm(after - true_m, axis=2)[mask]
    return {
        "seed": seed,
        "phantoms_injected": len(ph),
        "phantoms_removed": sum(1 for p in ph if p in cr.phantom_columns),
        "real_samples": int(real.sum()),
        "real_rejected": int((cr.rejected & real).sum()),
        "real_rejected_pct": 100.0 * float((cr.rejected & real).sum()) / max(int(real.sum()), 1),
        "swaps_injected_seen": sw_seen,
        "swaps_repaired": rep_ok,
        "swaps_found": len(found),
        "marker_err_rms_mm": float(np.sqrt(np.mean(err**2))),
        "marker_err_max_mm": float(err.max()),
        "clean_s": round(dt, 2),
    }


def table(rows: list[dict]) -> None:
    """Per seed: clock errors by method (MOCAP frames vs true exposure), alignment at the Kinect frames
    before / after the refinement and by the first-frame method alone, the refinement ± σ and whether applied."""
    print(
        f"{'motion':6s} {'seed':>4s} | {'clock err ms: ff':>16s} {'envelope':>8s} {'box':>7s} | "
        f"{'align ms: ff':>12s} {'unrefined':>9s} | {'refinement err ± σ (ms)':>24s} {'applied':>7s} "
        f"{'final':>7s} | joints mm"
    )
    for r in rows:

        def f(k: str, w: int = 7) -> str:
            return f"{r[k]:+{w}.3f}" if r.get(k) is not None else " " * (w - 1) + "-"

        re_ = r.get("refinement_err_ms")
        sig = r.get("refinement_sigma_ms")
        rs = f"{re_:+7.3f} ± {sig:6.3f}" if re_ is not None else "-"
        z = f" ({abs(re_) / sig:4.1f}σ)" if re_ is not None and sig and np.isfinite(sig) and sig > 0 else ""
        print(
            f"{r['motion']:6s} {r['seed']:4d} | {f('offset_err_ms_first_frame', 16)} {f('offset_err_ms_envelope', 8)} "
            f"{f('offset_err_ms_box')} | {f('align_err_ms_first_frame', 12)} {f('align_err_ms_unrefined', 9)} | "
            f"{rs + z:>24s} {'yes' if r['refinement_applied'] else 'NO':>7s} {f('align_err_ms_refined')} | "
            f"{r['joint_rms_mm']:.2f}"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--motion", default="M02")
    ap.add_argument("--motions", nargs="+", default=None, help="several motions (Part A only; overrides --motion)")
    ap.add_argument("--calibration", type=Path, default=None)
    ap.add_argument("--skip-a", action="store_true")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared)")
    work = Path(tempfile.mkdtemp(prefix="kinlab_vl_"))
    try:
        if not a.skip_a:
            print(
                "\nPart A: whole pipeline on `kinlab sim trial` (ideal calibration from truth)"
                if a.calibration is None
                else f"\nPart A: whole pipeline, calibration {a.calibration}"
            )
            rows = []
            for m in a.motions or [a.motion]:
                for s in a.seeds:
                    rows.append(part_a(s, m, a.seconds, work, a.calibration))
                    print(json.dumps(rows[-1]), flush=True)
            keys = [k for k in rows[0] if k.startswith(("offset_err", "drift_err", "align_err", "joint_rms"))]
            print(
                "summary (max |value| over seeds):", {k: round(max(abs(r[k]) for r in rows if k in r), 4) for k in keys}
            )
            print(
                "\nclock offset error = host time of MOCAP frames minus their true exposure (mean); align = MOCAP time "
                "used at each Kinect frame minus the MOCAP time at its true exposure (mean, ms); refinement err = "
                "what the refinement leaves of the unrefined alignment error, applied or not"
            )
            table(rows)
            ap_ = [r for r in rows if r["refinement_applied"]]
            print(
                f"applied {len(ap_)}/{len(rows)}; max |final align| applied "
                f"{max((abs(r['align_err_ms_refined']) for r in ap_), default=float('nan')):.3f} ms; "
                f"max |err|/σ applied {max((abs(r['refinement_err_ms']) / r['refinement_sigma_ms'] for r in ap_), default=float('nan')):.2f}; "
                f"load {os.getloadavg()[0]:.2f}"
            )
        if a.motions:
            return
        print("\nPart B: cleaning under heavy faults (phantoms 2/s, swaps 20/min, flickers 0.3/s per marker)")
        rows = [part_b(s, a.motion, a.seconds) for s in a.seeds]
        for r in rows:
            print(json.dumps(r))
        tot = {
            k: sum(r[k] for r in rows)
            for k in (
                "phantoms_injected",
                "phantoms_removed",
                "real_samples",
                "real_rejected",
                "swaps_injected_seen",
                "swaps_repaired",
            )
        }
        print("summary:", tot, f"real rejected {100 * tot['real_rejected'] / max(tot['real_samples'], 1):.3f} %")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
