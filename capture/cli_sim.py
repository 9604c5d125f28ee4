"""``kinlab sim …``: the virtual lab recorded through the real recorder.

These commands live in capture (not labsim) because they run the recorder; labsim
itself imports no stage package. Module-level imports stay light.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import cast

import typer


def register(app: typer.Typer) -> None:
    sim = typer.Typer(
        help="Virtual lab: simulate trials and calibration runs as real sessions (+ hidden truth/).",
        no_args_is_help=True,
    )

    @sim.command("trial")
    def trial_cmd(
        out: Path = typer.Argument(..., help="New session folder (e.g. S1_M02_T1)."),
        subject: str = typer.Option("S1", help="S1…S5, or a subject YAML file."),
        motion: str = typer.Option("M02", help="M1…M22, or amc:SKELETON.asf:MOTION.amc (CMU, 120 fps)."),
        trial: int = typer.Option(1, help="Trial number (changes the trial-to-trial variation)."),
        seed: int = typer.Option(0, help="Seed of everything random; same seed, same bytes."),
        seconds: float | None = typer.Option(None, help="Trial length (default: the motion's own length)."),
        mocap_format: str = typer.Option("trc", help="MOCAP export format: trc or c3d."),
        background: float = typer.Option(1.0, help="Seconds of empty-room background clip before the trial."),
        compression: str = typer.Option("zstd", help="zstd, lz4 or none."),
        device_serial: str | None = typer.Option(
            None,
            help="Serial of the virtual Kinect (its drift and, with "
            "--host, its stamp latency belong to it; default: the lab's).",
        ),
        host: str | None = typer.Option(None, help="Name of the virtual recording host (default: the lab's)."),
    ) -> None:
        """Simulate one trial: capture.mcap (via the recorder), mocap.trc|c3d, truth/."""
        from capture.simsession import simulate_trial

        rec = simulate_trial(
            out,
            subject=subject,
            motion=motion,
            trial=trial,
            seed=seed,
            seconds=seconds,
            mocap_format=mocap_format,
            background_s=background,
            compression=compression,
            world_options=_device_options(device_serial, host),
        )
        mocap = rec.mocap.name if rec.mocap is not None else "no MOCAP file"  # a trial always writes one
        print(f"kinlab sim trial: {rec.session}: {rec.capture.name}, {mocap}, truth/", file=sys.stderr)

    @sim.command("calibration")
    def calibration_cmd(
        out: Path = typer.Argument(..., help="New calibration folder (e.g. calib_sim)."),
        seed: int = typer.Option(0, help="Seed."),
        placements: int = typer.Option(4, help="Number of static board placements in the MOCAP volume."),
        views: int = typer.Option(24, help="Key poses of the waved board for intrinsics."),
        device_serial: str | None = typer.Option(None, help="Serial of the virtual Kinect (default: the lab's)."),
        host: str | None = typer.Option(None, help="Name of the virtual recording host (default: the lab's)."),
    ) -> None:
        """Simulate a calibration run: intrinsics/ and extrinsics/ sessions and board.yaml."""
        from capture.simsession import simulate_calibration

        out_ = simulate_calibration(
            out, seed=seed, placements=placements, views=views, world_options=_device_options(device_serial, host)
        )
        print(
            f"kinlab sim calibration: {out}: intrinsics/, extrinsics/ (+ mocap.trc), {cast(Path, out_['board']).name}",
            file=sys.stderr,
        )

    @sim.command("gesture")
    def gesture_cmd(
        out: Path = typer.Argument(..., help="New session folder (e.g. sync_2026-03-05)."),
        seed: int = typer.Option(0, help="Seed."),
        seconds: float = typer.Option(4.0, help="Length of the sweep of the board before the camera (1–60 s)."),
        device_serial: str | None = typer.Option(None, help="Serial of the virtual Kinect (default: the lab's)."),
        host: str | None = typer.Option(None, help="Name of the virtual recording host (default: the lab's)."),
    ) -> None:
        """Simulate a sync gesture: the board swept before the Kinect for a few seconds, MOCAP recording."""
        from capture.simsession import simulate_gesture

        rec = simulate_gesture(out, seed=seed, seconds=seconds, world_options=_device_options(device_serial, host))
        print(f"kinlab sim gesture: {rec.session}: capture.mcap, mocap.trc, board.yaml, truth/", file=sys.stderr)

    @sim.command("dataset")
    def dataset_cmd(
        out: Path = typer.Argument(..., help="Dataset folder (created; existing sessions are kept)."),
        subjects: str = typer.Option("S1,S2,S3,S4,S5", help="Comma-separated subjects."),
        motions: str = typer.Option(",".join(f"M{i}" for i in range(1, 23)), help="Comma-separated motions."),
        trials: int = typer.Option(3, help="Trials per subject and motion."),
        seed: int = typer.Option(0, help="Seed."),
        seconds: float | None = typer.Option(None, help="Trial length (default: each motion's own length)."),
        mocap_format: str = typer.Option("trc", help="trc or c3d."),
    ) -> None:
        """Simulate a calibration run and subjects × motions × trials trials."""
        from capture.errors import CaptureError
        from capture.simsession import simulate_dataset

        if trials < 1:
            raise CaptureError(f"--trials {trials}: need at least 1")
        subj = [s.strip() for s in subjects.split(",") if s.strip()]
        mots = [m.strip() for m in motions.split(",") if m.strip()]
        made = simulate_dataset(
            out, subjects=subj, motions=mots, trials=trials, seed=seed, seconds=seconds, mocap_format=mocap_format
        )
        print(f"kinlab sim dataset: {out}: {len(made)} sessions", file=sys.stderr)

    app.add_typer(sim, name="sim")


def _device_options(device_serial: str | None, host: str | None) -> dict[str, str]:
    """World options naming the virtual Kinect and recording host (only those given)."""
    return {k: v for k, v in (("device_serial", device_serial), ("host", host)) if v is not None}
