"""Body-part detection benchmark on simulated trials: precision / recall per class and ms/frame.

The detector runs alone (no tracker): identities come from temporal association with the
previous frame's identified detections plus the initial-pose heuristic (§6.1.4). Truth (read
from the virtual lab's ``truth/``, allowed in benchmarks): head = the head joint centre; hand =
wrist + 8 cm along the forearm; foot = ankle + 4 cm down and 7 cm toward the camera. A
detection is moved back by the part's depth suppression (the detector sees the surface). Rule
of §5.3.2: an identified detection within 20 cm of the true part is a true positive, else a
false positive; a part not identified in a frame is a false negative ("R"). "R(part)" also
counts a part whose slot holds a false positive as missed (TP over all true parts). "identity" needs the
right side (right hand vs left hand); "class" accepts either hand / either foot. Frames
where the part is outside the image still count as false negatives (as in the thesis).

    .venv/bin/python bench/track_detect.py DATASET [--subjects S1,S2] [--motions M04,M17]
        [--frames N] [--tracker] [--per-motion] [--png DIR] [--json FILE]

``--tracker``: identities come from the tracker instead (kinlab's default configuration,
ground-truth initialisation; the temporal cue is then the tracked pose, as in §6.1.4).
``--per-motion``: hand precision / recall per motion and, for every false-positive hand, the
nearest true joint (elbow, wrist, hip, …) — where the false hands come from. ``--png DIR``:
an overlay of the first false-positive hand of each trial (mask, m1, candidates, truth).
Results are printed for all trials and per subject group (S1–S2 vs S3–S5: tune on the first,
report the second).

Target (issue 6): precision and recall ≥ 0.9 per class at ≤ 10 ms/frame (640×480).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from collections import Counter, defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "tracker"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import simlab  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import skeleton as sk  # noqa: E402
from tracker import thesis  # noqa: E402

CLASSES = {"head": (0,), "hand": (1, 2), "foot": (3, 4)}
GROUPS = {"S1-S2": ("S1", "S2"), "S3-S5": ("S3", "S4", "S5")}
PART_NAMES = ("Hd", "RHd", "LHd", "RFt", "LFt")


def true_parts(J: np.ndarray) -> np.ndarray:
    """(T, 5, 3) true head, right/left hand, right/left foot from the 14 joints (T, 14, 3)."""
    ix = {n: i for i, n in enumerate(sk.EVAL_JOINTS)}
    out = np.empty((J.shape[0], 5, 3))
    out[:, 0] = J[:, ix["H"]]
    for k, (w, e) in enumerate((("RW", "RE"), ("LW", "LE")), start=1):
        v = J[:, ix[w]] - J[:, ix[e]]
        out[:, k] = J[:, ix[w]] + 0.08 * v / np.linalg.norm(v, axis=1, keepdims=True)
    for k, a in enumerate(("RA", "LA"), start=3):
        out[:, k] = J[:, ix[a]] + np.array([0.0, 0.04, -0.07])
    return out


def trial_key(name: str) -> tuple[str, int]:
    m = re.match(r"(S\d+)_M(\d+)_", name)
    return (m.group(1), int(m.group(2))) if m else ("?", 0)


def nearest_joint(p: np.ndarray, J: np.ndarray, parts: np.ndarray) -> str:
    """Name of the true joint or endpoint part nearest to p (3,), with its distance in cm."""
    names = list(sk.EVAL_JOINTS) + list(PART_NAMES)
    P = np.vstack([J, parts])
    d = np.linalg.norm(P - p, axis=1)
    d[~np.isfinite(d)] = np.inf
    i = int(np.argmin(d))
    return names[i]


def overlay_png(
    path: Path, det: dt.Detections, K: np.ndarray, D: np.ndarray, T: np.ndarray, J: np.ndarray, bad: list[int]
) -> None:
    import cv2

    img = np.zeros(det.mask.shape + (3,), np.uint8)
    m1 = cv2.resize(np.clip(det.m1, 0, 1), det.mask.shape[::-1], interpolation=cv2.INTER_NEAREST)
    img[..., 1] = (m1 * 200).astype(np.uint8) * det.mask
    img[..., 0] = det.mask * 60
    for u, v in det.candidates_px:
        cv2.circle(img, (int(u), int(v)), 6, (0, 255, 255), 1)
    for k in range(5):
        if np.all(np.isfinite(det.endpoint_px[k])):
            u, v = det.endpoint_px[k]
            col = (0, 0, 255) if k in bad else (255, 255, 255)
            cv2.putText(img, PART_NAMES[k], (int(u) + 6, int(v)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, col, 1)
            cv2.circle(img, (int(u), int(v)), 3, col, -1)
    for q, _name in zip(dt.project(J, K, D), sk.EVAL_JOINTS):
        cv2.drawMarker(img, (int(q[0]), int(q[1])), (255, 0, 255), cv2.MARKER_CROSS, 6)
    for q in dt.project(T, K, D):
        cv2.drawMarker(img, (int(q[0]), int(q[1])), (255, 128, 0), cv2.MARKER_DIAMOND, 8)
    cv2.imwrite(str(path), img)


def rates(tp: np.ndarray, fp: np.ndarray, fn: np.ndarray, ks: list[int]) -> tuple[float, float]:
    TP, FP, FN = tp[ks].sum(), fp[ks].sum(), fn[ks].sum()
    return TP / max(TP + FP, 1), TP / max(TP + FN, 1)


def part_recall(P: float, R: float) -> float:
    """Share of the true parts found: TP / (TP + FN + FP) = 1 / (1/P + 1/R − 1).

    R (the thesis' rule as this benchmark applies it) counts a part as missed only when its slot
    is empty; a slot holding a false detection (an elbow for a hand) also misses the part.
    """
    return 0.0 if P <= 0 or R <= 0 else 1.0 / (1.0 / P + 1.0 / R - 1.0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--subjects", default=None, help="comma-separated, e.g. S1,S2")
    ap.add_argument("--motions", default=None, help="comma-separated, e.g. M04,M17 (or 4,17)")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--tracker", action="store_true")
    ap.add_argument("--per-motion", action="store_true")
    ap.add_argument("--png", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a DetectConfig field (repeatable), e.g. --set t_end=0.8",
    )
    a = ap.parse_args()
    subs = set(a.subjects.split(",")) if a.subjects else None
    mots = {int(m.strip().lstrip("Mm")) for m in a.motions.split(",")} if a.motions else None
    trials = sorted(p.parent.parent for p in a.dataset.glob("*/truth/truth.json"))
    trials = [
        d
        for d in trials
        if (subs is None or trial_key(d.name)[0] in subs) and (mots is None or trial_key(d.name)[1] in mots)
    ]
    if not trials:
        sys.exit(
            f"track_detect: no simulated trials (*/truth/truth.json) in {a.dataset}"
            + (f" for --subjects {a.subjects}" if a.subjects else "")
            + (f" --motions {a.motions}" if a.motions else "")
            + ": run `kinlab sim dataset` first"
        )
    from calibration.calibfile import load_calibration
    from capture import topics
    from capture.sessionreader import SessionReader

    tmp = Path("/tmp/kinlab_bench_detect")
    tmp.mkdir(exist_ok=True)
    if a.png:
        a.png.mkdir(parents=True, exist_ok=True)
    cfg = dt.DetectConfig()
    for kv in a.set:
        k, _, v = kv.partition("=")
        if not hasattr(cfg, k):
            ap.error(f"--set {kv}: DetectConfig has no field {k!r}")
        cfg = replace(
            cfg,
            **{
                k: type(getattr(cfg, k))(v)
                if not isinstance(getattr(cfg, k), bool)
                else v.lower() in ("1", "true", "yes")
            },
        )
    if a.set:
        print("config overrides: " + ", ".join(a.set))
    per = {}  # trial name -> dict of counts
    t_det, t_m1, c_det = [], [], []
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared); {len(trials)} trials")
    for d in trials:
        c = {
            "tp_id": np.zeros(5),
            "tp_cls": np.zeros(5),
            "fp_id": np.zeros(5),
            "fp_cls": np.zeros(5),
            "fn": np.zeros(5),
            "frames": 0,
            "fp_hand_near": Counter(),
        }
        cal = load_calibration(simlab.calibration_from_truth(d, tmp / f"{d.name}_calib.yaml"))
        dims = sk.BodyDims.from_yaml(simlab.subject_from_truth(d, tmp / f"{d.name}_subject.yaml"))
        sup = np.asarray(dims.suppression)[sk.ENDPOINT_INDEX]
        K, D = cal.camera.K, cal.camera.D
        fi, J = simlab.truth_joints(d)
        truth = dict(zip(fi.tolist(), true_parts(J)))
        joints = dict(zip(fi.tolist(), J))
        layout = dt.initial_layout(dims)
        with SessionReader(d) as r:
            bg = dt.background_model(np.stack([f.image for f in r.iter_frames(topics.BG_DEPTH)]))
            prev = np.full((5, 3), np.nan)
            frames = list(r.iter_frames("depth"))[: a.frames]
        tracked = None
        if a.tracker:
            import track_sim

            from tracker import runner

            inp, _ = track_sim.load_trial(d, tmp)
            res = runner.track(inp, frames, runner.TrackOptions())
            tracked = dict(zip(res.frames.tolist(), res.endpoints))
        png_done = False
        for f in frames:
            det = None
            if tracked is not None:
                E0 = tracked[int(f.sequence)]
            else:
                t0, c0 = time.perf_counter(), time.process_time()
                det = dt.detect(f.image, K, bg, prev, layout, cfg, D)
                t_det.append(time.perf_counter() - t0)
                c_det.append(time.process_time() - c0)
                if not det.empty:
                    t0 = time.perf_counter()
                    dt.m_maps(det.depth, K[0, 0], cfg)
                    t_m1.append(time.perf_counter() - t0)
                prev = np.where(np.isfinite(det.endpoints), det.endpoints, prev)
                E0 = det.endpoints
            T = truth.get(int(f.sequence))
            if T is None:
                continue
            c["frames"] += 1
            E = E0.copy()
            E[:, 2] += sup
            bad = []
            for k in range(5):
                if not np.all(np.isfinite(E[k])):
                    c["fn"][k] += 1
                    continue
                ok_id = np.linalg.norm(E[k] - T[k]) <= 0.20
                same = [i for cl in CLASSES.values() if k in cl for i in cl]
                ok_cls = min(np.linalg.norm(E[k] - T[i]) for i in same) <= 0.20
                c["tp_id"][k] += ok_id
                c["fp_id"][k] += not ok_id
                c["tp_cls"][k] += ok_cls
                c["fp_cls"][k] += not ok_cls
                if not ok_cls and k in (1, 2):
                    c["fp_hand_near"][nearest_joint(E[k], joints[int(f.sequence)], T)] += 1
                    bad.append(k)
            if bad and a.png and det is not None and not png_done:
                overlay_png(a.png / f"{d.name}_f{int(f.sequence):04d}.png", det, K, D, T, joints[int(f.sequence)], bad)
                png_done = True
        per[d.name] = c
        print(f"  {d.name}: done", flush=True)

    def summary(names: list[str], label: str) -> dict:
        if not names:
            return {}
        s = {k: sum(per[n][k] for n in names) for k in ("tp_id", "tp_cls", "fp_id", "fp_cls", "fn", "frames")}
        print(f"\n[{label}] {len(names)} trials, {s['frames']} frames scored (20 cm rule, §5.3.2)")
        print(
            f"{'class':<6} {'P(id)':>7} {'R(id)':>7} {'P(cls)':>7} {'R(cls)':>7} {'R(part)':>7}   "
            "thesis Table 5.1 P / R (TOF, ch. 5)"
        )
        out = {"trials": len(names), "frames": int(s["frames"])}
        for cname, ks in CLASSES.items():
            ks = list(ks)
            pi, ri = rates(s["tp_id"], s["fp_id"], s["fn"], ks)
            pc, rc = rates(s["tp_cls"], s["fp_cls"], s["fn"], ks)
            rp = part_recall(pc, rc)
            th = thesis.TABLE_5_1[cname]
            print(f"{cname:<6} {pi:7.3f} {ri:7.3f} {pc:7.3f} {rc:7.3f} {rp:7.3f}   {th[0]:.2f} / {th[1]:.2f}")
            out[cname] = {"P_id": pi, "R_id": ri, "P_cls": pc, "R_cls": rc, "R_part": rp}
        return out

    names = list(per)
    result = {"all": summary(names, "all")}
    for g, members in GROUPS.items():
        sel = [n for n in names if trial_key(n)[0] in members]
        if sel and len(sel) < len(names):
            result[g] = summary(sel, g)
    if a.per_motion:
        print("\nhands per motion (class rule), all selected subjects; false-positive hands by nearest true joint")
        print(
            f"{'motion':<7} {'P':>6} {'R':>6} {'R(part)':>7} {'FP':>5}  {'head R':>6} {'foot R':>6}  "
            "nearest true joint of the false hands"
        )
        bym = defaultdict(list)
        for n in names:
            bym[trial_key(n)[1]].append(n)
        result["per_motion"] = {}
        for m in sorted(bym):
            tp = sum(per[n]["tp_cls"] for n in bym[m])
            fp = sum(per[n]["fp_cls"] for n in bym[m])
            fn = sum(per[n]["fn"] for n in bym[m])
            P, R = rates(tp, fp, fn, [1, 2])
            near = sum((per[n]["fp_hand_near"] for n in bym[m]), Counter())
            txt = " ".join(f"{k}:{v}" for k, v in near.most_common(5))
            _, Rh = rates(tp, fp, fn, [0])
            _, Rf = rates(tp, fp, fn, [3, 4])
            print(
                f"M{m:<6} {P:6.3f} {R:6.3f} {part_recall(P, R):7.3f} {int(fp[1:3].sum()):5d}  {Rh:6.3f} {Rf:6.3f}  {txt}"
            )
            result["per_motion"][f"M{m}"] = {
                "P": P,
                "R": R,
                "fp": int(fp[1:3].sum()),
                "near": dict(near),
                "head_R": Rh,
                "foot_R": Rf,
            }
        tot = sum((per[n]["fp_hand_near"] for n in names), Counter())
        print("all false hands by nearest joint: " + " ".join(f"{k}:{v}" for k, v in tot.most_common()))
    if t_det:
        print(
            f"\nms/frame at 640x480: detection (foreground, m1, Tier-1/2, identity) median {np.median(t_det) * 1000:.2f}, "
            f"p90 {np.percentile(t_det, 90) * 1000:.2f}; m1 kernel alone median {np.median(t_m1) * 1000:.2f}; "
            f"CPU time per frame median {np.median(c_det) * 1000:.2f} (mean {np.mean(c_det) * 1000:.2f})"
        )
        result["cpu_ms_median"] = float(np.median(c_det) * 1000)
        result["ms_median"] = float(np.median(t_det) * 1000)
        result["ms_p90"] = float(np.percentile(t_det, 90) * 1000)
    print(f"load now {os.getloadavg()[0]:.2f}")
    if a.json:
        a.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
