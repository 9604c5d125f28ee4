"""``kinlab track``: load a session, track it (optionally several seeds), write the outputs."""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from capture import sessionfiles
from tracker import inputs, metrics, outputs, runner, staticbg
from tracker import pf as pfm
from tracker import skeleton as sk
from tracker.errors import TrackerError


def _frames(session: Path, progress: bool, total: int, label: str):
    from capture.sessionreader import SessionReader

    with SessionReader(session) as r:
        it = r.iter_frames("depth")
        if not progress:
            yield from it
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        cols = (
            TextColumn(label),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[fps]:.1f} fps"),
            TimeRemainingColumn(),
        )
        with Progress(*cols, console=Console(stderr=True), transient=False) as prog:
            task = prog.add_task(label, total=total, fps=0.0)
            t0 = time.perf_counter()
            for k, f in enumerate(it, 1):
                yield f
                prog.update(task, advance=1, fps=k / max(time.perf_counter() - t0, 1e-9))


def run(
    session: Path,
    calibration: Path | None = None,
    subject: Path | None = None,
    particles=None,
    seed: int = 0,
    runs: int = 1,
    init: str = "truth",
    thesis: bool = False,
    ik: bool = False,
    velocity: bool = False,
    no_reinit: bool = False,
    elbow: bool = False,
    stance: bool = False,
    max_frames: int | None = None,
    video: bool = True,
    progress: bool = True,
    force: bool = False,
    subject_from: str = "auto",
    pf_overrides: dict | None = None,
    static_background: bool = False,
    detect_overrides: dict | None = None,
) -> dict:
    """Track ``session``; returns the metrics document (also written to report/metrics.json)."""
    session = Path(session)
    if (session / outputs.TRACK_FILE).exists() and not force:
        raise TrackerError(f"{session / outputs.TRACK_FILE} exists; pass --force to replace it")
    from capture.atomic import oserror_names, probe_writable
    from capture.integrity import check_inputs

    probe_writable(session / outputs.TRACK_FILE)  # a read-only or full session folder fails before the work

    incomplete = check_inputs([session / sessionfiles.CAPTURE, session / sessionfiles.GROUNDTRUTH], "track")
    cap = session / sessionfiles.CAPTURE
    if str(cap) in incomplete and inputs.depth_count(session) == 0:
        # not inputs.load's "record the trial with the depth stream enabled": the frames were lost with the cut
        # (bench/fuzz_text.py capture.track, seed 3110: 53 of 1000 truncated captures were told that)
        raise TrackerError(
            f"{cap} is incomplete (see the warning above) and none of its depth frames is readable; they were "
            "most likely lost with the damaged part of the file, not missing from the recording — restore "
            "capture.mcap from a copy or re-record the trial"
        )
    if init not in ("truth", "auto"):
        raise TrackerError(f"--init {init!r}: use truth or auto")
    if runs < 1:
        raise TrackerError(f"--runs {runs}: must be at least 1")
    inp = inputs.load(
        session,
        calibration,
        subject,
        need_gt=(init == "truth"),
        subject_from=subject_from,
        static_background=static_background,
    )
    for w in inp.dims.warnings:
        print(f"kinlab: warning: {inp.subject_file}: {w}", file=sys.stderr)
    cfg = pfm.PFConfig() if particles is None else pfm.PFConfig(particles=tuple(particles))
    if thesis:
        cfg = cfg.thesis()
    if ik:
        cfg = replace(cfg, ik_share=pfm.IK_SHARE)
    if velocity:
        cfg = replace(cfg, velocity=True)
    if no_reinit:
        cfg = replace(cfg, reinit_after=0)
    if elbow:
        cfg = replace(cfg, elbow_alt=True)
    if stance:
        cfg = replace(cfg, stance=1.0)
    if pf_overrides:  # benchmarks' variants of the filter configuration (PFConfig field -> value)
        cfg = replace(cfg, **pf_overrides)
    rep = session / "report"
    with oserror_names(rep):
        rep.mkdir(exist_ok=True)
    results, scores = [], []
    removed_px: list[int] = []
    total = inp.n_depth if max_frames is None else min(inp.n_depth, max_frames)
    for i in range(runs):
        opts = runner.TrackOptions(pf=cfg, init=init, seed=seed + i, max_frames=max_frames, reach_gate=ik)
        if detect_overrides:  # benchmarks' variants of the detector (DetectConfig field -> value)
            opts = replace(opts, detect=replace(opts.detect, **detect_overrides))
        ov = outputs.Overlay(rep / "overlay.mp4", inp.K, inp.dist) if (video and i == 0) else None

        def on_frame(f, det, P, st, ov=ov):
            if ov is not None:
                g = None if inp.gt is None else inp.gt.get(int(f.sequence))
                ov.frame(f.image, P, g, det.endpoint_px, st)

        removed: list[int] = []
        res = runner.track(
            inp,
            staticbg.cleaned(
                _frames(session, progress, total, f"track {session.name} seed {seed + i}"), inp.static_scene, removed
            ),
            opts,
            on_frame if ov is not None else None,
        )
        if ov is not None:
            ov.close()
            if ov.last is not None:
                import cv2

                cv2.imwrite(str(rep / "overlay_last.png"), ov.last)
        results.append(res)
        if i == 0:
            removed_px = removed
        scores.append(metrics.score(res.joints, runner.gt_array(inp, res.frames)))
    res, s = results[0], scores[0]
    meta = {
        "config": asdict(cfg),
        "init": init,
        "seed": seed,
        "calibration": inp.calibration,
        "subject_file": inp.subject_file,
        "capture": str(session / sessionfiles.CAPTURE),
    }
    meta["frames"] = int(len(res.frames))
    meta["incomplete_inputs"] = incomplete
    marks = res.status != 0
    have_gt = s.n_scored > 0
    if have_gt:
        with oserror_names(rep / "jae.png"):
            metrics.plot_jae(s, rep / "jae.png", f"{session.name}: JAE with deviation (OAE {s.oae * 100:.1f} cm)")
        with oserror_names(rep / "ae.png"):
            metrics.plot_ae(s, rep / "ae.png", f"{session.name}: AE over frames", marks=marks)
    oaes = np.array([x.oae for x in scores])
    gt = runner.gt_array(inp, res.frames)
    split = {
        name: metrics.score(res.joints[m], gt[m]) if np.any(m) else None
        for name, m in (("in_view", res.status == 0), ("out_of_view", res.status == 4))
    }
    doc = {
        "session": str(session),
        "frames": int(len(res.frames)),
        "status_counts": {runner.STATUS[k]: int(np.sum(res.status == k)) for k in runner.STATUS},
        "no_body_frames": [int(k) for k in res.frames[res.status == 1]],
        "out_of_view_frames": [int(k) for k in res.frames[res.status == 4]],
        "n_joints_out_of_view": int(res.out_of_view.sum()),
        "fps": res.fps,
        "fps_cpu": res.fps_cpu,
        "detect_ms": float(np.mean(res.detect_s) * 1000),
        "filter_ms": float(np.mean(res.filter_s) * 1000),
        "init": init,
        "seeds": [seed + i for i in range(runs)],
        "config": asdict(cfg),
        "hands": opts.detect.hand_source,  # the detector's hands the tracker used (kinlab track --hands)
        "reach_gate": ik,
        "oae": s.oae if have_gt else None,
        "oae_std": s.oae_std if have_gt else None,
        "oae_runs": [float(v) for v in oaes] if have_gt else None,
        "oae_std_over_runs": float(np.std(oaes)) if (have_gt and runs > 1) else None,
        "jae": dict(zip(sk.EVAL_JOINTS, s.jae)) if have_gt else None,
        "jae_std": dict(zip(sk.EVAL_JOINTS, s.jae_std)) if have_gt else None,
        "within_10cm": s.within_10cm if have_gt else None,
        "oae_in_view": split["in_view"].oae if (have_gt and split["in_view"] and split["in_view"].n_scored) else None,
        "oae_out_of_view": split["out_of_view"].oae
        if (have_gt and split["out_of_view"] and split["out_of_view"].n_scored)
        else None,
        "n_scored": s.n_scored,
        "n_gt_missing": s.n_gt_missing,
        "n_untracked": s.n_untracked,
        "ae": list(s.ae),
        "ground_truth": bool(inp.gt),
        "subject_notes": list(inp.dims.notes),
        "tracking_file": str(session / outputs.TRACK_FILE),
    }
    doc.update(
        metrics.baselines(res.joints, gt)
        if have_gt
        else {k: None for k in ("oae_still", "oae_ref_still", "oae_moving", "oae_still_moving", "oae_ref_still_moving")}
    )
    sc = inp.static_scene
    doc["static_background"] = (
        None
        if sc is None
        else {
            "source": "estimated from the sequence (no background clip; tracker/staticbg.py)",
            "frames_used": sc.n_frames,
            "static_pixels": sc.n_candidates,
            "removed_px_mean": float(np.mean(removed_px)) if removed_px else 0.0,
            "removed_px_max": int(max(removed_px, default=0)),
            "frames_with_removal": int(sum(k > 0 for k in removed_px)),
        }
    )
    doc["camera"] = inp.calibration
    doc["subject_from"] = inp.subject_file
    doc["subject_warnings"] = list(inp.dims.warnings)
    doc["incomplete_inputs"] = incomplete
    outputs.write_metrics(rep / "metrics.json", doc)
    outputs.write_tracking(session / outputs.TRACK_FILE, res, meta)  # last: tracking.mcap is the stage's commit
    return doc


def summary(doc: dict) -> str:
    lines = [
        f"{doc['tracking_file']}: {doc['frames']} frames, {doc['fps']:.1f} frames/s wall, "
        f"{doc['fps_cpu']:.1f} frames per CPU second, one thread "
        f"(detection {doc['detect_ms']:.1f} ms, filter {doc['filter_ms']:.1f} ms per frame)"
    ]
    for n in doc.get("subject_notes", []):
        lines.append(f"note: {n}")
    sb = doc.get("static_background")
    if sb:
        lines.append(
            f"no background clip: static scene estimated from the sequence ({sb['static_pixels']} static pixels), "
            f"removed {sb['removed_px_mean']:.1f} pixels per frame (max {sb['removed_px_max']}, "
            f"in {sb['frames_with_removal']} frames)"
        )
    sc = doc["status_counts"]
    lines.append("frames: " + ", ".join(f"{k} {v}" for k, v in sc.items() if v))
    if doc.get("out_of_view_frames"):
        lines.append(
            f"partly out of view: {len(doc['out_of_view_frames'])} frames (first {doc['out_of_view_frames'][0]}), "
            f"{doc['n_joints_out_of_view']} estimated joints outside the image"
            + (
                ""
                if doc.get("oae_out_of_view") is None
                else f"; OAE {doc['oae_out_of_view'] * 100:.1f} cm there, {doc['oae_in_view'] * 100:.1f} cm in view"
                if doc.get("oae_in_view") is not None
                else ""
            )
        )
    if doc["oae"] is None:
        lines.append("no ground truth (groundtruth.mcap): not scored")
    else:
        extra = (
            ""
            if doc["oae_std_over_runs"] is None
            else f", over {len(doc['seeds'])} seeds ±{doc['oae_std_over_runs'] * 100:.2f} cm"
        )
        lines.append(
            f"OAE {doc['oae'] * 100:.1f} cm (std {doc['oae_std'] * 100:.1f}{extra}); "
            f"{doc['within_10cm'] * 100:.0f}% of joints within 10 cm; "
            f"{doc['n_gt_missing']} joint samples without ground truth excluded"
        )
        lines.append("JAE cm: " + " ".join(f"{k} {v * 100:.1f}" for k, v in doc["jae"].items()))
        if doc.get("oae_still") is not None:
            verdict = "beats" if doc["oae"] < doc["oae_still"] else "does NOT beat"
            mv = ""
            if doc.get("oae_moving") is not None and doc.get("oae_still_moving") is not None:
                mv = (
                    f"; moving joints ({' '.join(doc['moving_joints'])}) {doc['oae_moving'] * 100:.1f} cm vs still "
                    f"{doc['oae_still_moving'] * 100:.1f} cm"
                )
            ref = (
                ""
                if doc.get("oae_ref_still") is None
                else f", first reference pose held {doc['oae_ref_still'] * 100:.1f} cm"
            )
            lines.append(
                f"baselines: still pose (own first-frame estimate held) {doc['oae_still'] * 100:.1f} cm"
                f"{ref} — the tracker {verdict} the still pose{mv}"
            )
    return "\n".join(lines)
