"""``kinlab calibrate …``: board printout, intrinsics, Camera-to-World, check on a trial (thesis §6.4.1).

Heavy imports happen inside the commands so that ``kinlab --help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

CALIB_INFO_TOPIC = "/calibration/color/camera_info"
CALIB_TF_TOPIC = "/tf_static"


def _progress(total, what: str):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    class _FPS(TextColumn):
        def render(self, task):  # frames per second
            from rich.text import Text

            sp = task.finished_speed or task.speed
            return Text(f"{sp:.1f} fps" if sp else "")

    p = Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(), _FPS(""), TimeRemainingColumn(),
                 console=Console(stderr=True), transient=False)
    return p


def _run_with_progress(total, what, fn):
    prog = _progress(total, what)
    with prog:
        task = prog.add_task(what, total=total)
        return fn(lambda n=1: prog.advance(task, n))


def _echo(s: str) -> None:
    typer.echo(s)


def register(app: typer.Typer) -> None:
    sub = typer.Typer(help="Calibrate the Kinect colour camera and its pose in the MOCAP world (thesis §6.4.1).",
                      no_args_is_help=True)
    app.add_typer(sub, name="calibrate")

    @sub.command("board")
    def board_cmd(board: Path = typer.Argument(..., help="Board YAML."),
                  out: Path = typer.Option(..., "-o", "--out", help="Output .pdf or .png (printed at 1:1 scale)."),
                  dpi: int = typer.Option(150, help="Resolution of a PNG.")) -> None:
        """Print the board at scale with the marker positions marked."""
        from calibration.board import load_board
        from calibration.boardprint import print_board

        b = load_board(board)
        print_board(b, out, dpi)
        x0, y0, x1, y1 = b.extent
        _echo(f"wrote {out}: {x1 - x0:.0f} x {y1 - y0:.0f} mm, {len(b.marker_names)} markers; print at 100 % scale")

    @sub.command("intrinsics")
    def intrinsics_cmd(
        inputs: List[Path] = typer.Argument(..., help="Calibration session (folder or .mcap), image folder, or images."),
        board: Path = typer.Option(..., "--board", help="Board YAML."),
        out: Path = typer.Option(..., "-o", "--out", help="Output intrinsics.yaml (ROS camera_info + quality)."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON on stdout."),
        max_views: int = typer.Option(30, help="At most this many views enter the calibration."),
        min_views: int = typer.Option(6, help="Fewer usable views is an error."),
        max_edge_width: float = typer.Option(4.0, help="Reject views whose chessboard edges are wider (px): blur."),
        sequence: Optional[bool] = typer.Option(None, "--sequence/--no-sequence",
                                                help="Inputs are consecutive video frames: reject moving views "
                                                     "(default: on for a session, off for images)."),
    ) -> None:
        """Colour intrinsics from chessboard views (plumb_bob, k3 only if the data support it)."""
        import json

        from calibration.board import load_board
        from calibration.calibfile import intrinsics_dict, write_yaml
        from calibration.inputs import open_frames
        from calibration.intrinsics import calibrate_intrinsics

        b = load_board(board)
        src = open_frames(inputs)
        res = _run_with_progress(src.count, "detecting", lambda adv: calibrate_intrinsics(
            src.open(), b, max_views=max_views, min_views=min_views, max_edge_width_px=max_edge_width,
            sequence=(src.kind == "session") if sequence is None else sequence, progress=adv))
        d = intrinsics_dict(res, ", ".join(map(str, inputs)))
        write_yaml(out, d)
        if json_out:
            _echo(json.dumps({k: d[k] for k in ("image_width", "image_height", "camera_matrix", "distortion_coefficients",
                                                "rms_px", "views_used", "k3_estimated", "coverage", "warnings")}))
        else:
            c = res.camera
            _echo(f"wrote {out}: fx {c.fx:.2f} fy {c.fy:.2f} cx {c.cx:.2f} cy {c.cy:.2f} px, "
                  f"RMS {res.rms_px:.3f} px over {res.n_used} views")
            for v in res.views:
                if v.status == "dropped":
                    _echo(f"  dropped {v.label}: {v.reason}")
            for w in res.warnings:
                _echo(f"  warning: {w}")

    @sub.command("extrinsics")
    def extrinsics_cmd(
        session: Path = typer.Argument(..., help="Calibration session (folder with capture.mcap, or .mcap), or a folder of PNG frames."),
        board: Path = typer.Option(..., "--board", help="Board YAML."),
        out: Path = typer.Option(..., "-o", "--out", help="Output calibration.yaml."),
        intrinsics: Optional[Path] = typer.Option(None, "--intrinsics", help="intrinsics.yaml (default: beside the session)."),
        mocap: Optional[Path] = typer.Option(None, "--mocap", help="MOCAP export of the run (default: mocap.trc/.c3d beside the session)."),
        method: str = typer.Option("rigid", help="Solver whose T_world_camera is written: rigid | virtual_lstsq."),
        virtual_offset_mm: float = typer.Option(200.0, help="Displacement of the thesis' virtual markers along the board normal."),
        report_dir: Optional[Path] = typer.Option(None, help="Where overlays and reports go (default: report/ beside the output)."),
        json_out: bool = typer.Option(False, "--json", help="Print the solver summary as JSON on stdout."),
    ) -> None:
        """Camera-to-World from the board at static placements (both solvers side by side)."""
        import json

        from calibration.board import load_board
        from calibration.calibfile import calibration_dict, write_yaml
        from calibration.camera import load_camera
        from calibration.errors import InputError
        from calibration.extrinsics import METHODS, calibrate_extrinsics, detect_all
        from calibration.inputs import open_frames
        from calibration.mocapfile import read_mocap
        from calibration.report import summary, write_overlays, write_reports

        if method not in METHODS:
            raise InputError(f"--method must be one of {', '.join(METHODS)}, got '{method}'")
        if not virtual_offset_mm > 0:
            raise InputError(f"--virtual-offset-mm must be positive, got {virtual_offset_mm}")
        b = load_board(board)
        src = open_frames([session])
        base = src.session_dir or session.parent
        if src.kind == "session" and (base / "calibration.mcap").exists():
            raise InputError(f"{base / 'calibration.mcap'} already exists; kinlab never overwrites a session file — "
                             f"move it away to recalibrate")
        if intrinsics is None:
            cand = base / "intrinsics.yaml"
            if not cand.is_file():
                raise InputError(f"no --intrinsics given and no {cand}; run `kinlab calibrate intrinsics` on the "
                                 f"intrinsics run first and pass its output with --intrinsics")
            intrinsics = cand
        cam = load_camera(intrinsics)
        if mocap is None:
            for name in ("mocap.trc", "mocap.c3d"):
                if (base / name).is_file():
                    mocap = base / name
                    break
            else:
                raise InputError(f"no --mocap given and no mocap.trc / mocap.c3d in {base}; pass the MOCAP export with --mocap")
        mo = read_mocap(mocap)
        corners, labels, size, first = _run_with_progress(
            src.count, "detecting", lambda adv: detect_all(src.open(), b, cam, progress=adv))
        res = calibrate_extrinsics(corners, labels, mo, b, cam, method=method, offset_mm=virtual_offset_mm,
                                   first_image=first)
        import yaml

        intr_d = yaml.safe_load(Path(intrinsics).read_text()) or {}
        d = calibration_dict(res, str(session), str(board), intr_d.get("rms_px"), str(intrinsics))
        write_yaml(out, d)
        rdir = report_dir or (out.parent / "report")
        want = {p.frames[0] + (p.frames[1] - p.frames[0]) // 2: p.index for p in res.placements}
        images = {}
        it = src.open()
        try:
            for i, (_, img) in enumerate(it):
                if i in want:
                    images[want[i]] = img
                if len(images) == len(want):
                    break
        finally:
            it.close()
        overlays = write_overlays(res, images, rdir)
        jpath, mpath = write_reports(res, rdir, str(out))
        extra = ""
        if src.kind == "session":
            extra = _write_session_mcap(src, res)
        if json_out:
            _echo(json.dumps(summary(res)))
        else:
            _echo(f"wrote {out} ({res.method}), {len(overlays)} overlays and reports in {rdir}{extra}")
            for m, r in res.solvers.items():
                loo = "n/a" if r.loo_rms_mm is None else f"{max(r.loo_rms_mm):.2f}"
                _echo(f"  {m:14s} marker RMS {r.residual_rms_mm:8.2f} mm  reprojection {r.reprojection_rms_px:8.3f} px  "
                      f"leave-one-out max {loo} mm  {r.note}")
            for w in res.warnings:
                _echo(f"  warning: {w}")

    @sub.command("check")
    def check_cmd(
        calibration: Path = typer.Argument(..., help="calibration.yaml"),
        trial: Path = typer.Argument(..., help="Trial session (folder with capture.mcap and mocap.trc)."),
        mocap: Optional[Path] = typer.Option(None, "--mocap", help="MOCAP export (default: mocap.trc/.c3d in the trial)."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Output folder (default: TRIAL/report/calibration_check)."),
        frames: int = typer.Option(6, help="Number of frames to overlay, spread over the trial."),
        mocap_offset_s: float = typer.Option(0.0, help="MOCAP time of the first colour frame (s); clock alignment is postproc's."),
    ) -> None:
        """Project the trial's MOCAP markers into its colour frames with the calibration (overlay PNGs)."""
        from calibration.check import check_trial

        paths, stats = check_trial(calibration, trial, mocap, out, frames, mocap_offset_s)
        _echo(f"wrote {len(paths)} overlays to {paths[0].parent if paths else out}: {stats}")


def _write_session_mcap(src, res) -> str:
    """calibration.mcap beside the capture: CameraInfo + TFMessage (world -> colour camera)."""
    import numpy as np

    from calibration.errors import InputError

    try:
        from capture import topics
        from capture.session import SessionReader, SessionWriter
    except ImportError:
        return ""
    path = src.session_dir / "calibration.mcap"
    if path.exists():
        raise InputError(f"{path} already exists; kinlab never overwrites a session file — move it away to recalibrate")
    with SessionReader(src.path) as r:
        tr = r.time_range
    stamp = int(tr[1]) if tr else 0
    fit = res.fit
    with SessionWriter(path) as w:
        w.write_camera_info(CALIB_INFO_TOPIC, K=res.camera.K, D=res.camera.D, width=res.camera.width,
                            height=res.camera.height, stamp_ns=stamp, log_time_ns=stamp)
        w.write_transform(parent=topics.WORLD_FRAME, child=topics.COLOR_FRAME, R=fit.R, t_m=np.asarray(fit.t) / 1000.0,
                          stamp_ns=stamp, log_time_ns=stamp, topic=CALIB_TF_TOPIC)
    return f", and {path}"
