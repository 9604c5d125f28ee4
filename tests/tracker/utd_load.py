"""UTD-MHAD sequences for the detector's tests and benchmark (until sessions are imported).

Reads ``a{a}_s{s}_t{t}_depth.mat`` / ``_skeleton.mat`` (../shared/data/SOURCES.md) with SciPy,
un-mirrors the depth (column u -> 319 - u) and turns the Kinect SDK skeleton into the camera
optical frame ((x, y, z)_cam = (-x, -y, z)_sdk), as ``capture/importers/utd_mhad.py`` does.
Only tests/ and bench/ read it: the detector never sees the reference joints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

F = 285.63  # the SDK's 320x240 projection (NUI_CAMERA_SKELETON_TO_DEPTH_IMAGE_MULTIPLIER_320x240)
K = np.array([[F, 0.0, 159.0], [0.0, F, 120.0], [0.0, 0.0, 1.0]])  # un-mirrored: cx = 319 - 160
SDK = (
    "head",
    "shoulder_center",
    "spine",
    "hip_center",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_foot",
)
IX = {n: i for i, n in enumerate(SDK)}


def load(folder: Path, action: int, subject: int, trial: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Depth (T, 240, 320) uint16 mm, un-mirrored; SDK joints (T, 20, 3) metres, camera frame."""
    import scipy.io as sio

    d = sio.loadmat(Path(folder) / f"a{action}_s{subject}_t{trial}_depth.mat")["d_depth"]
    k = sio.loadmat(Path(folder) / f"a{action}_s{subject}_t{trial}_skeleton.mat")["d_skel"]
    depth = np.ascontiguousarray(d[:, ::-1, :].transpose(2, 0, 1)).astype(np.uint16)
    s = k.transpose(2, 0, 1).astype(float)
    cam = np.stack([-s[..., 0], -s[..., 1], s[..., 2]], axis=-1)
    n = min(len(depth), len(cam))
    return depth[:n], cam[:n]


def reference_parts(cam: np.ndarray, foot: str = "foot") -> np.ndarray:
    """(T, 5, 3) reference of the five endpoint classes (head, R hand, L hand, R foot, L foot).

    head = SDK head; hand = SDK hand joint; foot = SDK ``foot`` joint or, with foot="ankle",
    the SDK ankle.
    """
    names = ("head", "right_hand", "left_hand", f"right_{foot}", f"left_{foot}")
    return np.stack([cam[:, IX[n]] for n in names], axis=1)


def in_view(P: np.ndarray, shape: tuple[int, int] = (240, 320)) -> np.ndarray:
    """(...,) bool: finite, in front of the camera and projecting inside the image."""
    z = P[..., 2]
    ok = np.isfinite(P).all(axis=-1) & (z > 0.1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = K[0, 0] * P[..., 0] / z + K[0, 2]
        v = K[1, 1] * P[..., 1] / z + K[1, 2]
    return ok & (u >= 0) & (u <= shape[1] - 1) & (v >= 0) & (v <= shape[0] - 1)
