"""``kinlab track`` and ``kinlab evaluate`` (module-level imports kept light)."""

from __future__ import annotations

from pathlib import Path

import typer


def _particles(s: str | None):
    from tracker.errors import TrackerError

    if s is None:
        return None
    try:
        v = tuple(int(x) for x in s.split(","))
    except ValueError:
        raise TrackerError(
            f"--particles {s!r}: give 9 comma-separated integers or one (the torso count; the others scale with it)"
        ) from None
    if len(v) == 1:
        from tracker.pf import PFConfig

        base = PFConfig().particles
        v = tuple(max(1, round(b * v[0] / base[0])) for b in base)
    return v


def track_cmd(
    session: Path = typer.Argument(
        ..., help="Session folder (capture.mcap; subject.yaml and groundtruth.mcap from `kinlab postproc`)."
    ),
    calibration: Path | None = typer.Option(
        None, "--calibration", help="calibration.yaml (default: the one postproc used)."
    ),
    subject: Path | None = typer.Option(None, "--subject", help="Subject file (default: SESSION/subject.yaml)."),
    subject_from: str = typer.Option(
        "auto",
        "--subject-from",
        help="Body model: file (subject.yaml), reference (bone lengths from the reference skeleton of an imported session), depth (from depth alone), auto (the file, else an imported session's reference).",
    ),
    particles: str | None = typer.Option(
        None,
        "--particles",
        help="9 comma-separated counts (torso, r/l upper arm, r/l forearm, r/l thigh, r/l calf) or one torso count.",
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the filter's random numbers."),
    runs: int = typer.Option(1, "--runs", help="Repeat with seeds SEED..SEED+RUNS-1; metrics report the spread."),
    init: str = typer.Option(
        "truth", "--init", help="truth (thesis: first frame's ground truth) or auto (from detections)."
    ),
    thesis: bool = typer.Option(
        False,
        "--thesis",
        help="The thesis' filter configuration (zero-order dynamics, the thesis' three cues only: no coverage cue, no local refinement, the symmetric depth difference for hidden bone samples, no IK, no re-initialisation); the detector stays kinlab's (docs/tracker.md, Detection).",
    ),
    ik: bool = typer.Option(
        False,
        "--ik",
        help="IK proposals from detected hands/feet + reach-gated identification (beyond the thesis; helps fast motions, off by default).",
    ),
    velocity: bool = typer.Option(False, "--velocity", help="First-order (velocity) dynamics."),
    no_reinit: bool = typer.Option(False, "--no-reinit", help="Never re-initialise after a collapse."),
    elbow: bool = typer.Option(
        False,
        "--elbow",
        help="A hand detection may be the elbow (explicit cue; default: a hand only, as in the thesis).",
    ),
    stance: bool = typer.Option(
        False,
        "--stance",
        help="Stance-foot prior: a foot the depth shows standing on the floor stays put (tracker/stance.py; opt-in, docs/tracker.md, CMU motions).",
    ),
    hands: str = typer.Option(
        "shape",
        "--hands",
        help="The detector's hands the tracker uses: shape (geodesic extrema, default) or scored (the body-part forest's hands scored by tracker/hand_scorer.npz, used only near the tracked hands; ~5 ms a frame more).",
    ),
    max_frames: int | None = typer.Option(None, "--max-frames", help="Track only the first N depth frames."),
    static_background: bool = typer.Option(
        False,
        "--static-background/--no-static-background",
        help="Without a background clip (imported datasets): estimate the static scene from the sequence and remove it (tracker/staticbg.py; opt-in, docs/tracker.md).",
    ),
    video: bool = typer.Option(True, "--video/--no-video", help="Write report/overlay.mp4."),
    force: bool = typer.Option(False, "--force", help="Replace an existing tracking.mcap."),
    as_json: bool = typer.Option(False, "--json", help="Print metrics as JSON."),
) -> None:
    """Track the subject's full-body pose from depth (thesis ch. 6) and score it against ground truth."""
    from tracker import track_session
    from tracker.errors import TrackerError

    if hands not in ("shape", "scored"):
        raise TrackerError(f"--hands {hands!r}: use 'shape' or 'scored'")

    doc = track_session.run(
        session,
        calibration=calibration,
        subject=subject,
        particles=_particles(particles),
        seed=seed,
        runs=runs,
        init=init,
        thesis=thesis,
        ik=ik,
        velocity=velocity,
        no_reinit=no_reinit,
        elbow=elbow,
        stance=stance,
        max_frames=max_frames,
        video=video,
        progress=not as_json,
        force=force,
        subject_from=subject_from,
        static_background=static_background,
        detect_overrides=None if hands == "shape" else {"hand_source": hands},
    )
    if as_json:
        import json

        typer.echo(json.dumps({k: v for k, v in doc.items() if k not in ("ae",)}, indent=1))
        return
    typer.echo(track_session.summary(doc))


def evaluate_cmd(
    sessions: list[Path] = typer.Argument(..., help="Tracked session folders (or a dataset folder holding them)."),
    as_json: bool = typer.Option(False, "--json", help="Print the table as JSON."),
) -> None:
    """OAE of tracked sessions against ground truth, in the thesis' Table 6.3 layout (motions × subjects)."""
    from tracker import evaluate

    table = evaluate.evaluate(sessions)
    if as_json:
        import json

        typer.echo(json.dumps(table, indent=1))
        return
    typer.echo(evaluate.format_table(table))


def register(app: typer.Typer) -> None:
    app.command("track")(track_cmd)
    app.command("evaluate")(evaluate_cmd)
