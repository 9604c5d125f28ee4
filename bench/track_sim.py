"""Tracking benchmark on simulated trials: OAE per motion (thesis Table 6.3 beside ours) and fps.

Each trial folder comes from ``kinlab sim trial`` (virtual lab). The benchmark may read the
virtual lab's ``truth/``: the camera and the subject's bone lengths are taken from it (so the
score measures the tracker, not the calibration or post-processing stages), and the score is
against the true 14 joint centres at each Kinect frame. The tracker itself never sees truth
except the thesis' ground-truth initialisation of the first frame (``--init truth``).

Configurations (each switchable in ``kinlab track``; the default changed in a8dfa4b):

  default  kinlab's default (`kinlab track` without flags, PFConfig()): the thesis' filter +
           the coverage cue (data -> model) + the local Levenberg-Marquardt refinement after
           each filter step + re-initialisation after 5 collapsed frames + a bone sample hidden
           behind the observed surface costs at most 5 cm in the depth cue and the refinement
           (PFConfig.depth_behind, 87d6a8e)
  thesis   the thesis (`kinlab track --thesis`, PFConfig().thesis()): zero-order dynamics, the
           thesis' three cues only (no coverage cue, no refinement; the symmetric depth
           difference of Eq. 4.16 for every bone sample), no IK proposals, no
           re-initialisation, temporal gate only, hand detections explain hands only
  +cov     thesis + the coverage cue only (bench only: what the cue brings alone)
  +refine  thesis + the local refinement only (bench only)
  +ik      thesis + IK proposals (`kinlab track --thesis --ik`) (15 % of each upper-arm/thigh partition while the detected
           hand/foot is > 15 cm from the estimate and not within 15 cm of its elbow/knee; half
           of the swivels uniform) + reach-gated identification
  +elbow   thesis + a hand detection may be explained by the elbow (explicit cue; opt-in)
  +vel     thesis + first-order dynamics (25 % of the particles move by the damped velocity)
  +reinit  thesis + re-initialisation after 5 collapsed frames (= the default before a8dfa4b)
  ext      old name of the default (before a8dfa4b it was thesis + re-initialisation; now the
           same as ``default``)
  +ik+elbow  +ik + the elbow alternative (`kinlab track --thesis --ik --elbow`)
  old      the default before 2026-12-12 (IK without the elbow gate, swivel near the current
           elbow only; + reach gate + re-initialisation), now with coverage and refinement
  all      every extension (`kinlab track --ik --elbow --velocity`)
  auto     default, initialised from the detections (no ground truth at all; `--init auto`)
  thesis-det0  thesis with session 1's detector (Tier-2 depth = members' median, no terminal-point
           test): what the detector's two extensions bring (`--set`-style, bench only)

Beside every OAE: the still pose (``tracker.metrics.baselines``): the configuration's own
first-frame estimate held for every frame (``still``; a tracker result counts only where it
beats it), the first frame's true pose held (``ref``), and both on the moving joints alone
(true joint moving > 10 cm within the trial). Speed: frames per CPU second (detection +
filter, one thread: OMP/numba/BLAS limited to 1) and wall frames/s (meaningless under load).

    .venv/bin/python bench/track_sim.py DATASET [--configs thesis,default] [--frames N] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one thread: frames per CPU second of one core

import numpy as np  # noqa: E402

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
    "default": (BASE, False, "truth"),  # `kinlab track` without flags: coverage + refinement + re-initialisation
    "ext": (BASE, False, "truth"),  # old name of the default
    "+cov": (replace(BASE.thesis(), alpha_coverage=BASE.alpha_coverage), False, "truth"),
    "+refine": (replace(BASE.thesis(), refine_iters=BASE.refine_iters), False, "truth"),
    "+ik+elbow": (replace(BASE.thesis(), ik_share=pfm.IK_SHARE, elbow_alt=True), True, "truth"),
    "old": (replace(BASE, ik_share=pfm.IK_SHARE, ik_elbow_gate=0.0, ik_swivel_uniform=0.0), True, "truth"),
    "all": (replace(BASE, ik_share=pfm.IK_SHARE, velocity=True, elbow_alt=True), True, "truth"),
    "auto": (BASE, False, "auto"),
    # the thesis filter with session 1's detector: Tier-2 depth = members' median, no terminal-point
    # test — the column that shows what the detector's extensions (docs/tracker.md, Detection) bring
    "thesis-det0": (
        BASE.thesis(),
        False,
        "truth",
        DetectConfig(hand_source="shape", depth_quantile=0.5, branch_radius_mm=0.0),
    ),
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
    from capture.sessionreader import SessionReader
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
    from capture.sessionreader import SessionReader

    with SessionReader(d) as r:
        yield from r.iter_frames("depth")


def _m(rows, key):
    v = [r.get(key, float("nan")) for r in rows]
    return float(np.nanmean(v)) if v and not np.all(np.isnan(v)) else float("nan")


def summary(rows: list[dict], cfgs: list[str]) -> None:
    """Per motion (mean over its trials) each configuration's OAE with its still pose beside,
    the first true pose held, then mean / worst / wins over the still pose / frames per CPU s."""
    print(
        f"{'motion':<7}" + "".join(f"{c + ' (still)':>20}" for c in cfgs) + f"{'ref held':>9}{'thesis':>8}"
        "   (OAE cm; still = own first estimate held; ref = first true pose held; thesis = Table 6.3 same subject)"
    )
    motions = thesis.MOTIONS + tuple(sorted({r["motion"] for r in rows} - set(thesis.MOTIONS)))
    for m in motions:
        rr = [r for r in rows if r["motion"] == m]
        if not rr:
            continue
        subj = rr[0]["subject"]
        th = (
            thesis.TABLE_6_3[m][thesis.SUBJECTS.index(subj)]
            if (m in thesis.TABLE_6_3 and subj in thesis.SUBJECTS)
            else float("nan")
        )
        cells = "".join(
            f"{_m([r for r in rr if r['config'] == c], 'oae_cm'):11.1f} ({_m([r for r in rr if r['config'] == c], 'oae_still_cm'):5.1f})"
            for c in cfgs
        )
        print(f"{m:<7}" + cells + f"{_m(rr, 'oae_ref_still_cm'):9.1f}{th:8.1f}")
    for label, f in (("mean", np.nanmean), ("max", np.nanmax)):
        print(
            f"{label:<7}"
            + "".join(
                f"{f([r['oae_cm'] for r in rows if r['config'] == c]):11.1f} ({f([r.get('oae_still_cm', np.nan) for r in rows if r['config'] == c]):5.1f})"
                for c in cfgs
            )
            + f"{f([r.get('oae_ref_still_cm', np.nan) for r in rows]):9.1f}"
        )
    for c in cfgs:
        rr = [r for r in rows if r["config"] == c]
        wins = sum(r["oae_cm"] < r.get("oae_still_cm", np.nan) for r in rr)
        mv = [r for r in rr if np.isfinite(r.get("oae_moving_cm", np.nan))]
        wins_m = sum(r["oae_moving_cm"] < r["oae_still_moving_cm"] for r in mv)
        ms = sorted({r["motion"] for r in rr})
        wins_mo = sum(
            _m([r for r in rr if r["motion"] == m], "oae_cm") < _m([r for r in rr if r["motion"] == m], "oae_still_cm")
            for m in ms
        )
        print(
            f"{c}: beats its still pose on {wins}/{len(rr)} trials, {wins_mo}/{len(ms)} motions (mean over subjects),"
            f" {wins_m}/{len(mv)} trials on the moving joints; frames per CPU second median"
            f" {np.median([r.get('fps_cpu', np.nan) for r in rr]):.1f} (min {np.min([r.get('fps_cpu', np.nan) for r in rr]):.1f}),"
            f" wall {np.median([r.get('wall_fps', np.nan) for r in rr]):.1f}"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--configs", default="thesis,default")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--subjects", default=None, help="only these subjects' trials (e.g. S1,S2), by folder name prefix")
    a = ap.parse_args()
    trials = sorted(p.parent.parent for p in a.dataset.glob("*/truth/truth.json"))
    if a.subjects:
        trials = [d for d in trials if d.name.split("_")[0] in a.subjects.split(",")]
    cfgs = a.configs.split(",")
    print(
        f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared); {len(trials)} trials; "
        f"particles {BASE.particles}"
    )
    rows = []
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    for d in trials:
        inp, facts = load_trial(d, Path("/tmp/kinlab_bench_track"))
        # cache the frames once (decoding is not the tracker's time)
        fr = list(frames(d))[: a.frames]
        # benchmark only (truth): frames in which a true joint lies outside the part of the image with depth
        gtj = runner.gt_array(inp, np.array([int(f.sequence) for f in fr]))
        win = runner.view_window(inp.background)
        gt_out = int(
            sum(runner.outside_image(g, inp.K, fr[0].image.shape, win).any() for g in gtj if np.all(np.isfinite(g)))
        )
        for c in cfgs:
            cfg, reach, init, *det = CONFIGS[c]
            opts = runner.TrackOptions(
                pf=cfg, init=init, seed=a.seed, reach_gate=reach, **({"detect": det[0]} if det else {})
            )
            t = time.perf_counter()
            res = runner.track(inp, fr, opts)
            wall = time.perf_counter() - t
            g = runner.gt_array(inp, res.frames)
            s = metrics.score(res.joints, g)
            b = metrics.baselines(res.joints, g)
            cm = lambda v: float("nan") if v is None else v * 100  # noqa: E731
            inv = res.status == 0
            s_in = metrics.score(res.joints[inv], g[inv]) if inv.any() else None
            rows.append(
                {
                    "trial": d.name,
                    **facts,
                    "config": c,
                    "oae_cm": s.oae * 100,
                    "oae_std_cm": s.oae_std * 100,
                    "oae_still_cm": cm(b["oae_still"]),
                    "oae_ref_still_cm": cm(b["oae_ref_still"]),
                    "oae_moving_cm": cm(b["oae_moving"]),
                    "oae_still_moving_cm": cm(b["oae_still_moving"]),
                    "oae_ref_still_moving_cm": cm(b["oae_ref_still_moving"]),
                    "moving_joints": b["moving_joints"],
                    "within_10cm": s.within_10cm,
                    "fps": res.fps,
                    "fps_cpu": res.fps_cpu,
                    "wall_fps": len(fr) / wall,
                    "detect_ms": float(np.median(res.detect_s) * 1000),
                    "filter_ms": float(np.median(res.filter_s) * 1000),
                    "frames": len(fr),
                    "untracked": int(np.sum(~np.isin(res.status, (0, 4)))),
                    "out_of_view_frames": int(np.sum(res.status == 4)),
                    "gt_out_of_view_frames": gt_out,
                    "oae_in_view_cm": (s_in.oae * 100 if s_in is not None else float("nan")),
                    "collapsed_frames": int(res.collapsed.sum()),
                    "max_collapsed_run": _max_run(res.collapsed),
                    "load": os.getloadavg()[0],
                    "jae_cm": [v * 100 for v in s.jae],
                }
            )
            r = rows[-1]
            oov = (
                f"  out of view {r['out_of_view_frames']} frames (truth: {gt_out}), in view OAE {r['oae_in_view_cm']:.1f}"
                if r["out_of_view_frames"] or gt_out
                else ""
            )
            th = (
                thesis.TABLE_6_3.get(r["motion"], (float("nan"),) * 5)[thesis.SUBJECTS.index(r["subject"])]
                if r["subject"] in thesis.SUBJECTS
                else float("nan")
            )
            print(
                f"{d.name:<14} {c:<8} OAE {r['oae_cm']:5.1f} cm (still {r['oae_still_cm']:5.1f}, ref {r['oae_ref_still_cm']:5.1f};"
                f" moving {r['oae_moving_cm']:5.1f} / still {r['oae_still_moving_cm']:5.1f})"
                f"  within10 {r['within_10cm'] * 100:4.0f}%  {r['fps_cpu']:5.1f} fps/CPU ({r['wall_fps']:5.1f} wall; detect"
                f" {r['detect_ms']:.1f} ms, filter {r['filter_ms']:.1f} ms)  thesis {th:.1f}{oov}",
                flush=True,
            )
        if a.json:  # after every trial, so a run stopped early keeps what it measured
            a.json.write_text(json.dumps(rows, indent=1))
    print()
    summary(rows, cfgs)
    print(f"load now {os.getloadavg()[0]:.2f}")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
