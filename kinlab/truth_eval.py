"""Scoring stage outputs against the virtual lab's hidden truth — for the demo and benchmarks only.

No stage imports this module: stages never see ``truth/`` (ARCHITECTURE.md).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def calibration_errors(calibration_yaml: Path, truth_json: Path) -> dict[str, float]:
    """Rotation (deg) and translation (mm) error of T_world_camera, and intrinsics errors (px)."""
    from calibration.calibfile import load_calibration

    cal = load_calibration(calibration_yaml)
    t = json.loads(Path(truth_json).read_text())
    T = np.asarray(t.get("T_world_camera", t.get("T_world_camera_mm")), float)
    dR = cal.R_world_camera.T @ T[:3, :3]
    ang = float(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))))
    dt = float(np.linalg.norm(cal.t_world_camera_mm - T[:3, 3]))
    K = np.asarray(cal.camera.K, float)
    ti = t["intrinsics"]
    return {
        "rotation_deg": ang,
        "translation_mm": dt,
        "fx_px": float(K[0, 0] - ti["fx"]),
        "fy_px": float(K[1, 1] - ti["fy"]),
        "cx_px": float(K[0, 2] - ti["cx"]),
        "cy_px": float(K[1, 2] - ti["cy"]),
        "marker_rms_mm": float(cal.marker_rms_mm),
    }


def joint_errors(session: Path) -> tuple[np.ndarray, int, int]:
    """Errors (mm) of postproc's joints at Kinect times against the true joints, where postproc says 'measured'.

    Returns (errors (M,) mm, frames compared, joint samples compared (frames × 14)).
    """
    from capture import sessionfiles, topics
    from capture.sessionreader import SessionReader

    truth = np.load(Path(session) / "truth" / "kinect_joints.npz")
    true_by_frame = {int(f): j for f, j in zip(truth["frame_index"], truth["joints_camera_mm"])}
    err = []
    frames = samples = 0
    with SessionReader(session, sessionfiles.GROUNDTRUTH) as r:
        for m in r.iter_messages([topics.GT_JOINTS]):
            g = m.msg
            tj = true_by_frame.get(int(g.kinect_frame))
            if tj is None:
                continue
            est = np.stack([g.x, g.y, g.z], axis=-1) * 1000.0
            ok = (np.asarray(g.flags) == 0) & np.isfinite(est).all(1) & np.isfinite(tj).all(1)
            frames += 1
            samples += len(ok)
            if ok.any():
                err.append(np.linalg.norm(est[ok] - tj[ok], axis=1))
    return (np.concatenate(err) if err else np.array([np.nan])), frames, samples


def groundtruth_errors(session: Path) -> dict[str, float]:
    """RMS and max (mm) of :func:`joint_errors`."""
    e, n, _ = joint_errors(session)
    return {"frames": n, "joint_rms_mm": float(np.sqrt(np.nanmean(e**2))), "joint_max_mm": float(np.nanmax(e))}


def clock_errors(session: Path, quality_json: Path) -> dict[str, float]:
    """MOCAP clock fits of postproc (report/quality.json) against the true MOCAP clock.

    Offset errors compare the host time each method assigns to the first MOCAP
    frame with its true exposure time (ms): the final base clock, the lower
    envelope of the sync events, and the thesis' first-frame method.
    """
    t = json.loads((Path(session) / "truth" / "truth.json").read_text())["mocap_clock"]
    clk = json.loads(Path(quality_json).read_text())["clock"]
    true_first = t["first_frame_host_ns"]
    out = {}
    for key, name in (
        ("first_frame_host_ns", "offset_error_ms"),
        ("first_frame_host_ns_envelope", "envelope_error_ms"),
        ("first_frame_host_ns_firstframe", "first_frame_method_error_ms"),
    ):
        if key in clk:
            out[name] = (clk[key] - true_first) / 1e6
    out["drift_error_ppm"] = float(clk["drift_ppm"] - t["drift_ppm"])
    return out
