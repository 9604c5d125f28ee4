"""``kinlab demo OUT``: the whole pipeline on the built-in virtual lab, stage by stage.

1. a simulated calibration run (board waved for intrinsics, then placed in the
   MOCAP volume), recorded through the real recorder;
2. one simulated trial (S1, M02, with a background clip and the MOCAP link);
3. ``kinlab info`` of the trial;
4. ``kinlab calibrate intrinsics`` and ``extrinsics`` (+ error against the truth);
5. ``kinlab postproc`` (+ ground-truth error against the truth);
6. ``kinlab track`` (+ OAE, JAE, fps).

Each stage runs the same command a user types. A stage whose command does not
exist in this build is reported as not available. Only this demo (and the
benchmarks) read ``truth/``, to say how far each stage is from it.
"""

from __future__ import annotations

import json
import shlex
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from capture import sessionfiles as sf

DEMO_SUBJECT, DEMO_MOTION, DEMO_SECONDS = "S1", "M02", 8.0


def _commands(app: typer.Typer) -> set[str]:
    names = {c.name or getattr(c.callback, "__name__", "") for c in app.registered_commands}  # callback: set by typer
    names |= {g.name for g in app.registered_groups}
    return names


def _run(console: Console, app: typer.Typer, args: list[str]) -> float:
    """Run one kinlab command of ``app`` in-process, as a user would type it; returns seconds taken."""
    console.print(f"[bold cyan]$ kinlab {' '.join(shlex.quote(a) for a in args)}[/]")
    t0 = time.perf_counter()
    app(args=args, prog_name="kinlab", standalone_mode=False)
    return time.perf_counter() - t0


def run(out: Path, app: typer.Typer) -> None:
    """The demo into ``out``, every stage through ``app`` (the ``kinlab`` command tree)."""
    from kinlab import truth_eval

    console = Console(stderr=True)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    have = _commands(app)
    calib = out / "calib_sim"
    trial = out / f"{DEMO_SUBJECT}_{DEMO_MOTION}_T1"
    summary: list[tuple[str, str, str]] = []
    t_all = time.perf_counter()

    def stage(title: str) -> None:
        console.rule(f"[bold]{title}")

    stage("1/6 virtual lab: calibration run")
    if (calib / "extrinsics" / sf.CAPTURE).exists():
        console.print(f"{calib} exists, kept")
        dt = 0.0
    else:
        dt = _run(console, app, ["sim", "calibration", str(calib), "--placements", "4", "--views", "16", "--seed", "1"])
    summary.append(("sim calibration", f"{dt:.0f} s", f"{calib}/intrinsics, {calib}/extrinsics, board.yaml"))

    stage("2/6 virtual lab: one trial")
    if (trial / sf.CAPTURE).exists():
        console.print(f"{trial} exists, kept")
        dt = 0.0
    else:
        dt = _run(
            console,
            app,
            [
                "sim",
                "trial",
                str(trial),
                "--subject",
                DEMO_SUBJECT,
                "--motion",
                DEMO_MOTION,
                "--seconds",
                str(DEMO_SECONDS),
                "--background",
                "1",
                "--seed",
                "1",
            ],
        )
    summary.append(("sim trial", f"{dt:.0f} s", f"{trial}: capture.mcap, mocap.trc"))

    stage("3/6 kinlab info")
    _run(console, app, ["info", str(trial)])

    stage("4/6 calibration")
    cal_yaml = calib / sf.CALIBRATION_YAML
    if "calibrate" not in have:
        console.print("[yellow]calibration is not available in this build yet[/]")
        summary.append(("calibrate", "-", "not available yet"))
    else:
        intr = calib / "intrinsics.yaml"
        dt = 0.0
        if not intr.exists():
            dt += _run(
                console,
                app,
                [
                    "calibrate",
                    "intrinsics",
                    str(calib / "intrinsics"),
                    "--board",
                    str(calib / "board.yaml"),
                    "-o",
                    str(intr),
                ],
            )
        if not cal_yaml.exists():
            dt += _run(
                console,
                app,
                [
                    "calibrate",
                    "extrinsics",
                    str(calib / "extrinsics"),
                    "--board",
                    str(calib / "board.yaml"),
                    "--intrinsics",
                    str(intr),
                    "-o",
                    str(cal_yaml),
                ],
            )
        e = truth_eval.calibration_errors(cal_yaml, calib / "extrinsics" / "truth" / "calibration_truth.json")
        console.print(
            f"against the truth: rotation {e['rotation_deg']:.3f} deg, translation {e['translation_mm']:.2f} mm, "
            f"fx {e['fx_px']:+.2f} fy {e['fy_px']:+.2f} cx {e['cx_px']:+.2f} cy {e['cy_px']:+.2f} px"
        )
        summary.append(
            (
                "calibrate",
                f"{dt:.0f} s",
                f"T_world_camera error {e['rotation_deg']:.3f} deg / {e['translation_mm']:.2f} mm",
            )
        )

    stage("5/6 MOCAP post-processing")
    if "postproc" not in have or not cal_yaml.exists():
        why = "not available yet" if "postproc" not in have else "needs the calibration"
        console.print(f"[yellow]post-processing: {why}[/]")
        summary.append(("postproc", "-", why))
    else:
        dt = 0.0
        if not (trial / sf.GROUNDTRUTH).exists():
            dt = _run(console, app, ["postproc", str(trial), "--calibration", str(cal_yaml)])
        g = truth_eval.groundtruth_errors(trial)
        text = f"joints at Kinect times: RMS {g['joint_rms_mm']:.2f} mm vs truth over {g['frames']} frames"
        try:
            c = truth_eval.clock_errors(trial, trial / "report" / "quality.json")
            text += "; " + ", ".join(f"{k} {v:+.3f}" for k, v in c.items())
        except (KeyError, FileNotFoundError, json.JSONDecodeError):
            pass
        console.print(f"against the truth: {text}")
        summary.append(("postproc", f"{dt:.0f} s", text))

    stage("6/6 tracking")
    if "track" not in have or not (trial / sf.GROUNDTRUTH).exists():
        why = "not available yet" if "track" not in have else "needs the ground truth"
        console.print(f"[yellow]tracking: {why}[/]")
        summary.append(("track", "-", why))
    else:
        dt = _run(console, app, ["track", str(trial), "--seed", "1"])
        m = json.loads((trial / "report" / "metrics.json").read_text())
        still = (
            "" if m.get("oae_still") is None else f"; still pose (first estimate held) {100 * m['oae_still']:.1f} cm"
        )
        text = (
            f"OAE {100 * m['oae']:.1f} cm{still} (thesis: 10.7 cm over its 110 real videos), "
            f"{100 * m['within_10cm']:.0f} % of joints within 10 cm, {m['fps']:.1f} frames/s"
        )
        summary.append(("track", f"{dt:.0f} s", text))

    table = Table(title=f"kinlab demo — {out} ({time.perf_counter() - t_all:.0f} s)")
    for col in ("stage", "time", "result"):
        table.add_column(col)
    for row in summary:
        table.add_row(*row)
    console.print(table)
