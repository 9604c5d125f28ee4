"""Tracking benchmark on simulated trials: OAE per motion (thesis Table 6.3 beside ours) and fps.

Each trial folder comes from ``kinlab sim trial`` (virtual lab). The benchmark may read the
virtual lab's ``truth/``: the camera and the subject's bone lengths are taken from it (so the
score measures the tracker, not the calibration or post-processing stages), and the score is
against the true 14 joint centres at each Kinect frame. The tracker itself never sees truth
except the thesis' ground-truth initialisation of the first frame (``--init truth``).

Configurations (each switchable in ``kinlab track``):

  thesis   zero-order dynamics, no IK proposals, no re-initialisation, temporal gate only
  +ik      thesis + IK proposals (15 % of each upper-arm/thigh partition while the detected
           hand/foot is > 15 cm from the estimate) + reach-gated identification
  +vel     thesis + first-order dynamics (25 % of the particles move by the damped velocity)
  +reinit  thesis + re-initialisation after 5 collapsed frames
  ext      kinlab's default (`kinlab track` without flags): +ik and +reinit
  all      every extension (ext + velocity, `kinlab track --velocity`)
  auto     ext, initialised from the detections (no ground truth at all; `--init auto`)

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

BASE = pfm.PFConfig()
CONFIGS = {
    "thesis": (BASE.thesis(), False, "truth"),
    "+ik": (replace(BASE.thesis(), ik_share=BASE.ik_share), True, "truth"),
    "+vel": (replace(BASE.thesis(), velocity=True), False, "truth"),
    "+reinit": (replace(BASE.thesis(), reinit_after=BASE.reinit_after), False, "truth"),
    "ext": (BASE, True, "truth"),  # kinlab's default: IK + reach gate + re-initialisation
    "all": (replace(BASE, velocity=True), True, "truth"),
    "auto": (BASE, True, "auto"),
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
    a = ap.parse_args()
    trials = sorted(p.parent.parent for p in a.dataset.glob("*/truth/truth.json"))
    cfgs = a.configs.split(",")
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared); {len(trials)} trials; "
          f"particles {BASE.particles}")
    rows = []
    for d in trials:
        inp, facts = load_trial(d, Path("/tmp/kinlab_bench_track"))
        # cache the frames once (decoding is not the tracker's time)
        fr = list(frames(d))[: a.frames]
        for c in cfgs:
            cfg, reach, init = CONFIGS[c]
            opts = runner.TrackOptions(pf=cfg, init=init, seed=a.seed, reach_gate=reach)
            t = time.perf_counter()
            res = runner.track(inp, fr, opts)
            wall = time.perf_counter() - t
            s = metrics.score(res.joints, runner.gt_array(inp, res.frames))
            rows.append({"trial": d.name, **facts, "config": c, "oae_cm": s.oae * 100, "oae_std_cm": s.oae_std * 100,
                         "within_10cm": s.within_10cm, "fps": res.fps, "wall_fps": len(fr) / wall,
                         "detect_ms": float(np.median(res.detect_s) * 1000), "filter_ms": float(np.median(res.filter_s) * 1000),
                         "frames": len(fr), "untracked": int(np.sum(res.status != 0)),
                         "jae_cm": [v * 100 for v in s.jae]})
            r = rows[-1]
            print(f"{d.name:<14} {c:<8} OAE {r['oae_cm']:5.1f} cm  within10 {r['within_10cm'] * 100:4.0f}%  "
                  f"{r['fps']:5.1f} fps (detect {r['detect_ms']:.1f} ms, filter {r['filter_ms']:.1f} ms)  "
                  f"thesis {thesis.TABLE_6_3.get(r['motion'], (float('nan'),) * 5)[thesis.SUBJECTS.index(r['subject'])] if r['subject'] in thesis.SUBJECTS else float('nan'):.1f}",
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
