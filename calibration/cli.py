"""``kinlab calibrate …``: board printout, intrinsics, Camera-to-World, check on a trial (thesis §6.4.1).

Heavy imports happen inside the commands so that ``kinlab --help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path

import typer


def _progress(total, what: str):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    class _FPS(TextColumn):
        def render(self, task):  # frames per second
            from rich.text import Text

            sp = task.finished_speed or task.speed
            return Text(f"{sp:.1f} fps" if sp else "")

    p = Progress(
        TextColumn(what),
        BarColumn(),
        MofNCompleteColumn(),
        _FPS(""),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )
    return p


def _run_with_progress(total, what, fn):
    prog = _progress(total, what)
    with prog:
        task = prog.add_task(what, total=total)
        return fn(lambda n=1: prog.advance(task, n))


def _echo(s: str) -> None:
    typer.echo(s)


def register(app: typer.Typer) -> None:
    sub = typer.Typer(
        help="Calibrate the Kinect colour camera and its pose in the MOCAP world (thesis §6.4.1).", no_args_is_help=True
    )
    app.add_typer(sub, name="calibrate")

    @sub.command("board")
    def board_cmd(
        board: Path = typer.Argument(..., help="Board YAML."),
        out: Path = typer.Option(..., "-o", "--out", help="Output .pdf or .png (printed at 1:1 scale)."),
        dpi: int = typer.Option(150, help="Resolution of a PNG."),
    ) -> None:
        """Print the board at scale with the marker positions marked."""
        from calibration.board import load_board
        from calibration.boardprint import print_board

        b = load_board(board)
        print_board(b, out, dpi)
        x0, y0, x1, y1 = b.extent
        _echo(f"wrote {out}: {x1 - x0:.0f} x {y1 - y0:.0f} mm, {len(b.marker_names)} markers; print at 100 % scale")

    @sub.command("intrinsics")
    def intrinsics_cmd(
        inputs: list[Path] = typer.Argument(
            ..., help="Calibration session (folder or .mcap), image folder, or images."
        ),
        board: Path = typer.Option(..., "--board", help="Board YAML."),
        out: Path = typer.Option(..., "-o", "--out", help="Output intrinsics.yaml (ROS camera_info + quality)."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON on stdout."),
        max_views: int = typer.Option(30, help="At most this many views enter the calibration."),
        min_views: int = typer.Option(6, help="Fewer usable views is an error."),
        max_edge_width: float = typer.Option(4.0, help="Reject views whose chessboard edges are wider (px): blur."),
        sequence: bool | None = typer.Option(
            None,
            "--sequence/--no-sequence",
            help="Inputs are consecutive video frames: reject moving views "
            "(default: on for a session, off for images).",
        ),
    ) -> None:
        """Colour intrinsics from chessboard views (plumb_bob, k3 only if the data support it)."""
        import json

        import yaml

        from calibration.pipeline import run_intrinsics

        res = run_intrinsics(
            inputs,
            board,
            out,
            sequence=sequence,
            max_views=max_views,
            min_views=min_views,
            max_edge_width_px=max_edge_width,
            progress=_run_with_progress,
        )
        d = yaml.safe_load(out.read_text())
        if json_out:
            _echo(
                json.dumps(
                    {
                        k: d[k]
                        for k in (
                            "image_width",
                            "image_height",
                            "camera_matrix",
                            "distortion_coefficients",
                            "rms_px",
                            "views_used",
                            "k3_estimated",
                            "coverage",
                            "warnings",
                        )
                    }
                )
            )
        else:
            c = res.camera
            _echo(
                f"wrote {out}: fx {c.fx:.2f} fy {c.fy:.2f} cx {c.cx:.2f} cy {c.cy:.2f} px, "
                f"RMS {res.rms_px:.3f} px over {res.n_used} views"
            )
            for v in res.views:
                if v.status == "dropped":
                    _echo(f"  dropped {v.label}: {v.reason}")
            for w in res.warnings:
                _echo(f"  warning: {w}")

    @sub.command("extrinsics")
    def extrinsics_cmd(
        session: Path = typer.Argument(
            ..., help="Calibration session (folder with capture.mcap, or .mcap), or a folder of PNG frames."
        ),
        board: Path = typer.Option(..., "--board", help="Board YAML."),
        out: Path = typer.Option(..., "-o", "--out", help="Output calibration.yaml."),
        intrinsics: Path | None = typer.Option(
            None, "--intrinsics", help="intrinsics.yaml (default: beside the session)."
        ),
        mocap: Path | None = typer.Option(
            None, "--mocap", help="MOCAP export of the run (default: mocap.trc/.c3d beside the session)."
        ),
        method: str = typer.Option(
            "rigid", help="Solver whose T_world_camera is written: rigid | virtual_lstsq | corner_pnp."
        ),
        virtual_offset_mm: float = typer.Option(
            200.0, help="Displacement of the thesis' virtual markers along the board normal."
        ),
        report_dir: Path | None = typer.Option(
            None, help="Where overlays and reports go (default: report/ beside the output)."
        ),
        json_out: bool = typer.Option(False, "--json", help="Print the solver summary as JSON on stdout."),
        max_marker_rms: float = typer.Option(
            15.0,
            "--max-marker-rms",
            help="Stop (exit 2, nothing written) when the solver's marker RMS "
            "exceeds this (mm); a good run gives about 1 mm.",
        ),
        max_reprojection: float = typer.Option(
            4.0,
            "--max-reprojection",
            help="Stop when the MOCAP markers reproject worse than this (RMS px); a good run gives well under 0.5 px.",
        ),
    ) -> None:
        """Camera-to-World from the board at static placements (both solvers side by side)."""
        import json

        from calibration.pipeline import run_extrinsics
        from calibration.report import summary

        res, outs = run_extrinsics(
            session,
            board,
            out,
            intrinsics=intrinsics,
            mocap=mocap,
            method=method,
            offset_mm=virtual_offset_mm,
            report_dir=report_dir,
            progress=_run_with_progress,
            max_marker_rms_mm=max_marker_rms,
            max_reprojection_px=max_reprojection,
        )
        rdir, overlays = outs["report_dir"], outs["overlays"]
        extra = f", and {outs['mcap']}" if outs["mcap"] else ""
        if json_out:
            _echo(json.dumps(summary(res)))
        else:
            _echo(f"wrote {out} ({res.method}), {len(overlays)} overlays and reports in {rdir}{extra}")
            for m, r in res.solvers.items():
                loo = "n/a" if r.loo_rms_mm is None else f"{max(r.loo_rms_mm):.2f}"
                _echo(
                    f"  {m:14s} marker RMS {r.residual_rms_mm:8.2f} mm  reprojection {r.reprojection_rms_px:8.3f} px  "
                    f"leave-one-out max {loo} mm  {r.note}"
                )
            for w in res.warnings:
                _echo(f"  warning: {w}")

    @sub.command("latency")
    def latency_cmd(
        session: Path = typer.Argument(
            ..., help="Sync-gesture session (folder with capture.mcap, recorded with the MOCAP link)."
        ),
        calibration: Path = typer.Option(
            ..., "--calibration", help="calibration.yaml of this set-up (camera, T_world_camera)."
        ),
        board: Path = typer.Option(..., "--board", help="Board YAML of the swept board (its marker height)."),
        out: Path = typer.Option(
            ..., "-o", "--out", help="Output latency.yaml (give it to `kinlab postproc --latency`)."
        ),
        mocap: Path | None = typer.Option(
            None, "--mocap", help="MOCAP export (default: mocap.trc/.c3d beside the session)."
        ),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON on stdout."),
    ) -> None:
        """The Kinect's stamp latency from a sync gesture (the board swept before the camera for a few seconds)."""
        import json

        import numpy as np

        from calibration.board import load_board
        from calibration.calibfile import load_calibration
        from calibration.errors import InputError
        from calibration.latency import measure_session, write_latency_yaml

        if out.exists():
            raise InputError(f"{out} already exists; kinlab never overwrites it — give another -o")
        cal = load_calibration(calibration)
        b = load_board(board)
        lat = measure_session(
            session,
            cal.camera,
            np.asarray(cal.R_world_camera),
            np.asarray(cal.t_world_camera_mm),
            float(b.marker_height_mm),
            mocap=mocap,
            method="sync-gesture",
        )
        if not lat.determined:
            raise InputError(f"{session}: Kinect stamp latency {lat.reason}; nothing written")
        write_latency_yaml(out, lat)
        if json_out:
            _echo(json.dumps(lat.to_dict()))
        else:
            _echo(
                f"wrote {out}: Kinect stamp latency {lat.value_ms:.2f} ± {lat.sigma_ms:.2f} ms over {lat.n_frames} "
                f"frames with the board moving (halves {lat.halves_ms[0]:+.2f} / {lat.halves_ms[1]:+.2f} ms; "
                f"device {lat.device_serial or '?'} on {lat.host or '?'})"
            )

    @sub.command("check")
    def check_cmd(
        calibration: Path = typer.Argument(..., help="calibration.yaml"),
        trial: Path = typer.Argument(..., help="Trial session (folder with capture.mcap and mocap.trc)."),
        mocap: Path | None = typer.Option(None, "--mocap", help="MOCAP export (default: mocap.trc/.c3d in the trial)."),
        out: Path | None = typer.Option(
            None, "-o", "--out", help="Output folder (default: TRIAL/report/calibration_check)."
        ),
        frames: int = typer.Option(6, help="Number of frames to overlay, spread over the trial."),
        mocap_offset_s: float = typer.Option(
            0.0, help="MOCAP time of the first colour frame (s); clock alignment is postproc's."
        ),
    ) -> None:
        """Project the trial's MOCAP markers into its colour frames with the calibration (overlay PNGs)."""
        from calibration.check import check_trial

        paths, stats = check_trial(calibration, trial, mocap, out, frames, mocap_offset_s)
        _echo(f"wrote {len(paths)} overlays to {paths[0].parent if paths else out}: {stats}")
