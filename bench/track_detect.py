"""Body-part detection benchmark on simulated trials: precision / recall per class and ms/frame.

The detector runs alone (no tracker): identities come from temporal association with the
previous frame's identified detections plus the initial-pose heuristic (§6.1.4). Truth (read
from the virtual lab's ``truth/``, allowed in benchmarks): head = the head joint centre; hand =
wrist + 8 cm along the forearm; foot = ankle + 4 cm down and 7 cm toward the camera. A
detection is moved back by the part's depth suppression (the detector sees the surface). Rule
of §5.3.2: an identified detection within 20 cm of the true part is a true positive, else a
false positive; a part not identified in a frame is a false negative. "identity" needs the
right side (right hand vs left hand); "class" accepts either hand / either foot. Frames
where the part is outside the image still count as false negatives (as in the thesis).

    .venv/bin/python bench/track_detect.py DATASET [--frames N] [--tracker]

``--tracker``: identities come from the tracker instead (kinlab's default configuration,
ground-truth initialisation; the temporal cue is then the tracked pose, as in §6.1.4).

Target (issue 6): precision and recall ≥ 0.9 per class at ≤ 10 ms/frame (640×480).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "tracker"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import simlab  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import skeleton as sk  # noqa: E402
from tracker import thesis  # noqa: E402

CLASSES = {"head": (0,), "hand": (1, 2), "foot": (3, 4)}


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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--tracker", action="store_true")
    a = ap.parse_args()
    trials = sorted(p.parent.parent for p in a.dataset.glob("*/truth/truth.json"))
    from calibration.calibfile import load_calibration
    from capture import topics
    from capture.session import SessionReader

    tmp = Path("/tmp/kinlab_bench_detect")
    tmp.mkdir(exist_ok=True)
    cfg = dt.DetectConfig()
    tp = {"identity": np.zeros(5), "class": np.zeros(5)}
    fp = {"identity": np.zeros(5), "class": np.zeros(5)}
    fn = np.zeros(5)
    t_det, t_m1 = [], []
    n_frames = 0
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared); {len(trials)} trials")
    for d in trials:
        cal = load_calibration(simlab.calibration_from_truth(d, tmp / f"{d.name}_calib.yaml"))
        dims = sk.BodyDims.from_yaml(simlab.subject_from_truth(d, tmp / f"{d.name}_subject.yaml"))
        sup = np.asarray(dims.suppression)[sk.ENDPOINT_INDEX]
        K, D = cal.camera.K, cal.camera.D
        fi, J = simlab.truth_joints(d)
        truth = dict(zip(fi.tolist(), true_parts(J)))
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
        for f in frames:
            if tracked is not None:
                E0 = tracked[int(f.sequence)]
            else:
                t0 = time.perf_counter()
                det = dt.detect(f.image, K, bg, prev, layout, cfg, D)
                t_det.append(time.perf_counter() - t0)
                if not det.empty:
                    t0 = time.perf_counter()
                    dt.m_maps(det.depth, K[0, 0], cfg)
                    t_m1.append(time.perf_counter() - t0)
                prev = np.where(np.isfinite(det.endpoints), det.endpoints, prev)
                E0 = det.endpoints
            T = truth.get(int(f.sequence))
            if T is None:
                continue
            n_frames += 1
            E = E0.copy()
            E[:, 2] += sup
            for k in range(5):
                if not np.all(np.isfinite(E[k])):
                    fn[k] += 1
                    continue
                ok_id = np.linalg.norm(E[k] - T[k]) <= 0.20
                same = [i for c in CLASSES.values() if k in c for i in c]
                ok_cls = min(np.linalg.norm(E[k] - T[i]) for i in same) <= 0.20
                tp["identity"][k] += ok_id
                fp["identity"][k] += not ok_id
                tp["class"][k] += ok_cls
                fp["class"][k] += not ok_cls
        print(f"  {d.name}: done", flush=True)
    print(f"\n{n_frames} frames scored (20 cm rule, §5.3.2)")
    print(f"{'class':<6} {'P(id)':>7} {'R(id)':>7} {'P(cls)':>7} {'R(cls)':>7}   thesis Table 5.1 P / R (TOF, ch. 5)")
    for c, ks in CLASSES.items():
        ks = list(ks)
        row = []
        for mode in ("identity", "class"):
            TP, FP, FN = tp[mode][ks].sum(), fp[mode][ks].sum(), fn[ks].sum()
            row += [TP / max(TP + FP, 1), TP / max(TP + FN, 1)]
        th = thesis.TABLE_5_1[c]
        print(f"{c:<6} {row[0]:7.3f} {row[1]:7.3f} {row[2]:7.3f} {row[3]:7.3f}   {th[0]:.2f} / {th[1]:.2f}")
    if t_det:
        print(f"\nms/frame at 640x480: detection (foreground, m1, Tier-1/2, identity) median {np.median(t_det) * 1000:.2f}, "
              f"p90 {np.percentile(t_det, 90) * 1000:.2f}; m1 kernel alone median {np.median(t_m1) * 1000:.2f}")
    print(f"load now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
