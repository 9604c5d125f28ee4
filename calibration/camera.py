"""The calibrated colour camera: pinhole + plumb_bob, with ROS ``camera_info`` YAML round trip.

The YAML written by :func:`camera_info_dict` is exactly the layout of ROS
``camera_calibration_parsers`` (image_width, image_height, camera_name,
camera_matrix{rows, cols, data}, distortion_model, distortion_coefficients,
rectification_matrix, projection_matrix), so any ROS tool loads it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.errors import InputError


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of the colour camera.

    Attributes
    ----------
    width, height : int, image size in pixels.
    fx, fy, cx, cy : float, pixels.
    dist : (5,) tuple k1, k2, p1, p2, k3 (plumb_bob, OpenCV order).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        """(5,) distortion coefficients."""
        return np.asarray(self.dist, dtype=float)

    @classmethod
    def from_arrays(cls, K: np.ndarray, D: np.ndarray, width: int, height: int) -> "CameraModel":
        K = np.asarray(K, dtype=float)
        d = np.zeros(5)
        dd = np.asarray(D, dtype=float).ravel()[:5]
        d[: len(dd)] = dd
        return cls(int(width), int(height), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                   tuple(float(v) for v in d))  # type: ignore[arg-type]

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(N, 3) camera-frame points (any unit) -> (N, 2) distorted pixels; z <= 0 gives NaN."""
        import cv2

        p = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        uv, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), self.K, self.D)
        uv = uv.reshape(-1, 2)
        uv[~(p[:, 2] > 0)] = np.nan
        return uv

    def check_size(self, width: int, height: int, where: str) -> None:
        """Raise if images of ``width × height`` do not fit these intrinsics."""
        if (int(width), int(height)) != (self.width, self.height):
            raise InputError(
                f"{where}: images are {width}x{height} but the intrinsics are for {self.width}x{self.height}; "
                f"calibrate intrinsics at this resolution (`kinlab calibrate intrinsics`)"
            )


def camera_info_dict(cam: CameraModel, camera_name: str = "kinect_color") -> dict:
    """ROS camera_info YAML mapping of ``cam`` (camera_calibration_parsers layout)."""
    P = np.zeros((3, 4))
    P[:, :3] = cam.K
    return {
        "image_width": cam.width,
        "image_height": cam.height,
        "camera_name": camera_name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in cam.K.ravel()]},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [float(v) for v in cam.D]},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in np.eye(3).ravel()]},
        "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in P.ravel()]},
    }


def camera_from_info_dict(d: dict, source: str) -> CameraModel:
    """Inverse of :func:`camera_info_dict` (also accepts a calibration.yaml that embeds one)."""
    if isinstance(d, dict) and "camera_info" in d and isinstance(d["camera_info"], dict):
        d = d["camera_info"]
    try:
        K = np.asarray(d["camera_matrix"]["data"], dtype=float).reshape(3, 3)
        D = np.asarray(d["distortion_coefficients"]["data"], dtype=float)
        w, h = int(d["image_width"]), int(d["image_height"])
    except (KeyError, TypeError, ValueError):
        raise InputError(
            f"{source}: not a camera_info YAML (needs image_width, image_height, camera_matrix.data, "
            f"distortion_coefficients.data)"
        ) from None
    model = str(d.get("distortion_model", "plumb_bob"))
    if model != "plumb_bob":
        raise InputError(f"{source}: distortion_model '{model}' is not supported (plumb_bob only)")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"{source}: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    return CameraModel.from_arrays(K, D, w, h)


def load_camera(path) -> CameraModel:
    """Read intrinsics from a camera_info YAML, an intrinsics.yaml or a calibration.yaml."""
    from pathlib import Path

    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"intrinsics file {p} not found; run `kinlab calibrate intrinsics` first")
    try:
        d = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise InputError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return camera_from_info_dict(d, str(p))
