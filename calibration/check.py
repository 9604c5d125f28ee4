"""``kinlab calibrate check``: the thesis' validation by eye on a trial — MOCAP markers projected into colour frames.

The MOCAP sample shown with colour frame i is the one at ``i / 30 s + mocap_offset_s``
on the MOCAP clock (nominal Kinect rate; proper clock alignment is postproc's, which
calibration may not import); for a check by eye a frame or two of offset is harmless.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calibration.calibfile import load_calibration
from calibration.errors import InputError
from calibration.inputs import open_frames
from calibration.mocapfile import find_mocap, read_mocap


def check_trial(
    calib_path: Path, trial: Path, mocap: Path | None, out: Path | None, n_frames: int = 6, mocap_offset_s: float = 0.0
) -> tuple[list[Path], str]:
    import cv2

    cal = load_calibration(calib_path)
    src = open_frames([trial])
    base = src.session_dir or trial
    if mocap is None:
        mocap = find_mocap(base)
    mo = read_mocap(mocap)
    total = src.count or 0
    if total <= 0:
        raise InputError(f"{trial}: no colour frames to check")
    pick = set(np.linspace(0, total - 1, min(n_frames, total)).round().astype(int).tolist())
    out = out or (base / "report" / "calibration_check")
    out.mkdir(parents=True, exist_ok=True)
    paths, inside, shown = [], 0, 0
    for i, (label, img) in enumerate(src.open()):
        if i == 0:
            cal.camera.check_size(img.shape[1], img.shape[0], f"{trial} {label}")
        if i not in pick:
            continue
        t = i / 30.0 + mocap_offset_s
        j = int(round(t * mo.rate_hz))
        if not 0 <= j < len(mo.positions):
            continue
        P = mo.positions[j]
        P = P[np.isfinite(P).all(axis=1)]
        uv = cal.camera.project(cal.world_to_camera(P))
        bgr = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2BGR)
        for u, v in uv:
            if np.isfinite(u) and 0 <= u < img.shape[1] and 0 <= v < img.shape[0]:
                inside += 1
                cv2.drawMarker(bgr, (int(round(u)), int(round(v))), (0, 255, 0), cv2.MARKER_CROSS, 9, 1, cv2.LINE_AA)
        shown += len(P)
        cv2.putText(
            bgr,
            f"{label}: MOCAP sample {j + 1}, {len(P)} markers",
            (8, 18),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
        p = out / f"check_{i:05d}.png"
        cv2.imwrite(str(p), bgr)
        paths.append(p)
    return paths, f"{inside} of {shown} projected markers fall inside the image"
