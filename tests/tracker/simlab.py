"""Helpers for tests and benchmarks on virtual-lab trials (they may read ``truth/``; stages never do).

``calibration_from_truth`` writes a calibration.yaml in the calibration room's layout from the
virtual lab's true camera (so tracker tests do not depend on the calibration stage's accuracy).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def calibration_from_truth(session: Path, out: Path) -> Path:
    import yaml

    from calibration.camera import CameraModel, camera_info_dict

    t = json.loads((Path(session) / "truth" / "truth.json").read_text())
    i = t["intrinsics"]
    cam = CameraModel(
        int(i["width"]),
        int(i["height"]),
        float(i["fx"]),
        float(i["fy"]),
        float(i["cx"]),
        float(i["cy"]),
        tuple(float(v) for v in i["dist_k1_k2_p1_p2_k3"]),
    )
    d = camera_info_dict(cam)
    d.update(
        {
            "kinlab_calibration": 1,
            "method": "truth",
            "board_id": "",
            "date": "",
            "T_world_camera": {"matrix": [[float(v) for v in row] for row in t["T_world_camera_mm"]]},
        }
    )
    out.write_text(yaml.safe_dump(d, sort_keys=False))
    return out


def truth_joints(session: Path) -> tuple[np.ndarray, np.ndarray]:
    """(frame_index (T,), joints_camera (T, 14, 3) metres) of the virtual lab's truth."""
    z = np.load(Path(session) / "truth" / "kinect_joints.npz")
    return z["frame_index"], z["joints_camera_mm"] / 1000.0


def subject_from_truth(session: Path, out: Path) -> Path:
    """A subject file (postproc's layout, mm) from the virtual subject's true body (tests/bench only).

    Bone lengths: medians of the true joint distances; depth suppression: the subject's joint radii.
    """
    import yaml

    t = json.loads((Path(session) / "truth" / "truth.json").read_text())
    sub = t["subject"]
    _, J = truth_joints(session)
    names = t["joint_order"]
    ix = {n: i for i, n in enumerate(names)}
    P = 0.5 * (J[:, ix["RH"]] + J[:, ix["LH"]])
    bones = {}
    for a, b in (
        ("P", "RH"),
        ("P", "LH"),
        ("P", "N"),
        ("N", "H"),
        ("N", "RS"),
        ("N", "LS"),
        ("RS", "RE"),
        ("RE", "RW"),
        ("LS", "LE"),
        ("LE", "LW"),
        ("RH", "RK"),
        ("RK", "RA"),
        ("LH", "LK"),
        ("LK", "LA"),
    ):
        pa = P if a == "P" else J[:, ix[a]]
        L = np.linalg.norm(pa - J[:, ix[b]], axis=1)
        bones[f"{a}-{b}"] = {"length": round(float(np.nanmedian(L)) * 1000, 2)}
    r = {
        "H": sub["head_z"],
        "N": sub["neck_r"],
        "RS": sub["shoulder_r"],
        "LS": sub["shoulder_r"],
        "RE": sub["elbow_r"],
        "LE": sub["elbow_r"],
        "RW": sub["wrist_r"],
        "LW": sub["wrist_r"],
        "RH": sub["pelvis_y"],
        "LH": sub["pelvis_y"],
        "RK": sub["knee_r"],
        "LK": sub["knee_r"],
        "RA": sub["ankle_r"],
        "LA": sub["ankle_r"],
    }
    doc = {
        "kinlab_subject": 1,
        "subject": sub["name"],
        "units": "mm",
        "bones": bones,
        "depth_suppression": {k: {"value": round(v * 1000, 2)} for k, v in r.items()},
        "source": {"truth": str(session)},
    }
    out.write_text(yaml.safe_dump(doc, sort_keys=False))
    return out
