"""Issue 15 benchmarks: the Kinect stamp latency from calibration runs, and trials aligned with it.

    .venv/bin/python bench/latency_lab.py LAB          # simulate once (slow: calibration runs + 12 trials)
    .venv/bin/python bench/latency.py LAB [--part a|b|both] [--trials NAME ...] [--json out.json]

(a) For each calibration seed of bench/latency_lab.py (its own Kinect serial and host): ``kinlab calibrate
    intrinsics`` + ``extrinsics`` on the simulated run, and ``kinlab calibrate latency`` on its sync gesture
    when one was simulated; the latency ± σ against the truth = the median over the run's Kinect frames of
    (lower-envelope stamp − true exposure) — what the latency means (calibration/latency.py).
(b) The trials of the lab (all on calibration seed 200's device and host): ``kinlab postproc`` with the
    *estimated* calibration.yaml of seed 200; against truth/: the alignment error at the Kinect frames (the
    MOCAP frame the ground truth used, groundtruth.mcap ``JointSet.mocap_frame``, minus the MOCAP frame at
    the frame's true exposure; mean and max |.| in ms), joint error where postproc flags a joint measured
    (RMS, mm), the share of joint samples present, and why the rest are missing (quality.json
    ``joint_availability``), with the long-gap fill off (before item 4) and on (after).
Prints the machine's load. Nothing here is a test: no thresholds are asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
KINLAB = [sys.executable, "-m", "kinlab"]

from bench.latency_lab import lab_plan, trial_name  # noqa: E402


def _run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(KINLAB + [str(a) for a in args], capture_output=True, text=True, cwd=REPO)


def true_latency_ms(session: Path, exposure_ns: np.ndarray, frame_index_to_row) -> float:
    """Median over the session's depth frames of (lower-envelope stamp − true exposure), ms."""
    from capture.clockmap import fit_device_clock
    from capture.session import SessionReader

    with SessionReader(session) as r:
        st = [s for s in r.frame_stamps() if s.stream.endswith("depth")]
    fit = fit_device_clock([s.device_timestamp_us for s in st], [s.host_receive_ns for s in st])
    tr = [s for s in st if s.stream == "depth"]
    stamps = fit.stamp_ns([s.device_timestamp_us for s in tr]).astype(np.float64)
    expo = np.array([exposure_ns[frame_index_to_row(s.frame_index)] for s in tr], np.float64)
    return float(np.median(stamps - expo) / 1e6)


def calibrate(cdir: Path) -> Path:
    """intrinsics.yaml + calibration.yaml of a simulated calibration run (kept when present); SystemExit with
    the calibration's message when it fails."""
    cal = cdir / "calibration.yaml"
    if cal.exists():
        return cal
    r = _run(
        ["calibrate", "intrinsics", cdir / "intrinsics", "--board", cdir / "board.yaml", "-o", cdir / "intrinsics.yaml"]
    )
    if r.returncode:
        raise SystemExit(f"intrinsics failed on {cdir}: {r.stderr[-800:]}")
    r = _run(
        [
            "calibrate",
            "extrinsics",
            cdir / "extrinsics",
            "--board",
            cdir / "board.yaml",
            "--intrinsics",
            cdir / "intrinsics.yaml",
            "-o",
            cal,
        ]
    )
    if r.returncode:
        raise SystemExit(f"extrinsics failed on {cdir}: {r.stderr[-800:]}")
    return cal


def part_a(lab: Path) -> list[dict]:
    import yaml

    rows = []
    for s in lab_plan(lab)[0]:
        cdir = lab / f"calib_seed{s}"
        t = time.perf_counter()
        if not (cdir / "extrinsics" / "capture.mcap").exists():
            continue
        try:
            cal = calibrate(cdir)
        except SystemExit as exc:
            rows.append({"seed": s, "calibration_failed": str(exc).strip().splitlines()[-1][:300]})
            print(json.dumps(rows[-1]), flush=True)
            continue
        lat = yaml.safe_load(cal.read_text()).get("kinect_latency") or {}
        tr = json.loads((cdir / "extrinsics" / "truth" / "calibration_truth.json").read_text())
        truth = true_latency_ms(cdir / "extrinsics", np.array(tr["kinect_exposure_host_ns"], float), lambda i: i)
        row = {
            "seed": s,
            "device": tr["device_serial"],
            "host": tr["host"],
            "truth_ms": round(truth, 3),
            "latency_min_ms": tr["kinect_clock"]["latency_min_ns"] / 1e6,
            "board_ms": lat.get("value_ms"),
            "board_sigma_ms": lat.get("sigma_ms"),
            "board_frames": lat.get("n_frames"),
            "board_reason": lat.get("reason"),
            "board_err_ms": None if lat.get("value_ms") is None else round(lat["value_ms"] - truth, 3),
            "calib_s": round(time.perf_counter() - t, 1),
        }
        g = lab / f"gesture_seed{s}"
        if (g / "capture.mcap").exists():
            out = g / "latency.yaml"
            if not out.exists():
                r = _run(["calibrate", "latency", g, "--calibration", cal, "--board", g / "board.yaml", "-o", out])
                if r.returncode:
                    row["gesture_error"] = r.stderr.strip().splitlines()[-1][:200]
            if out.exists():
                gl = yaml.safe_load(out.read_text())["kinect_latency"]
                gt = json.loads((g / "truth" / "calibration_truth.json").read_text())
                gtruth = true_latency_ms(g, np.array(gt["kinect_exposure_host_ns"], float), lambda i: i)
                row.update(
                    {
                        "gesture_ms": gl["value_ms"],
                        "gesture_sigma_ms": gl["sigma_ms"],
                        "gesture_truth_ms": round(gtruth, 3),
                        "gesture_err_ms": round(gl["value_ms"] - gtruth, 3),
                    }
                )
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def _gt_alignment(sess: Path) -> tuple[float, float, int]:
    """(mean, max |.|) of (MOCAP frame used − MOCAP frame at the true exposure) in ms over the trial frames."""
    from capture import sessionfiles, topics
    from capture.session import SessionReader

    mt = np.load(sess / "truth" / "mocap_truth.npz")
    kt = np.load(sess / "truth" / "kinect_joints.npz")
    frames, expo = mt["mocap_frame"].astype(np.float64), mt["exposure_host_ns"].astype(np.float64)
    rate = 1e9 / float(np.median(np.diff(expo)))
    row = {int(f): i for i, f in enumerate(kt["frame_index"])}
    used, true = [], []
    with SessionReader(sess, sessionfiles.GROUNDTRUTH) as r:
        for m in r.iter_messages([topics.GT_JOINTS]):
            i = row.get(int(m.msg.kinect_frame))
            if i is None or not kt["in_trial"][i]:
                continue
            e = float(kt["exposure_host_ns"][i])
            if not (expo[0] < e < expo[-1]) or not np.isfinite(m.msg.mocap_frame):
                continue
            used.append(float(m.msg.mocap_frame))
            true.append(float(np.interp(e, expo, frames)))
    d = (np.array(used) - np.array(true)) / rate * 1e3
    return float(np.mean(d)), float(np.max(np.abs(d))), int(d.size)


def part_b(lab: Path, names: list[str] | None, fill_modes: list[str]) -> list[dict]:
    from kinlab.truth_eval import joint_errors

    calib_seeds, trials = lab_plan(lab)
    cal = calibrate(lab / f"calib_seed{calib_seeds[0]}")
    rows = []
    for subj, mot, sec, seed in trials:
        name = trial_name(subj, mot, sec, seed)
        if names and name not in names:
            continue
        sess = lab / name
        if not (sess / "capture.mcap").exists():
            print(f"{name}: not simulated, skipped", flush=True)
            continue
        for mode in fill_modes:
            if mode == "off" and sec < 20 and "on" in fill_modes:
                continue  # the long fill is for trials >= 20 s (postproc/longfill.py): before == after
            args = ["postproc", sess, "--calibration", cal, "--force", "--json"]
            if mode == "off":
                args.append("--no-long-fill")
            import resource

            t, c0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
            r = _run(args)
            dt = time.perf_counter() - t
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
            if r.returncode:
                print(f"{name}: postproc failed: {r.stderr[-600:]}", flush=True)
                continue
            rep = json.loads(r.stdout)
            mean_ms, max_ms, n = _gt_alignment(sess)
            e, _f, n_all = joint_errors(sess)
            lat = rep.get("latency") or {}
            ja = rep.get("joint_availability") or {}
            row = {
                "trial": name,
                "long_fill": mode,
                "postproc_s": round(dt, 1),
                "postproc_cpu_s": round(cpu, 1),
                "load": round(os.getloadavg()[0], 1),
                "align_mean_ms": round(mean_ms, 3),
                "align_max_abs_ms": round(max_ms, 3),
                "frames": n,
                "joint_rms_mm": round(float(np.sqrt(np.nanmean(e**2))), 3),
                "joint_p99_mm": round(float(np.nanpercentile(e, 99)), 2),
                "joint_measured_pct": round(100.0 * int(np.isfinite(e).sum()) / max(n_all, 1), 2),
                "joint_present_pct": ja.get("present_percent"),
                "missing_why": ja.get("missing_by_reason"),
                "latency_applied_ms": lat.get("applied_ms"),
                "latency_source": lat.get("source"),
                "verdict": lat.get("verdict"),
                "trial_check": lat.get("trial"),
                "long_fill_truth": _fill_truth(sess, rep) if mode == "on" else None,
                "warnings": [w[:160] for w in rep.get("warnings", [])],
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def _fill_truth(sess: Path, rep: dict) -> dict | None:
    """Error (mm) of the long-gap fills against the true markers: RMS and p95 over the filled samples."""
    from capture import sessionfiles, topics
    from capture.session import SessionReader

    mt = np.load(sess / "truth" / "mocap_truth.npz")
    names = [str(n) for n in mt["exported_names"]]
    true = mt["markers_mm"]
    marker_names = list(json.loads((sess / "truth" / "truth.json").read_text())["markerset"]["markers"])
    code = 7  # Status.PCA
    err = []
    with SessionReader(sess, sessionfiles.GROUNDTRUTH) as r:
        for _i, m in enumerate(r.iter_messages([topics.GT_MARKERS])):
            st = np.asarray(m.msg.status)
            sel = np.nonzero(st == code)[0]
            for k in sel:
                nm = m.msg.names[k]
                if nm not in marker_names:
                    continue
                j = marker_names.index(nm)
                p = np.array([m.msg.x[k], m.msg.y[k], m.msg.z[k]]) * 1000.0
                fi = int(m.msg.mocap_frame) - int(mt["mocap_frame"][0])
                if 0 <= fi < true.shape[0]:
                    err.append(float(np.linalg.norm(p - true[fi, j])))
    del names
    if not err:
        return None
    e = np.array(err)
    return {
        "samples": int(e.size),
        "rms_mm": round(float(np.sqrt(np.mean(e**2))), 2),
        "p95_mm": round(float(np.percentile(e, 95)), 2),
    }


def joint_errors_by_flag(sess: Path) -> dict:
    """RMS / p95 (mm) of the joints in groundtruth.mcap against the true joints, per flag (0 measured, 1 spans
    a filled gap), and the share of each flag."""
    from capture import sessionfiles, topics
    from capture.session import SessionReader

    kt = np.load(sess / "truth" / "kinect_joints.npz")
    true = {int(f): j for f, j in zip(kt["frame_index"], kt["joints_camera_mm"])}
    err: dict[int, list] = {0: [], 1: []}
    n = 0
    with SessionReader(sess, sessionfiles.GROUNDTRUTH) as r:
        for m in r.iter_messages([topics.GT_JOINTS]):
            tj = true.get(int(m.msg.kinect_frame))
            if tj is None:
                continue
            est = np.stack([m.msg.x, m.msg.y, m.msg.z], axis=-1) * 1000.0
            fl = np.asarray(m.msg.flags)
            n += fl.size
            for f in (0, 1):
                ok = (fl == f) & np.isfinite(est).all(1) & np.isfinite(tj).all(1)
                err[f].extend(np.linalg.norm(est[ok] - tj[ok], axis=1).tolist())
    out = {}
    for f, e in err.items():
        e = np.array(e)
        out[f"flag{f}"] = {
            "share_pct": round(100.0 * e.size / max(n, 1), 2),
            "rms_mm": round(float(np.sqrt(np.mean(e**2))), 2) if e.size else None,
            "p95_mm": round(float(np.percentile(e, 95)), 2) if e.size else None,
        }
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lab", type=Path)
    ap.add_argument(
        "--part",
        choices=["a", "b", "both", "flags"],
        default="both",
        help="flags: joint error per flag of the groundtruth.mcap already written (no postproc run)",
    )
    ap.add_argument("--trials", nargs="*", default=None)
    ap.add_argument("--fill", nargs="+", default=["off", "on"], choices=["off", "on"])
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores (shared), load {os.getloadavg()}", flush=True)
    out: dict = {}
    if a.part == "flags":
        for subj, mot, sec, seed in lab_plan(a.lab)[1]:
            name = trial_name(subj, mot, sec, seed)
            if (a.trials and name not in a.trials) or not (a.lab / name / "groundtruth.mcap").exists():
                continue
            out[name] = joint_errors_by_flag(a.lab / name)
            print(name, json.dumps(out[name]), flush=True)
    if a.part in ("a", "both"):
        rows = out["a"] = part_a(a.lab)
        errs = [abs(r["board_err_ms"]) for r in rows if r.get("board_err_ms") is not None]
        print(
            f"(a) board: {len(errs)}/{len(rows)} determined, max |err| {max(errs, default=float('nan')):.3f} ms, "
            f"σ {[r.get('board_sigma_ms') for r in rows]}; gestures: max |err| "
            f"{max((abs(r['gesture_err_ms']) for r in rows if 'gesture_err_ms' in r), default=float('nan')):.3f} ms",
            flush=True,
        )
    if a.part in ("b", "both"):
        rows = out["b"] = part_b(a.lab, a.trials, a.fill)
        for mode in a.fill:
            rr = [r for r in rows if r["long_fill"] == mode]
            if rr:
                print(
                    f"(b) long fill {mode}: {len(rr)} trials, max |align mean| "
                    f"{max(abs(r['align_mean_ms']) for r in rr):.3f} ms, max joint RMS "
                    f"{max(r['joint_rms_mm'] for r in rr):.2f} mm",
                    flush=True,
                )
    print(f"load {os.getloadavg()}", flush=True)
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
