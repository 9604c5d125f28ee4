"""What postproc needs from a calibration.yaml: colour intrinsics and ``T_world_camera``.

The file is the calibration room's (``calibration/calibfile.py``: a ROS camera_info YAML plus
``T_world_camera: {matrix: 4x4 rows, mm}``, ``board_id``, ``date``, ...), read through its
loader; :class:`Calibration` here adds the projection postproc uses (plumb-bob distortion).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.camera import project_points


@dataclass(frozen=True)
class Calibration:
    """K (3, 3), dist (5,) plumb-bob, image size; R_wc (3, 3), t_wc (3,) mm (p_world = R_wc p_cam + t_wc)."""

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int
    R_wc: np.ndarray
    t_wc: np.ndarray
    board_id: str = ""
    date: str = ""
    source: str = ""
    #: the calibration's ``kinect_latency`` block (calibration/latency.py), None in an older file
    kinect_latency: dict | None = None

    def world_to_camera(self, p_world: np.ndarray) -> np.ndarray:
        """(..., 3) world mm -> camera mm."""
        return (np.asarray(p_world) - self.t_wc) @ self.R_wc

    def camera_to_world(self, p_cam: np.ndarray) -> np.ndarray:
        return np.asarray(p_cam) @ self.R_wc.T + self.t_wc

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """(N, 3) camera mm -> (N, 2) pixels (plumb-bob distortion); NaN behind the camera
        (the calibration room's lens model, :func:`calibration.camera.project_points`)."""
        return project_points(np.asarray(p_cam, dtype=np.float64).reshape(-1, 3), self.K, self.dist)


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration.yaml through the calibration room's loader (``calibration.calibfile``).

    Its errors (file missing, no T_world_camera, not a rotation) are the calibration room's
    ``CalibrationError``s, which name the file and what to run.
    """
    from calibration.calibfile import load_calibration as _load

    c = _load(path)
    cam = c.camera
    return Calibration(
        np.asarray(cam.K, dtype=np.float64),
        np.asarray(cam.dist, dtype=np.float64),
        int(cam.width),
        int(cam.height),
        np.asarray(c.R_world_camera, dtype=np.float64),
        np.asarray(c.t_world_camera_mm, dtype=np.float64),
        c.board_id,
        c.date,
        str(path),
        getattr(c, "kinect_latency", None),
    )
