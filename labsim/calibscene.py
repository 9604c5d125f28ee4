"""Calibration scenes of the virtual lab: the board waved before the Kinect, or set at K placements in the MOCAP volume.

Thesis §6.4.1: the colour intrinsics are calibrated from chessboard views; then
the board carrying reflective markers is placed in the MOCAP volume where the
Kinect sees it, and the MOCAP system records the (unlabelled) markers.

API
---
``CalibrationWorld(kind='intrinsics'|'extrinsics', seed=0, placements=4, board=Board(), optics=Optics(),
T_world_camera=DEFAULT_T_WORLD_CAMERA, **options)``

``.kinect_frames()``
    iterator of :class:`KinectFrame` (frame_index, device_timestamp_us, host_time_ns,
    depth (480, 640) uint16 mm — a plane render of the board, 0 where no board —, rgb (480, 640, 3)
    uint8, phase: ``"wave"`` / ``"hold-03"`` (intrinsics), ``"placement-02"`` / ``"moving"`` (extrinsics),
    placement: index or -1). Rendering is deterministic per (seed, frame).
``.write_mocap(path, fmt='trc'|'c3d')``
    the MOCAP system's export of the run at ``mocap_rate_hz`` (200 Hz), as a static
    object is reported: unlabelled columns ``U001…`` in random order, a new set of
    trajectories each time the board is carried to a new placement, sub-mm noise
    (labsim.mocapsys), one persistent phantom (a reflection near the board), random
    short ghosts and flickers, and at some placements one marker missing.
``.write_truth(dir)``
    ``dir/calibration_truth.json``: true intrinsics, T_world_camera, the board,
    per placement T_world_board / T_camera_board and its Kinect/MOCAP frame ranges,
    per frame its placement, and what each MOCAP column really is.
``.write_board_yaml(path)``
    the board file ``kinlab calibrate`` reads.
``.board_pose_camera(frame_index) -> RigidTransform`` (T_camera_board, mm), ``.n_frames``,
``.keys`` (T_camera_board of each key pose / placement), ``.render(i) -> (rgb, depth)``.

Options (keyword): ``fps`` 30, ``mocap_rate_hz`` 200, ``views`` 24 / ``hold_frames`` 3 /
``move_frames`` 4 / ``max_tilt_deg`` 40 (intrinsics), ``hold_s`` 0.5 / ``move_s`` 0.6
(extrinsics), ``read_noise`` 2 grey levels, ``exposure_ms`` 20 (motion blur),
``mocap_noise_mm`` 0.3, ``phantom`` True, ``missing_prob`` 0.35 (one marker missing at a
placement, never the asymmetric one), ``missing_markers`` {placement: [names]} (overrides),
``placement_poses`` [T_world_board, …] (overrides the random placements).

The intrinsics run is "waved": the operator holds the board still for
``hold_frames`` at each of ``views`` key poses spread over the image (corners
included) and tilted up to ``max_tilt_deg``, and moves between them in
``move_frames`` (those frames are motion-blurred). The extrinsics run holds the
board still for ``hold_s`` at each of ``placements`` poses 1.4–2.8 m from the
camera, carried between them in ``move_s``.

Image model: the printed board (labsim.board albedo) intersected per ray with the
true distorted camera (2 × 2 supersampling), markers as shaded spheres, a textured
wall behind, exposure gain varying per frame, optical blur, motion blur along the
board's image motion, Gaussian read noise, 8-bit quantisation.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from labsim import kinectrig
from labsim.board import Board
from labsim.errors import LabsimError
from labsim.kinect import DEFAULT_DEVICE_SERIAL, DEFAULT_HOST, KinectClock
from labsim.mocapclock import MocapClock
from labsim.mocapsys import MocapNoiseModel, observe
from labsim.optics import DEFAULT_T_WORLD_CAMERA, Optics, RigidTransform


@dataclass(frozen=True, eq=False)
class KinectFrame(kinectrig.KinectFrame):
    """One rendered Kinect frame of a calibration run: the rig's frame plus its board placement (-1 = none)."""

    placement: int = -1


def _frame(R: np.ndarray, t: np.ndarray) -> RigidTransform:
    return RigidTransform(np.asarray(R, float), np.asarray(t, float))


class CalibrationWorld:
    """A calibration run of the virtual lab (see module docstring for the API)."""

    HOST_EPOCH_NS = 1_765_500_000_000_000_000

    def __init__(
        self,
        kind: str = "extrinsics",
        seed: int = 0,
        placements: int = 4,
        board: Board | None = None,
        optics: Optics | None = None,
        T_world_camera: RigidTransform | None = None,
        *,
        fps: float = 30.0,
        mocap_rate_hz: float = 200.0,
        views: int = 24,
        hold_frames: int = 3,
        move_frames: int = 4,
        hold_s: float = 0.5,
        move_s: float = 0.6,
        max_tilt_deg: float = 40.0,
        read_noise: float = 2.0,
        exposure_ms: float = 20.0,
        mocap_noise_mm: float = 0.3,
        phantom: bool = True,
        missing_prob: float = 0.35,
        missing_markers: dict | None = None,
        placement_poses: list[RigidTransform] | None = None,
        gesture_s: float = 4.0,
        device_serial: str = DEFAULT_DEVICE_SERIAL,
        host: str = DEFAULT_HOST,
    ) -> None:
        if kind not in ("intrinsics", "extrinsics", "gesture"):
            raise LabsimError(f"calibscene: kind must be 'intrinsics', 'extrinsics' or 'gesture', got {kind!r}")
        if kind == "gesture" and not (math.isfinite(gesture_s) and 1.0 <= gesture_s <= 60.0):
            raise LabsimError(f"calibscene: gesture_s must be within [1, 60] s, got {gesture_s}")
        if kind == "extrinsics" and placements < 1 and placement_poses is None:
            raise LabsimError(f"calibscene: placements must be >= 1, got {placements}")
        self.kind = kind
        self.seed = int(seed)
        self.board = board or Board()
        self.optics = optics or Optics()
        self.T_world_camera = T_world_camera or DEFAULT_T_WORLD_CAMERA
        self.fps = float(fps)
        self.mocap_rate_hz = float(mocap_rate_hz)
        self.read_noise = float(read_noise)
        self.exposure_s = exposure_ms / 1000.0
        self.noise_model = MocapNoiseModel(
            noise_mm=mocap_noise_mm,
            flicker_rate_hz=0.02,
            phantom_rate_hz=0.1,
            phantom_mean_frames=60.0,
            swap_rate_per_min=0.0,
        )
        self.phantom = phantom
        self.missing_prob = missing_prob
        self.missing_markers = missing_markers  # {placement: [marker names]} overrides the random choice
        self._rng = np.random.default_rng([self.seed, 4242])
        # clocks: the Kinect's drift and stamp latency belong to the device on this host (labsim.kinect),
        # the MOCAP clock starts when the recorder triggers it (labsim.mocapclock), as in a trial
        self.device_serial, self.host = str(device_serial), str(host)
        rc = np.random.default_rng([self.seed, 9090])
        self.kinect_clock = KinectClock.random(rc, fps=self.fps, device_serial=self.device_serial, host=self.host)
        self.mocap_clock = MocapClock.random(rc, rate_hz=self.mocap_rate_hz)
        self.host_start_ns = self.HOST_EPOCH_NS + int(rc.integers(0, 10**9))
        self.trigger_ns: int | None = None
        if kind == "gesture":
            # the board swept continuously before the camera (no hold): a sync gesture
            move = max(2, round(0.45 * fps))
            n_keys = max(2, int(math.ceil(gesture_s * fps / (move + 1))) + 1)
            keys = [self._placement_pose(i, n_keys) for i in range(n_keys)]
            self._build_timeline(keys, 1, move)
        elif kind == "intrinsics":
            keys = [self._wave_pose(i, views, max_tilt_deg) for i in range(views)]
            self._build_timeline(keys, hold_frames, move_frames)
        else:
            if placement_poses is not None:
                keys = [_compose(self.T_world_camera.inverse(), p) for p in placement_poses]
            else:
                keys = [self._placement_pose(i, placements) for i in range(placements)]
            self._build_timeline(keys, max(1, round(hold_s * fps)), max(1, round(move_s * fps)))
        self._background = self._make_background()

    # ------------------------------------------------------------------ poses
    def _centre_offset(self) -> np.ndarray:
        b = self.board
        return np.array([(b.cols - 1) * b.square_mm / 2, (b.rows - 1) * b.square_mm / 2, 0.0])

    def _outline(self) -> np.ndarray:
        x0, y0, x1, y1 = self.board.extent
        return np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)

    def _fits(self, T_cb: RigidTransform, margin: float = 8.0) -> bool:
        uv = self.optics.project(T_cb.apply(self._outline()))
        o = self.optics
        return bool(
            np.all(np.isfinite(uv))
            and np.all(uv[:, 0] > margin)
            and np.all(uv[:, 0] < o.width - margin)
            and np.all(uv[:, 1] > margin)
            and np.all(uv[:, 1] < o.height - margin)
        )

    def _wave_pose(self, i: int, n: int, max_tilt: float) -> RigidTransform:
        """T_camera_board of key pose i of the waving run: spread over a 4 × 3 image grid, tilted."""
        rng = self._rng
        o = self.optics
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
                T = _frame(R, centre - R @ self._centre_offset())
                if self._fits(T):
                    return T
            max_tilt = max(15.0, max_tilt * 0.97)
        raise LabsimError(f"calibscene: cannot place wave view {i} inside the image; is the board too large?")

    def _placement_pose(self, i: int, n: int) -> RigidTransform:
        """T_camera_board of static placement i: 1.4–2.8 m away, facing the camera within ±30° yaw, ±15° pitch."""
        rng = self._rng
        o = self.optics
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
            Rwc = np.asarray(self.T_world_camera.R)
            down_c = Rwc.T @ np.array([0.0, 0.0, -1.0])
            zb = centre / np.linalg.norm(centre)
            yb = down_c - zb * (down_c @ zb)
            yb /= np.linalg.norm(yb)
            xb = np.cross(yb, zb)
            R0 = np.stack([xb, yb, zb], axis=1)
            R = R0 @ Rotation.from_euler("yxz", [yaw, pitch, roll], degrees=True).as_matrix()
            T = _frame(R, centre - R @ self._centre_offset())
            if self._fits(T, margin=15.0):
                return T
        raise LabsimError(f"calibscene: cannot find a visible placement {i}")

    def _build_timeline(self, keys: list[RigidTransform], hold: int, move: int) -> None:
        """Per-frame T_camera_board (pose at mid-exposure), phase and placement."""
        poses, phase, place = [], [], []
        self.keys = keys
        for k, T in enumerate(keys):
            if k > 0:
                A, B = keys[k - 1], T
                slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([A.R, B.R])))
                for j in range(1, move + 1):
                    s = j / (move + 1)
                    s = s * s * (3 - 2 * s)
                    poses.append((slerp([s]).as_matrix()[0], (1 - s) * np.asarray(A.t) + s * np.asarray(B.t)))
                    phase.append({"intrinsics": "wave", "gesture": "gesture"}.get(self.kind, "moving"))
                    place.append(-1)
            for _ in range(hold):
                poses.append((np.asarray(T.R), np.asarray(T.t)))
                phase.append(
                    "gesture"
                    if self.kind == "gesture"
                    else f"hold-{k:02d}"
                    if self.kind == "intrinsics"
                    else f"placement-{k:02d}"
                )
                place.append(k if self.kind == "extrinsics" else -1)
        self._poses = poses
        self._phase = phase
        self._place = place
        self._hold, self._move = hold, move

    @property
    def n_frames(self) -> int:
        return len(self._poses)

    def board_pose_camera(self, i: float) -> RigidTransform:
        """T_camera_board at (fractional) frame index i, linearly interpolated between frames."""
        n = self.n_frames
        a = int(np.clip(math.floor(i), 0, n - 1))
        b = min(a + 1, n - 1)
        s = float(np.clip(i - a, 0.0, 1.0))
        Ra, ta = self._poses[a]
        Rb, tb = self._poses[b]
        if s == 0 or a == b:
            return _frame(Ra, ta)
        R = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([Ra, Rb])))([s]).as_matrix()[0]
        return _frame(R, (1 - s) * ta + s * tb)

    # ------------------------------------------------------------------ rendering
    @cached_property
    def _rays(self) -> np.ndarray:
        """(H, W, 2) float64 undistorted normalised ray coordinates of the pixel centres."""
        return self.optics.rays().astype(np.float64)

    def _make_background(self) -> np.ndarray:
        import cv2

        rng = np.random.default_rng([self.seed, 77])
        o = self.optics
        small = rng.uniform(0.25, 0.55, size=(o.height // 16 + 1, o.width // 16 + 1)).astype(np.float32)
        bg = cv2.resize(small, (o.width, o.height), interpolation=cv2.INTER_CUBIC)
        bg += rng.normal(0, 0.02, size=bg.shape).astype(np.float32)
        return np.clip(bg, 0.05, 0.95)

    def _render_board(self, T: RigidTransform) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Radiance (H, W), board coverage (H, W) in [0, 1] and depth (H, W) mm (0 = no board), float32.

        One ray per pixel; the chessboard is box-filtered over the pixel footprint
        (labsim.board.Board.albedo_filtered), so edges are anti-aliased without bias.
        """
        R = np.asarray(T.R, float)
        t = np.asarray(T.t, float)
        n = R[:, 2]
        o = self.optics
        H, W = o.height, o.width
        alb_full = np.zeros((H, W), np.float32)
        cov_full = np.zeros((H, W), np.float32)
        dep_full = np.zeros((H, W), np.float32)
        # only the pixels near the board: bounding box of its projected outline (sampled edges: distortion bends them)
        x0, y0, x1, y1 = self.board.extent
        s = np.linspace(0.0, 1.0, 9)
        edge = np.concatenate(
            [
                np.stack([x0 + (x1 - x0) * s, np.full_like(s, y0)], 1),
                np.stack([x0 + (x1 - x0) * s, np.full_like(s, y1)], 1),
                np.stack([np.full_like(s, x0), y0 + (y1 - y0) * s], 1),
                np.stack([np.full_like(s, x1), y0 + (y1 - y0) * s], 1),
            ]
        )
        P = T.apply(np.hstack([edge, np.zeros((len(edge), 1))]))
        if np.any(P[:, 2] <= 0):
            u0, v0, u1, v1 = 0, 0, W, H
        else:
            uv = o.project(P)
            u0, v0 = np.floor(np.nanmin(uv, axis=0) - 4).astype(int)
            u1, v1 = np.ceil(np.nanmax(uv, axis=0) + 5).astype(int)
            u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, W), min(v1, H)
        if u1 - u0 < 3 or v1 - v0 < 3:
            return alb_full, cov_full, dep_full
        rays = self._rays[v0:v1, u0:u1]
        nd = rays[..., 0] * n[0] + rays[..., 1] * n[1] + n[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = float(n @ t) / nd
        front = lam > 0
        lam = np.where(front, lam, np.nan)
        px = lam * rays[..., 0] - t[0]
        py = lam * rays[..., 1] - t[1]
        pz = lam - t[2]
        bx = R[0, 0] * px + R[1, 0] * py + R[2, 0] * pz
        by = R[0, 1] * px + R[1, 1] * py + R[2, 1] * pz
        dxv, dxu = np.gradient(bx)
        dyv, dyu = np.gradient(by)
        hx = 0.5 * (np.abs(dxu) + np.abs(dxv))
        hy = 0.5 * (np.abs(dyu) + np.abs(dyv))
        with np.errstate(invalid="ignore"):
            alb, cover = self.board.albedo_filtered(bx, by, hx, hy)
        cover = np.where(front & np.isfinite(cover), cover, 0.0)
        alb = np.where(cover > 0, alb, 0.0)
        shade = 0.75 + 0.25 * abs(float(n[2]))
        depth = np.where(cover > 0.5, lam, 0.0)
        alb_full[v0:v1, u0:u1] = alb * shade
        cov_full[v0:v1, u0:u1] = cover
        dep_full[v0:v1, u0:u1] = np.nan_to_num(depth)
        return alb_full, cov_full, dep_full

    def _draw_markers(self, img: np.ndarray, T: RigidTransform) -> None:
        o = self.optics
        P = T.apply(self.board.marker_points)
        uv = o.project(P)
        r_mm = self.board.marker_diameter_mm / 2
        for (u, v), p in zip(uv, P):
            if not np.all(np.isfinite([u, v])) or p[2] <= 0:
                continue
            r = o.fx * r_mm / p[2]
            x0, x1 = int(max(0, math.floor(u - r - 2))), int(min(o.width, math.ceil(u + r + 2)))
            y0, y1 = int(max(0, math.floor(v - r - 2))), int(min(o.height, math.ceil(v + r + 2)))
            if x0 >= x1 or y0 >= y1:
                continue
            yy, xx = np.mgrid[y0:y1, x0:x1]
            d = np.hypot(xx - u, yy - v)
            a = np.clip(r - d + 0.5, 0, 1)
            shade = 0.55 + 0.4 * np.sqrt(np.clip(1 - (d / max(r, 1e-3)) ** 2, 0, 1))
            img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - a) + a * shade

    def render(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) uint16 mm) of frame i."""
        import cv2

        rng = np.random.default_rng([self.seed, 1000 + i])
        T = self.board_pose_camera(i)
        rad, frac, depth = self._render_board(T)
        img = self._background + frac * (rad - self._background)
        self._draw_markers(img, T)
        img = cv2.GaussianBlur(img, (0, 0), 0.6)
        # motion blur along the image motion of the board centre over the exposure
        dt = self.exposure_s * self.fps  # exposure in frames
        c = self._centre_offset()
        a = self.optics.project(self.board_pose_camera(i - dt / 2).apply(c))
        b = self.optics.project(self.board_pose_camera(i + dt / 2).apply(c))
        m = b - a
        L = float(np.hypot(*m))
        if L > 0.7:
            k = int(math.ceil(L)) | 1
            ker = np.zeros((k, k), np.float32)
            cc = k // 2
            cv2.line(
                ker,
                (int(round(cc - m[0] / 2)), int(round(cc - m[1] / 2))),
                (int(round(cc + m[0] / 2)), int(round(cc + m[1] / 2))),
                1.0,
                1,
                cv2.LINE_AA,
            )
            ker /= ker.sum()
            img = cv2.filter2D(img, -1, ker, borderType=cv2.BORDER_REPLICATE)
        gain = np.float32(rng.uniform(0.85, 1.1) * 235.0)
        img = img * gain + np.float32(8.0)
        rgb = np.empty(img.shape + (3,), np.float32)
        for ch, tint in enumerate((1.02, 1.0, 0.96)):
            np.multiply(img, np.float32(tint), out=rgb[..., ch])
        noise = rng.standard_normal(rgb.shape, dtype=np.float32)
        noise *= np.float32(self.read_noise)
        rgb += noise
        rgb += np.float32(0.5)  # round half up on the cast
        np.clip(rgb, 0, 255, out=rgb)
        rgb = rgb.astype(np.uint8)
        d = np.clip(np.rint(depth), 0, 65535).astype(np.uint16)
        return rgb, d

    def kinect_exposure_ns(self) -> np.ndarray:
        """(n_frames,) true host exposure times (float ns) of the Kinect frames."""
        return self.kinect_clock.exposure_ns(self.host_start_ns, np.arange(self.n_frames))

    def kinect_frames(self) -> Iterator[KinectFrame]:
        """Every frame of the run, rendered on demand (see module docstring). Times as a trial's
        (labsim.kinectrig): device timestamp with jitter on the device's crystal, host receipt after the
        device/host latency plus its exponential jitter."""
        c = self.kinect_clock
        t_exp = self.kinect_exposure_ns()
        for i in range(self.n_frames):
            rgb, depth = self.render(i)
            r = np.random.default_rng([self.seed, 31, i])
            dev_us = c.device_offset_us + int(round(i * 1e6 / c.fps + r.normal(0.0, c.ts_jitter_us)))
            host = int(round(t_exp[i] + c.latency_min_ns + r.exponential(c.latency_extra_ns)))
            yield KinectFrame(i, dev_us, host, depth, rgb, self._phase[i], self._place[i])

    # ------------------------------------------------------------------ MOCAP clock (as labsim.world)
    def trigger(self, host_time_ns: int) -> None:
        """The recorder triggers the MOCAP system at this host time (once); without a trigger the MOCAP
        export starts with the first Kinect frame's exposure (older callers writing folders of images)."""
        if self.trigger_ns is not None:
            raise LabsimError("trigger: the MOCAP system was already triggered for this run")
        self.trigger_ns = int(host_time_ns)
        self.__dict__.pop("_mocap", None)

    def _stop_ns(self) -> float:
        return float(self.kinect_exposure_ns()[-1]) + 0.4e9

    def _mocap_frames(self) -> np.ndarray:
        if self.trigger_ns is None:
            n = int(math.floor((self.n_frames / self.fps) * self.mocap_rate_hz))
            return np.arange(n, dtype=np.int64) + 1
        return self.mocap_clock.frames_between(self.trigger_ns, self.trigger_ns, self._stop_ns())

    def mocap_host_ns(self) -> np.ndarray:
        """(T,) true host exposure times (float ns) of the exported MOCAP samples."""
        fr = self._mocap_frames()
        if self.trigger_ns is None:
            return self.host_start_ns + (fr - 1) / self.mocap_rate_hz * 1e9 / (1 + self.kinect_clock.drift_ppm * 1e-6)
        return self.mocap_clock.frame_host_ns(self.trigger_ns, fr)

    def mocap_link_events(self, t0_host_ns: int, t1_host_ns: int) -> list:
        """Sync-box reports received in [t0, t1) (labsim.mocapclock.LinkEvent), [] before the trigger."""
        from labsim import mocapclock

        if self.trigger_ns is None:
            return []
        ev = mocapclock.link_events(self.mocap_clock, self.trigger_ns, int(t0_host_ns), int(t1_host_ns))
        last = int(self._mocap_frames()[-1]) if len(self._mocap_frames()) else 0
        return [e for e in ev if e.kind == "trigger" or e.mocap_frame <= last]

    # ------------------------------------------------------------------ MOCAP
    @property
    def mocap_n_frames(self) -> int:
        return int(len(self._mocap_frames()))

    def mocap_frame_to_kinect(self, j: np.ndarray) -> np.ndarray:
        """Fractional Kinect frame index of MOCAP sample j (0-based sample of the export) on the true clocks."""
        h = self.mocap_host_ns()[np.asarray(j, int)]
        return (h - self.host_start_ns) * self.fps * (1 + self.kinect_clock.drift_ppm * 1e-6) / 1e9

    @cached_property
    def _mocap(self) -> dict:
        """Exported MOCAP data: names, xyz (T, C, 3), and per column what it is (truth)."""
        rng = np.random.default_rng([self.seed, 555])
        Tm = self.mocap_n_frames
        Mk = self.board.marker_points
        M = len(Mk)
        kin = self.mocap_frame_to_kinect(np.arange(Tm))
        Twc = self.T_world_camera
        # true marker positions in the world
        true = np.empty((Tm, M, 3))
        for j in range(Tm):
            true[j] = Twc.apply(self.board_pose_camera(kin[j]).apply(Mk))
        seg = self._segment_of_mocap(kin)
        K = len(self.keys)
        missing: dict[int, list[int]] = {}
        for k in range(K):
            if self.missing_markers is not None:
                names = self.missing_markers.get(k, [])
                missing[k] = [self.board.marker_names.index(n) for n in names]
            elif rng.random() < self.missing_prob:
                cand = [m for m, n in enumerate(self.board.marker_names) if n != self.board.asymmetric_marker]
                missing[k] = [int(rng.choice(cand))]
            else:
                missing[k] = []
        vis = np.ones((Tm, M), bool)
        for k, ms in missing.items():
            for m in ms:
                vis[seg == k, m] = False
        obs = observe(true, vis, list(self.board.marker_names), self.noise_model, rng, self.mocap_rate_hz)
        cols, what = [], []
        # a new trajectory per marker per segment (the board is picked up and carried in between)
        for k in range(K):
            sel = seg == k
            for m in range(M):
                c = np.full((Tm, 3), np.nan)
                c[sel] = obs.xyz[sel, m]
                if np.isfinite(c).any():
                    cols.append(c)
                    what.append({"marker": self.board.marker_names[m], "placement": k})
        for p in range(M, obs.xyz.shape[1]):
            cols.append(obs.xyz[:, p])
            what.append({"marker": None, "phantom": obs.names[p]})
        if self.phantom:
            # a persistent reflection near the board's first placement, e.g. off the stand
            Twb0 = _compose(Twc, self.keys[0])
            x0, y0, x1, y1 = self.board.extent
            pos = Twb0.apply(np.array([x1 + rng.uniform(40, 120), rng.uniform(y0, y1), rng.uniform(-30, 30)]))
            c = pos + rng.normal(0, self.noise_model.noise_mm, size=(Tm, 3))
            cols.append(c)
            what.append({"marker": None, "phantom": "stand-reflection"})
        order = rng.permutation(len(cols))
        xyz = np.stack([cols[o] for o in order], axis=1)
        names = [f"U{i + 1:03d}" for i in range(len(cols))]
        return {
            "names": names,
            "xyz": xyz,
            "what": {names[i]: what[o] for i, o in enumerate(order)},
            "missing": {k: [self.board.marker_names[m] for m in v] for k, v in missing.items()},
            "injections": obs.injections,
        }

    def _segment_of_mocap(self, kin: np.ndarray) -> np.ndarray:
        """(T,) placement of each MOCAP sample's trajectories: a new set starts when the board is picked up
        after its last still frame (the carry into placement k belongs to k)."""
        n_keys = len(self.keys)
        if self.kind == "gesture":  # one continuous sweep: one set of trajectories
            return np.zeros(len(kin), dtype=np.int64)
        last_hold = self._hold - 1 + np.arange(n_keys) * (self._hold + self._move)  # Kinect frame index
        seg = np.searchsorted(last_hold, kin, side="left")
        return np.minimum(seg, n_keys - 1)

    def write_mocap(self, path: str | Path, fmt: str = "trc") -> Path:
        """Write the MOCAP export (unlabelled columns U001…, mm, world frame)."""
        from labsim import mocapfiles

        m = self._mocap
        path = Path(path)
        if fmt == "trc":
            mocapfiles.write_trc(
                path, m["names"], m["xyz"], self.mocap_rate_hz, first_frame=int(self._mocap_frames()[0])
            )
        elif fmt == "c3d":
            mocapfiles.write_c3d(
                path, m["names"], m["xyz"], self.mocap_rate_hz, first_frame=int(self._mocap_frames()[0])
            )
        else:
            raise LabsimError(f"calibscene: fmt must be 'trc' or 'c3d', got {fmt!r}")
        return path

    def write_board_yaml(self, path: str | Path) -> Path:
        return self.board.write_yaml(path)

    def truth(self) -> dict:
        o = self.optics
        c = self.kinect_clock
        out = {
            "kind": self.kind,
            "seed": self.seed,
            "intrinsics": {
                "width": o.width,
                "height": o.height,
                "fx": o.fx,
                "fy": o.fy,
                "cx": o.cx,
                "cy": o.cy,
                "dist": list(o.dist),
            },
            "T_world_camera": self.T_world_camera.matrix().tolist(),
            "board": self.board.to_dict(),
            "fps": self.fps,
            "mocap_rate_hz": self.mocap_rate_hz,
            "frame_phase": self._phase,
            "frame_placement": self._place,
            "device_serial": self.device_serial,
            "host": self.host,
            "kinect_clock": {
                "fps": c.fps,
                "device_offset_us": c.device_offset_us,
                "drift_ppm": c.drift_ppm,
                "latency_min_ns": c.latency_min_ns,
                "latency_extra_mean_ns": c.latency_extra_ns,
                "host_start_ns": self.host_start_ns,
            },
            "kinect_exposure_host_ns": [int(round(x)) for x in self.kinect_exposure_ns()],
        }
        if self.trigger_ns is not None:
            mc = self.mocap_clock
            out["mocap_clock"] = {
                "trigger_host_ns": self.trigger_ns,
                "start_latency_ns": mc.start_latency_ns,
                "drift_ppm": mc.drift_ppm,
                "first_frame": mc.first_frame,
                "first_frame_host_ns": int(round(self.trigger_ns + mc.start_latency_ns)),
            }
        pl = []
        for k, T in enumerate(self.keys if self.kind != "gesture" else []):
            frames = [i for i, p in enumerate(self._phase) if p.endswith(f"-{k:02d}")]
            ent = {"T_camera_board": T.matrix().tolist(), "frames": [frames[0], frames[-1] + 1]}
            if self.kind == "extrinsics":
                ent["T_world_board"] = _compose(self.T_world_camera, T).matrix().tolist()
                kin = self.mocap_frame_to_kinect(np.arange(self.mocap_n_frames))
                js = np.nonzero((kin >= frames[0]) & (kin <= frames[-1]))[0]
                ent["mocap_samples"] = [int(js[0]), int(js[-1]) + 1]
            pl.append(ent)
        out["placements"] = pl
        if self.kind == "extrinsics":
            m = self._mocap
            out["mocap_columns"] = m["what"]
            out["missing_markers"] = {str(k): v for k, v in m["missing"].items()}
            out["mocap_injections"] = m["injections"]
        return out

    def write_truth(self, directory: str | Path) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        p = d / "calibration_truth.json"
        p.write_text(json.dumps(self.truth(), indent=1))
        return p


def _compose(A: RigidTransform, B: RigidTransform) -> RigidTransform:
    """A ∘ B (apply B first)."""
    Ra, Rb = np.asarray(A.R), np.asarray(B.R)
    return RigidTransform(Ra @ Rb, Ra @ np.asarray(B.t) + np.asarray(A.t))
