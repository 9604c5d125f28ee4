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


def project_points(P: np.ndarray, K: np.ndarray, dist: np.ndarray | None = None) -> np.ndarray:
    """The lens model of kinlab: camera-frame points (..., 3) (any unit) -> pixels (..., 2).

    Pinhole ``K`` (3, 3) with plumb-bob distortion ``dist`` (k1, k2, p1, p2, k3; OpenCV's model
    and order, as ``cv2.projectPoints``; fewer coefficients are zero-padded, None = none).
    A point on or behind the camera plane (z <= 0, or z not finite) has no image: NaN.
    The one projection every room uses (CameraModel.project, postproc, tracker).
    """
    P = np.asarray(P, dtype=np.float64)
    z = P[..., 2]
    front = z > 0
    zs = np.where(front, z, 1.0)
    # a point far off the axis (x/z huge) may overflow to inf/NaN: it is outside any image anyway
    with np.errstate(over="ignore", invalid="ignore"):
        x, y = P[..., 0] / zs, P[..., 1] / zs
        if dist is not None:
            d = np.zeros(5)
            dd = np.asarray(dist, dtype=np.float64).ravel()[:5]
            d[: dd.size] = dd
            if np.any(d != 0):
                k1, k2, p1, p2, k3 = d
                r2 = x * x + y * y
                rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
                x, y = (
                    x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                    y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
                )
        K = np.asarray(K, dtype=np.float64)
        uv = np.stack([K[0, 0] * x + K[0, 2], K[1, 1] * y + K[1, 2]], axis=-1)
    uv[~front] = np.nan
    return uv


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
    def from_arrays(cls, K: np.ndarray, D: np.ndarray, width: int, height: int) -> CameraModel:
        K = np.asarray(K, dtype=float)
        d = np.zeros(5)
        dd = np.asarray(D, dtype=float).ravel()[:5]
        d[: len(dd)] = dd
        return cls(
            int(width),
            int(height),
            float(K[0, 0]),
            float(K[1, 1]),
            float(K[0, 2]),
            float(K[1, 2]),
            (float(d[0]), float(d[1]), float(d[2]), float(d[3]), float(d[4])),
        )

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(N, 3) camera-frame points (any unit) -> (N, 2) distorted pixels; z <= 0 gives NaN
        (:func:`project_points`)."""
        return project_points(np.asarray(points_cam, dtype=float).reshape(-1, 3), self.K, self.D)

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


def camera_from_info_dict(d: object, source: str) -> CameraModel:
    """Inverse of :func:`camera_info_dict` (also accepts a calibration.yaml that embeds one)."""
    if isinstance(d, dict) and "camera_info" in d and isinstance(d["camera_info"], dict):
        d = d["camera_info"]
    if not isinstance(d, dict) or not all(
        k in d for k in ("camera_matrix", "distortion_coefficients", "image_width", "image_height")
    ):
        raise InputError(
            f"{source}: not a camera_info YAML (needs image_width, image_height, camera_matrix.data, "
            f"distortion_coefficients.data)"
        )
    key = "camera_matrix.data (9 numbers)"
    try:
        K = np.asarray(d["camera_matrix"]["data"], dtype=float).reshape(3, 3)
        key = "distortion_coefficients.data (5 numbers)"
        D = np.asarray(d["distortion_coefficients"]["data"], dtype=float).ravel()
        key = "image_width / image_height (integers)"
        w, h = int(d["image_width"]), int(d["image_height"])
    except (KeyError, TypeError, ValueError, OverflowError):
        raise InputError(
            f"{source}: {key} does not read as expected; re-run `kinlab calibrate intrinsics` or restore the file"
        ) from None
    model = str(d.get("distortion_model", "plumb_bob"))
    if model != "plumb_bob":
        raise InputError(f"{source}: distortion_model '{model}' is not supported (plumb_bob only)")
    check_intrinsics(K, D, w, h, source)
    return CameraModel.from_arrays(K, D, w, h)


#: Plausible intrinsics (pixels): a focal length up to this many image widths (a 0.06° field of
#: view), plumb_bob coefficients up to this magnitude; beyond them the file is damaged.
MAX_FOCAL_WIDTHS = 1000.0
MAX_DISTORTION = 1000.0


def check_intrinsics(K: np.ndarray, D: np.ndarray, width: int, height: int, source: str) -> None:
    """Raise :class:`InputError` naming the key when K (3, 3), D (n,) or the image size are not a camera.

    Finite numbers only (NaN/inf make OpenCV fail deep inside, or project every point to NaN),
    focal lengths in [size / MAX_FOCAL_WIDTHS, MAX_FOCAL_WIDTHS x size], the principal point within half an image of the
    image, |distortion coefficient| <= MAX_DISTORTION, at most 5 coefficients (plumb_bob).
    """
    fix = "re-run `kinlab calibrate intrinsics` or restore the file"
    if not (0 < width <= 100_000 and 0 < height <= 100_000):
        raise InputError(f"{source}: image_width x image_height is {width}x{height}; {fix}")
    names = ("fx", "skew", "cx", "row 2 col 1", "fy", "cy", "row 3 col 1", "row 3 col 2", "row 3 col 3")
    for i, v in enumerate(K.ravel()):
        if not np.isfinite(v):
            raise InputError(
                f"{source}: camera_matrix.data[{i}] ({names[i]}) is {v}; a camera matrix holds finite numbers — {fix}"
            )
    if K[0, 1] != 0 or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise InputError(
            f"{source}: camera_matrix.data must be [fx, 0, cx, 0, fy, cy, 0, 0, 1], got "
            f"{[float(v) for v in K.ravel()]}; {fix}"
        )
    size = max(width, height)
    for name, f in (("fx", K[0, 0]), ("fy", K[1, 1])):
        # below size / MAX_FOCAL_WIDTHS the field of view is within 0.2 deg of 180 and back-projected rays
        # overflow (fy 1e-308 reached the extrinsics' SVD as inf: LinAlgError, a traceback; bench/fuzz_text.py)
        if not (size / MAX_FOCAL_WIDTHS <= f <= MAX_FOCAL_WIDTHS * size):
            raise InputError(
                f"{source}: camera_matrix {name} is {f:g} px; a focal length lies in [{size / MAX_FOCAL_WIDTHS:g}, "
                f"{MAX_FOCAL_WIDTHS * size:g}] px for {width}x{height} images — {fix}"
            )
    for name, c, n in (("cx", K[0, 2], width), ("cy", K[1, 2], height)):
        if not (-0.5 * n <= c <= 1.5 * n):
            raise InputError(
                f"{source}: camera_matrix {name} is {c:g} px, far outside the {width}x{height} image; {fix}"
            )
    if D.size > 5:
        raise InputError(
            f"{source}: distortion_coefficients.data has {D.size} values; plumb_bob has 5 (k1, k2, p1, p2, k3)"
        )
    for i, v in enumerate(D):
        if not (np.isfinite(v) and abs(v) <= MAX_DISTORTION):
            raise InputError(
                f"{source}: distortion_coefficients.data[{i}] ({('k1', 'k2', 'p1', 'p2', 'k3')[i]}) is "
                f"{v:g}; plumb_bob coefficients are finite and within ±{MAX_DISTORTION:g} — {fix}"
            )


def load_camera(path) -> CameraModel:
    """Read intrinsics from a camera_info YAML, an intrinsics.yaml or a calibration.yaml."""
    from pathlib import Path

    p = Path(path)
    if not p.is_file():
        raise InputError(f"intrinsics file {p} not found; run `kinlab calibrate intrinsics` first")
    from calibration.yamlio import read_yaml

    d = read_yaml(p, InputError)
    return camera_from_info_dict(d, str(p))
