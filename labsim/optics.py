"""True optics of the virtual Kinect v1 colour camera (the camera frame of ARCHITECTURE.md).

Depth is registered to colour (OpenNI2 depth-to-colour registration), so one
pinhole + plumb_bob model serves both images. These are the *true* values the
virtual lab renders with; stages never read them (they estimate them), only
labsim, tests and benchmarks do.

Units: pixels for intrinsics, millimetres for points unless said otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from labsim.errors import LabsimError

WIDTH = 640
HEIGHT = 480


@dataclass(frozen=True)
class Optics:
    """Pinhole + plumb_bob (OpenCV order k1, k2, p1, p2, k3) colour camera.

    Attributes
    ----------
    fx, fy, cx, cy : float
        Intrinsics in pixels.
    dist : (5,) tuple of float
        Distortion k1, k2, p1, p2, k3 (OpenCV / ROS plumb_bob order).
    width, height : int
        Image size in pixels.
    """

    fx: float = 524.8
    fy: float = 525.3
    cx: float = 318.4
    cy: float = 242.1
    dist: tuple[float, float, float, float, float] = (0.192, -0.521, 0.0012, -0.0008, 0.0)
    width: int = WIDTH
    height: int = HEIGHT

    def __post_init__(self) -> None:
        if not (self.fx > 0 and self.fy > 0):
            raise LabsimError(f"optics: focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if self.width <= 0 or self.height <= 0:
            raise LabsimError(f"optics: image size must be positive, got {self.width}x{self.height}")

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        """(5,) distortion vector."""
        return np.asarray(self.dist, dtype=float)

    def project(self, points_cam: np.ndarray, distort: bool = True) -> np.ndarray:
        """Project camera-frame points to pixels.

        Parameters
        ----------
        points_cam : (..., 3) array
            Points in the camera frame (any unit; only ratios matter). Points with
            z <= 0 project to NaN.
        distort : bool
            Apply the lens distortion (True for the colour image as recorded).

        Returns
        -------
        (..., 2) array of pixel coordinates (u right, v down).
        """
        p = np.asarray(points_cam, dtype=float)
        shape = p.shape[:-1]
        p = p.reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = p[:, 0] / z
            y = p[:, 1] / z
        if distort:
            k1, k2, p1, p2, k3 = self.dist
            r2 = x * x + y * y
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x, y = xd, yd
        uv = np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=-1)
        uv[~(z > 0)] = np.nan
        return uv.reshape(*shape, 2)

    def rays(self) -> np.ndarray:
        """(H, W, 2) undistorted normalised coordinates (x/z, y/z) of every pixel centre.

        Inverts the distortion with OpenCV's iterative ``undistortPoints``, so that
        a renderer can cast one ray per *distorted* (recorded) pixel.
        """
        import cv2

        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        pts = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(pts, self.K, self.D)
        return und.reshape(self.height, self.width, 2)


@dataclass(frozen=True)
class RigidTransform:
    """A rigid transform ``T_a_b`` mapping points in frame b into frame a: ``p_a = R @ p_b + t``.

    Attributes
    ----------
    R : (3, 3) array, proper rotation.
    t : (3,) array, millimetres.
    """

    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map (..., 3) points from frame b to frame a."""
        return np.asarray(points, dtype=float) @ np.asarray(self.R).T + np.asarray(self.t)

    def inverse(self) -> RigidTransform:
        R = np.asarray(self.R)
        return RigidTransform(R.T, -R.T @ np.asarray(self.t))

    def compose(self, other: RigidTransform) -> RigidTransform:
        """``self ∘ other`` (``other`` applied first): T_a_b.compose(T_b_c) = T_a_c."""
        Ra, Rb = np.asarray(self.R), np.asarray(other.R)
        return RigidTransform(Ra @ Rb, Ra @ np.asarray(other.t) + np.asarray(self.t))

    def matrix(self) -> np.ndarray:
        """(4, 4) homogeneous matrix."""
        M = np.eye(4)
        M[:3, :3] = self.R
        M[:3, 3] = self.t
        return M


def look_at(
    eye_mm: np.ndarray, target_mm: np.ndarray, world_up: np.ndarray = np.array([0.0, 0.0, 1.0])
) -> RigidTransform:
    """``T_world_camera`` of a camera at ``eye`` looking at ``target`` (camera x right, y down, z forward).

    World frame: the MOCAP L-frame, z up, millimetres.
    """
    eye = np.asarray(eye_mm, dtype=float)
    z = np.asarray(target_mm, dtype=float) - eye
    n = np.linalg.norm(z)
    if n == 0:
        raise LabsimError("look_at: eye and target coincide")
    z /= n
    x = np.cross(z, world_up)
    if np.linalg.norm(x) < 1e-9:
        raise LabsimError("look_at: viewing direction parallel to world up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)  # columns: camera axes in world
    return RigidTransform(R, eye)


# Default placement of the Kinect in the MOCAP world: 0.8 m above the floor,
# 3 m in front of the capture-volume centre, looking slightly down at it.
DEFAULT_T_WORLD_CAMERA = look_at(np.array([120.0, -3000.0, 900.0]), np.array([0.0, 0.0, 950.0]))
