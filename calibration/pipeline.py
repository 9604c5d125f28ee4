"""One call per calibration step, as the CLI and ``kinlab demo`` run them (files in, files out).

``run_intrinsics(inputs, board_yaml, out_yaml, sequence=None, progress=None) -> IntrinsicsResult``
``run_extrinsics(session, board_yaml, out_yaml, intrinsics=None, mocap=None, method='rigid',
offset_mm=200.0, report_dir=None, progress=None) -> (ExtrinsicsResult, outputs dict)``

``progress`` is a callable ``(total_or_None, label) -> advance`` context factory or None
(the CLI passes a rich progress bar).
"""

from __future__ import annotations

from pathlib import Path

from calibration.errors import InputError
from capture.sessionfiles import CALIBRATION_MCAP
from capture.topics import CALIB_COLOR_INFO as CALIB_INFO_TOPIC
from capture.topics import TF_STATIC as CALIB_TF_TOPIC


def _no_progress(total, label, fn):
    return fn(None)


def run_intrinsics(
    inputs: list[Path],
    board_yaml: Path,
    out_yaml: Path,
    *,
    sequence: bool | None = None,
    max_views: int = 30,
    min_views: int = 6,
    max_edge_width_px: float = 4.0,
    progress=None,
):
    """Calibrate intrinsics from a session / image folder / images and write intrinsics.yaml."""
    from calibration.board import load_board
    from calibration.calibfile import intrinsics_dict, write_yaml
    from calibration.inputs import open_frames
    from calibration.intrinsics import calibrate_intrinsics

    b = load_board(board_yaml)
    src = open_frames(list(inputs))
    seq = (src.kind == "session") if sequence is None else sequence
    res = (progress or _no_progress)(
        src.count,
        "detecting",
        lambda adv: calibrate_intrinsics(
            src.open(),
            b,
            max_views=max_views,
            min_views=min_views,
            max_edge_width_px=max_edge_width_px,
            sequence=seq,
            progress=adv,
        ),
    )
    write_yaml(out_yaml, intrinsics_dict(res, ", ".join(map(str, inputs))))
    return res


def run_extrinsics(
    session: Path,
    board_yaml: Path,
    out_yaml: Path,
    *,
    intrinsics: Path | None = None,
    mocap: Path | None = None,
    method: str = "rigid",
    offset_mm: float = 200.0,
    report_dir: Path | None = None,
    progress=None,
    max_marker_rms_mm: float | None = None,
    max_reprojection_px: float | None = None,
):
    """Camera-to-World from a static-board run; writes calibration.yaml, report/ and (for a session) the .mcap beside -o.

    Returns (ExtrinsicsResult, {"calibration", "report_dir", "overlays", "report_json", "report_md", "mcap"}).
    """
    import yaml

    from calibration.board import load_board
    from calibration.calibfile import calibration_dict, write_yaml
    from calibration.camera import load_camera
    from calibration.extrinsics import calibrate_extrinsics, detect_all
    from calibration.inputs import open_frames
    from calibration.mocapfile import find_mocap, read_mocap
    from calibration.report import write_overlays, write_reports
    from calibration.solvers import METHODS

    session, out_yaml = Path(session), Path(out_yaml)
    if method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got '{method}'")
    if not offset_mm > 0:
        raise InputError(f"--virtual-offset-mm must be positive, got {offset_mm}")
    b = load_board(board_yaml)
    src = open_frames([session])
    base = src.session_dir or session.parent
    # every output goes where -o says (the .mcap beside calibration.yaml); the session's raw files are only read
    mcap_out = out_yaml.with_suffix(".mcap")
    raw = {Path(q).resolve() for q in (src.path, board_yaml, intrinsics, mocap) if q is not None}
    if src.kind == "session":
        from capture.sessionreader import resolve as session_file

        raw.add(session_file(src.path).resolve())
    for o in (out_yaml, mcap_out):
        if o.resolve() in raw:
            raise InputError(
                f"-o {out_yaml}: the output {o} would overwrite an input of this calibration; give another output name"
            )
    if intrinsics is None:
        cand = base / "intrinsics.yaml"
        if not cand.is_file():
            raise InputError(
                f"no --intrinsics given and no {cand}; run `kinlab calibrate intrinsics` on the "
                f"intrinsics run first and pass its output with --intrinsics"
            )
        intrinsics = cand
    cam = load_camera(intrinsics)
    if mocap is None:
        mocap = find_mocap(base)
    mo = read_mocap(mocap)
    corners, labels, _, first = (progress or _no_progress)(
        src.count, "detecting", lambda adv: detect_all(src.open(), b, cam, progress=adv)
    )
    res = calibrate_extrinsics(
        corners,
        labels,
        mo,
        b,
        cam,
        method=method,
        offset_mm=offset_mm,
        first_image=first,
        max_marker_rms_mm=max_marker_rms_mm,
        max_reprojection_px=max_reprojection_px,
    )
    intr_d = yaml.safe_load(Path(intrinsics).read_text()) or {}  # valid: load_camera read it
    intr_rms = intr_d.get("rms_px") if isinstance(intr_d, dict) else None
    intr_rms = intr_rms if isinstance(intr_rms, (int, float)) else None  # an informative figure only
    depth = {}
    if src.kind == "session":
        from calibration.depthcheck import session_depth_check

        depth = session_depth_check(src, res)
    from calibration.latency import latency_into, session_latency

    latency = session_latency(src, res, b, mocap) if src.kind == "session" else None
    write_yaml(
        out_yaml,
        latency_into(
            latency, calibration_dict(res, str(session), str(board_yaml), intr_rms, str(intrinsics), depth=depth)
        ),
    )
    rdir = Path(report_dir) if report_dir else out_yaml.parent / "report"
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
    jpath, mpath = write_reports(res, rdir, str(out_yaml), depth=depth)
    mcap = write_session_mcap(src, res, mcap_out) if src.kind == "session" else None
    return res, {
        "depth_check": depth,
        "calibration": out_yaml,
        "report_dir": rdir,
        "overlays": overlays,
        "report_json": jpath,
        "report_md": mpath,
        "mcap": mcap,
    }


def write_session_mcap(src, res, path: Path | None = None) -> Path:
    """``path`` (default: calibration.mcap beside the capture): CameraInfo + TFMessage (world -> colour camera, m).

    Written atomically; replaces an earlier one at the same place, as calibration.yaml is."""
    import numpy as np

    from capture import topics
    from capture.atomic import atomic_output
    from capture.sessionreader import SessionReader
    from capture.sessionwriter import SessionWriter

    path = Path(path) if path is not None else src.session_dir / CALIBRATION_MCAP
    with SessionReader(src.path) as r:
        tr = r.time_range
    stamp = int(tr[1]) if tr else 0
    fit = res.fit
    with atomic_output(path, force=True) as tmp, SessionWriter(tmp) as w:
        w.write_camera_info(
            CALIB_INFO_TOPIC,
            K=res.camera.K,
            D=res.camera.D,
            width=res.camera.width,
            height=res.camera.height,
            stamp_ns=stamp,
            log_time_ns=stamp,
        )
        w.write_transform(
            parent=topics.WORLD_FRAME,
            child=topics.COLOR_FRAME,
            R=fit.R,
            t_m=np.asarray(fit.t) / 1000.0,
            stamp_ns=stamp,
            log_time_ns=stamp,
            topic=CALIB_TF_TOPIC,
        )
    return path
