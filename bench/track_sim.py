"""Tracking benchmark on simulated trials: OAE per motion (thesis Table 6.3 beside ours) and fps.

Each trial folder comes from ``kinlab sim trial`` (virtual lab). The benchmark may read the
virtual lab's ``truth/``: the camera and the subject's bone lengths are taken from it (so the
score measures the tracker, not the calibration or post-processing stages), and the score is
against the true 14 joint centres at each Kinect frame. The tracker itself never sees truth
except the thesis' ground-truth initialisation of the first frame (``--init truth``).

Configurations (each switchable in ``kinlab track``):

  thesis   zero-order dynamics, no IK proposals, no re-initialisation, temporal gate only,
           hand detections explain hands only
  +ik      thesis + IK proposals (`kinlab track --thesis --ik`) (15 % of each upper-arm/thigh partition while the detected
           hand/foot is > 15 cm from the estimate and not within 15 cm of its elbow/knee; half
           of the swivels uniform) + reach-gated identification
  +elbow   thesis + a hand detection may be explained by the elbow (explicit cue; opt-in)
  +vel     thesis + first-order dynamics (25 % of the particles move by the damped velocity)
  +reinit  thesis + re-initialisation after 5 collapsed frames
  ext      kinlab's default (`kinlab track` without flags): thesis + re-initialisation (the
           extensions do not beat the thesis configuration on every motion; docs/tracker.md)
  +ik+elbow  +ik + the elbow alternative (`kinlab track --thesis --ik --elbow`)
  old      the default before 2026-12-12 (IK without the elbow gate, swivel near the current
           elbow only; + reach gate + re-initialisation)
  all      every extension (`kinlab track --ik --elbow --velocity`)
  auto     ext, initialised from the detections (no ground truth at all; `--init auto`)
  thesis-det0  thesis with session 1's detector (Tier-2 depth = members' median, no terminal-point
           test): what the detector's two extensions bring (`--set`-style, bench only)

    .venv/bin/python bench/track_sim.py DATASET [--configs thesis,all] [--frames N] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "tracker"))
import simlab  # noqa: E402

from tracker import inputs, metrics, runner, thesis  # noqa: E402
from tracker import pf as pfm  # noqa: E402
from tracker import skeleton as sk  # noqa: E402
from tracker.detect import DetectConfig  # noqa: E402

BASE = pfm.PFConfig()
CONFIGS = {
    "thesis": (BASE.thesis(), False, "truth"),
    "+ik": (replace(BASE.thesis(), ik_share=pfm.IK_SHARE), True, "truth"),
    "+elbow": (replace(BASE.thesis(), elbow_alt=True), False, "truth"),
    "+vel": (replace(BASE.thesis(), velocity=True), False, "truth"),
    "+reinit": (replace(BASE.thesis(), reinit_after=BASE.reinit_after), False, "truth"),
    "ext": (BASE, False, "truth"),  # kinlab's default: the thesis configuration + re-initialisation
    "+ik+elbow": (replace(BASE.thesis(), ik_share=pfm.IK_SHARE, elbow_alt=True), True, "truth"),
    "old": (replace(BASE, ik_share=pfm.IK_SHARE, ik_elbow_gate=0.0, ik_swivel_uniform=0.0), True, "truth"),
    "all": (replace(BASE, ik_share=pfm.IK_SHARE, velocity=True, elbow_alt=True), True, "truth"),
    "auto": (BASE, False, "auto"),
    # the thesis filter with session 1's detector: Tier-2 depth = members' median, no terminal-point
    # test — the column that shows what the detector's extensions (docs/tracker.md, Detection) bring
    "thesis-det0": (BASE.thesis(), False, "truth", DetectConfig(depth_quantile=0.5, branch_radius_mm=0.0)),
}


def load_trial(d: Path, tmp: Path) -> tuple[inputs.Inputs, dict]:
    """Inputs from the trial + truth camera/subject; gt = truth joints by Kinect frame index."""
    from calibration.calibfile import load_calibration

    tmp.mkdir(parents=True, exist_ok=True)
    cal = load_calibration(simlab.calibration_from_truth(d, tmp / f"{d.name}_calib.yaml"))
    dims = sk.BodyDims.from_yaml(simlab.subject_from_truth(d, tmp / f"{d.name}_subject.yaml"))
    fi, J = simlab.truth_joints(d)
    gt = {int(k): J[i] for i, k in enumerate(fi)}
    from capture import topics
    from capture.session import SessionReader

    from tracker.detect import background_model

    with SessionReader(d) as r:
        bg = background_model(np.stack([f.image for f in r.iter_frames(topics.BG_DEPTH)]))
        meta = r.metadata.get("session", {})
    inp = inputs.Inputs(d, cal.camera.K, cal.camera.D, dims, bg, gt, inputs.depth_count(d), "truth", "truth")
    return inp, {"subject": meta.get("subject", "?"), "motion": thesis.normalise_motion(meta.get("motion", "?"))}


def _max_run(b: np.ndarray) -> int:
    """Longest run of True in a (T,) bool array (a re-initialisation needs reinit_after)."""
    best = cur = 0
    for v in b:
        cur = cur + 1 if v else 0
        best = max(best, cur)
    return best


def frames(d: Path):
    from capture.session import SessionReader

    with SessionReader(d) as r:
        yield from r.iter_frames("depth")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--configs", default="thesis,all")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--subjects", default=None, help="only these subjects' trials (e.g. S1,S2), by folder name prefix")
    a = ap.parse_args()
    trials = sorted(p.parent.parent for p in a.dataset.glob("*/truth/truth.json"))
    if a.subjects:
        trials = [d for d in trials if d.name.split("_")[0] in a.subjects.split(",")]
    cfgs = a.configs.split(",")
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared); {len(trials)} trials; "
          f"particles {BASE.particles}")
    rows = []
    for d in trials:
        inp, facts = load_trial(d, Path("/tmp/kinlab_bench_track"))
        # cache the frames once (decoding is not the tracker's time)
        fr = list(frames(d))[: a.frames]
        # benchmark only (truth): frames in which a true joint lies outside the part of the image with depth
        gtj = runner.gt_array(inp, np.array([int(f.sequence) for f in fr]))
        win = runner.view_window(inp.background)
        gt_out = int(sum(runner.outside_image(g, inp.K, fr[0].image.shape, win).any() for g in gtj if np.all(np.isfinite(g))))
        for c in cfgs:
            cfg, reach, init, *det = CONFIGS[c]
            opts = runner.TrackOptions(pf=cfg, init=init, seed=a.seed, reach_gate=reach, **({"detect": det[0]} if det else {}))
            t = time.perf_counter()
            res = runner.track(inp, fr, opts)
            wall = time.perf_counter() - t
            g = runner.gt_array(inp, res.frames)
            s = metrics.score(res.joints, g)
            inv = res.status == 0
            s_in = metrics.score(res.joints[inv], g[inv]) if inv.any() else None
            rows.append({"trial": d.name, **facts, "config": c, "oae_cm": s.oae * 100, "oae_std_cm": s.oae_std * 100,
                         "within_10cm": s.within_10cm, "fps": res.fps, "wall_fps": len(fr) / wall,
                         "detect_ms": float(np.median(res.detect_s) * 1000), "filter_ms": float(np.median(res.filter_s) * 1000),
                         "frames": len(fr), "untracked": int(np.sum(~np.isin(res.status, (0, 4)))),
                         "out_of_view_frames": int(np.sum(res.status == 4)),
                         "gt_out_of_view_frames": gt_out,
                         "oae_in_view_cm": (s_in.oae * 100 if s_in is not None else float("nan")),
                         "collapsed_frames": int(res.collapsed.sum()), "max_collapsed_run": _max_run(res.collapsed),
                         "jae_cm": [v * 100 for v in s.jae]})
            r = rows[-1]
            oov = (f"  out of view {r['out_of_view_frames']} frames (truth: {gt_out}), in view OAE {r['oae_in_view_cm']:.1f}"
                   if r["out_of_view_frames"] or gt_out else "")
            print(f"{d.name:<14} {c:<8} OAE {r['oae_cm']:5.1f} cm  within10 {r['within_10cm'] * 100:4.0f}%  "
                  f"{r['fps']:5.1f} fps (detect {r['detect_ms']:.1f} ms, filter {r['filter_ms']:.1f} ms)  "
                  f"thesis {thesis.TABLE_6_3.get(r['motion'], (float('nan'),) * 5)[thesis.SUBJECTS.index(r['subject'])] if r['subject'] in thesis.SUBJECTS else float('nan'):.1f}{oov}",
                  flush=True)
    print()
    print(f"{'motion':<7}" + "".join(f"{c:>9}" for c in cfgs) + f"{'thesis':>9}   (OAE cm; thesis = Table 6.3 same subject)")
    for m in thesis.MOTIONS + tuple(sorted({r['motion'] for r in rows} - set(thesis.MOTIONS))):
        rr = [r for r in rows if r["motion"] == m]
        if not rr:
            continue
        subj = rr[0]["subject"]
        th = thesis.TABLE_6_3[m][thesis.SUBJECTS.index(subj)] if (m in thesis.TABLE_6_3 and subj in thesis.SUBJECTS) else float("nan")
        print(f"{m:<7}" + "".join(f"{np.mean([r['oae_cm'] for r in rr if r['config'] == c]):9.1f}" for c in cfgs) + f"{th:9.1f}")
    print(f"{'mean':<7}" + "".join(f"{np.mean([r['oae_cm'] for r in rows if r['config'] == c]):9.1f}" for c in cfgs))
    print(f"{'max':<7}" + "".join(f"{np.max([r['oae_cm'] for r in rows if r['config'] == c]):9.1f}" for c in cfgs))
    print(f"{'fps':<7}" + "".join(f"{np.median([r['fps'] for r in rows if r['config'] == c]):9.1f}" for c in cfgs)
          + "   (median over trials; detection + filter, one core)")
    print(f"load now {os.getloadavg()[0]:.2f}")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
