"""Where the calibration board is, frame by frame: the operator's key poses and the timeline between them.

Thesis §6.4.1. Every pose is ``T_camera_board`` (mm). The intrinsics run is "waved": key poses
spread over a 4 × 3 image grid (corners included), tilted up to ``max_tilt_deg``
(:func:`wave_pose`); the extrinsics run holds the board still at static placements 1.4–2.8 m from
the camera, upright in the world (:func:`placement_pose`); a sync gesture sweeps it from one
placement-like pose to the next without a hold. :func:`build_timeline` holds each key pose for
``hold`` frames and moves between them in ``move`` frames (smoothstep, slerp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from labsim.board import Board
from labsim.errors import LabsimError
from labsim.optics import Optics, RigidTransform


def rigid(R: np.ndarray, t: np.ndarray) -> RigidTransform:
    """A RigidTransform of float arrays."""
    return RigidTransform(np.asarray(R, float), np.asarray(t, float))


def centre_offset(board: Board) -> np.ndarray:
    """(3,) board coordinates (mm) of the centre of the inner-corner pattern."""
    return np.array([(board.cols - 1) * board.square_mm / 2, (board.rows - 1) * board.square_mm / 2, 0.0])


def outline(board: Board) -> np.ndarray:
    """(4, 3) corners of the board's printed extent, board coordinates (mm)."""
    x0, y0, x1, y1 = board.extent
    return np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)


def fits(optics: Optics, board: Board, T_cb: RigidTransform, margin: float = 8.0) -> bool:
    """The whole board at ``T_cb`` projects inside the image, ``margin`` px from its edges."""
    uv = optics.project(T_cb.apply(outline(board)))
    o = optics
    return bool(
        np.all(np.isfinite(uv))
        and np.all(uv[:, 0] > margin)
        and np.all(uv[:, 0] < o.width - margin)
        and np.all(uv[:, 1] > margin)
        and np.all(uv[:, 1] < o.height - margin)
    )


def wave_pose(
    rng: np.random.Generator, optics: Optics, board: Board, i: int, n: int, max_tilt: float
) -> RigidTransform:
    """T_camera_board of key pose i of the waving run: spread over a 4 × 3 image grid, tilted."""
    o = optics
    gx, gy = i % 4, (i // 4) % 3
    for _ in range(200):
        u = (gx + rng.uniform(0.1, 0.9)) / 4 * o.width
        v = (gy + rng.uniform(0.1, 0.9)) / 3 * o.height
        z = rng.uniform(1000.0, 1700.0)
        tilt = rng.uniform(10, max_tilt) if rng.random() < 0.85 else rng.uniform(0, 10)
        az = rng.uniform(0, 2 * np.pi)
        rot = Rotation.from_rotvec(np.radians(tilt) * np.array([np.cos(az), np.sin(az), 0.0]))
        rot = rot * Rotation.from_euler("z", rng.uniform(-15, 15), degrees=True)
        R = rot.as_matrix()
        # aim at (u, v); slide toward the image centre until the whole board is in view
        for f in np.linspace(1.0, 0.0, 21):
            uu, vv = o.cx + f * (u - o.cx), o.cy + f * (v - o.cy)
            centre = np.array([(uu - o.cx) / o.fx, (vv - o.cy) / o.fy, 1.0]) * z
            T = rigid(R, centre - R @ centre_offset(board))
            if fits(o, board, T):
                return T
        max_tilt = max(15.0, max_tilt * 0.97)
    raise LabsimError(f"calibscene: cannot place wave view {i} inside the image; is the board too large?")


def placement_pose(
    rng: np.random.Generator, optics: Optics, board: Board, T_world_camera: RigidTransform, i: int, n: int
) -> RigidTransform:
    """T_camera_board of static placement i: 1.4–2.8 m away, facing the camera within ±30° yaw, ±15° pitch."""
    o = optics
    for _ in range(500):
        z = rng.uniform(1400.0, 2800.0)
        half_w = z * (o.width / 2 - 60) / o.fx
        half_h = z * (o.height / 2 - 50) / o.fy
        x = rng.uniform(-half_w, half_w) * 0.6
        y = rng.uniform(-half_h, half_h) * 0.5
        yaw = rng.uniform(-30, 30)
        pitch = rng.uniform(-15, 15)
        roll = rng.uniform(-4, 4)
        centre = np.array([x, y, z])
        # board upright in the world: board y ≈ world down, board z away from the camera
        Rwc = np.asarray(T_world_camera.R)
        down_c = Rwc.T @ np.array([0.0, 0.0, -1.0])
        zb = centre / np.linalg.norm(centre)
        yb = down_c - zb * (down_c @ zb)
        yb /= np.linalg.norm(yb)
        xb = np.cross(yb, zb)
        R0 = np.stack([xb, yb, zb], axis=1)
        R = R0 @ Rotation.from_euler("yxz", [yaw, pitch, roll], degrees=True).as_matrix()
        T = rigid(R, centre - R @ centre_offset(board))
        if fits(o, board, T, margin=15.0):
            return T
    raise LabsimError(f"calibscene: cannot find a visible placement {i}")


@dataclass(frozen=True, eq=False)
class BoardTimeline:
    """Per-frame board pose of a run. keys : T_camera_board of each key pose / placement; poses : per frame
    (R (3, 3), t (3,) mm) at mid-exposure; phase : per frame label; place : per frame placement (-1 = none);
    hold, move : frames held at each key pose and frames between two."""

    keys: list
    poses: list
    phase: list
    place: list
    hold: int
    move: int

    @property
    def n_frames(self) -> int:
        return len(self.poses)

    def pose(self, i: float) -> RigidTransform:
        """T_camera_board at (fractional) frame index i, linearly interpolated between frames."""
        n = self.n_frames
        a = int(np.clip(math.floor(i), 0, n - 1))
        b = min(a + 1, n - 1)
        s = float(np.clip(i - a, 0.0, 1.0))
        Ra, ta = self.poses[a]
        Rb, tb = self.poses[b]
        if s == 0 or a == b:
            return rigid(Ra, ta)
        R = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([Ra, Rb])))([s]).as_matrix()[0]
        return rigid(R, (1 - s) * ta + s * tb)


def build_timeline(kind: str, keys: list[RigidTransform], hold: int, move: int) -> BoardTimeline:
    """Hold each key pose ``hold`` frames, move to the next in ``move`` frames; ``kind`` names the phases
    (``intrinsics``: "wave" / "hold-03", ``extrinsics``: "moving" / "placement-02", ``gesture``: "gesture")."""
    poses, phase, place = [], [], []
    for k, T in enumerate(keys):
        if k > 0:
            A, B = keys[k - 1], T
            slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([A.R, B.R])))
            for j in range(1, move + 1):
                s = j / (move + 1)
                s = s * s * (3 - 2 * s)
                poses.append((slerp([s]).as_matrix()[0], (1 - s) * np.asarray(A.t) + s * np.asarray(B.t)))
                phase.append({"intrinsics": "wave", "gesture": "gesture"}.get(kind, "moving"))
                place.append(-1)
        for _ in range(hold):
            poses.append((np.asarray(T.R), np.asarray(T.t)))
            phase.append(
                "gesture" if kind == "gesture" else f"hold-{k:02d}" if kind == "intrinsics" else f"placement-{k:02d}"
            )
            place.append(k if kind == "extrinsics" else -1)
    return BoardTimeline(keys, poses, phase, place, hold, move)
