"""Small but real sessions for the tracker's CLI tests, written through capture's SessionWriter.

A session folder gets: capture.mcap (depth frames of the capsule renderer, a background clip,
session metadata), calibration.yaml (the renderer's camera, the calibration room's layout),
subject.yaml (post-processing's layout), groundtruth.mcap (JointSet on /groundtruth/joints).
Each can be left out or spoiled to test the tracker's bad-input handling.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import render
import synth
import yaml

from tracker import skeleton as sk

T0 = 1_700_000_000_000_000_000
DT = 33_333_333


def make(
    folder: Path,
    T: int = 12,
    depth: bool = True,
    calibration: bool = True,
    subject: bool = True,
    groundtruth: bool = True,
    empty_frames: tuple[int, ...] = (),
    gt_nan: tuple[tuple[int, int], ...] = (),
    motion: str = "M01",
    subj: str = "S1",
    dims: sk.BodyDims | None = None,
) -> Path:
    from capture import topics
    from capture.sessionwriter import SessionWriter

    dims = dims or sk.default_dims()
    folder.mkdir(parents=True, exist_ok=True)
    X = synth.arms_and_step(T)
    P = sk.forward_kinematics(X, dims)
    with SessionWriter(folder / "capture.mcap", fsync=False) as w:
        w.add_metadata("session", {"subject": subj, "motion": motion, "trial": "1"})
        bg = render.background()
        for i in range(3):
            w.write_image(
                topics.BG_DEPTH, bg, encoding="16UC1", stamp_ns=T0 + i * DT, log_time_ns=T0 + i * DT, sequence=i
            )
        if depth:
            for t in range(T):
                img = (
                    bg.copy() if t in empty_frames else render.render(P[t], noise_mm=2.0, rng=np.random.default_rng(t))
                )
                st = T0 + (10 + t) * DT
                w.write_image(topics.DEPTH, img, encoding="16UC1", stamp_ns=st, log_time_ns=st, sequence=100 + t)
    if calibration:
        from calibration.camera import CameraModel, camera_info_dict

        K = render.K
        d = camera_info_dict(CameraModel(640, 480, K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
        d.update(
            {
                "kinlab_calibration": 1,
                "method": "test",
                "board_id": "",
                "date": "",
                "T_world_camera": {"matrix": np.eye(4).tolist()},
            }
        )
        (folder / "calibration.yaml").write_text(yaml.safe_dump(d))
    if subject:
        doc = dims.to_yaml_doc()
        (folder / "subject.yaml").write_text(yaml.safe_dump(doc))
    if groundtruth:
        from capture import msgs
        from capture.sessionwriter import SessionWriter as W2

        JS = msgs.typestore().types["kinlab_msgs/msg/JointSet"]
        J = P[:, sk.EVAL_INDEX].copy()
        flags = np.zeros((T, 14), np.uint8)
        for t, j in gt_nan:
            J[t, j] = np.nan
            flags[t, j] = 2
        with W2(folder / "groundtruth.mcap", fsync=False) as w:
            w.add_metadata("postproc", {"calibration": str(folder / "calibration.yaml")})
            for t in range(T):
                st = T0 + (10 + t) * DT
                w.write(
                    "/groundtruth/joints",
                    "kinlab_msgs/msg/JointSet",
                    JS(
                        stamp_ns=st,
                        kinect_frame=100 + t,
                        mocap_frame=float(t),
                        frame_id="kinect_color_optical_frame",
                        names=list(sk.EVAL_JOINTS),
                        x=np.ascontiguousarray(J[t, :, 0]),
                        y=np.ascontiguousarray(J[t, :, 1]),
                        z=np.ascontiguousarray(J[t, :, 2]),
                        flags=flags[t],
                    ),
                    log_time_ns=st,
                    sequence=100 + t,
                )
    return folder
