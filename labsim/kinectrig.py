"""A virtual Kinect standing in the lab: static scene cache + per-frame rendering and sensor model.

Reusable by every labsim scene (trials, calibration boards): give it the static scene
once, then per frame the camera-frame primitives of whatever moves.

API
---
``KinectRig(optics, T_world_camera, scene, albedo, ir, tex, model, clock, seed, host_start_ns)``
``.exposure_ns(n)``                       true host time of frame n (0-based), float ns
``.frame(n, dynamic: CamPrims | None, phase, colour_hook=None) -> KinectFrame``
``colour_hook(rad (H, W, 3) float32 linear, z, mat, nrm)`` may paint extra texture
(e.g. a chessboard) into the linear radiance before exposure and noise.
``KinectFrame`` (frozen): frame_index (1-based, as OpenNI), device_timestamp_us, host_time_ns,
depth (480, 640) uint16 mm, rgb (480, 640, 3) uint8, phase ('background' | 'trial' | …).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labsim import kinect, raycast
from labsim import scene as scene_mod
from labsim.optics import Optics, RigidTransform


@dataclass(frozen=True)
class KinectFrame:
    """One frame as the OpenNI2 device delivers it (depth registered to colour)."""

    frame_index: int
    device_timestamp_us: int
    host_time_ns: int
    depth: np.ndarray
    rgb: np.ndarray
    phase: str

    def to_dict(self) -> dict:
        return {
            "frame_index": self.frame_index,
            "device_timestamp_us": self.device_timestamp_us,
            "host_time_ns": self.host_time_ns,
            "depth": self.depth,
            "rgb": self.rgb,
            "phase": self.phase,
        }

    @classmethod
    def from_dict(cls, d: dict) -> KinectFrame:
        return cls(
            int(d["frame_index"]),
            int(d["device_timestamp_us"]),
            int(d["host_time_ns"]),
            np.asarray(d["depth"], np.uint16),
            np.asarray(d["rgb"], np.uint8),
            str(d["phase"]),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, KinectFrame):
            return NotImplemented
        return (
            (self.frame_index, self.device_timestamp_us, self.host_time_ns, self.phase)
            == (other.frame_index, other.device_timestamp_us, other.host_time_ns, other.phase)
            and np.array_equal(self.depth, other.depth)
            and np.array_equal(self.rgb, other.rgb)
        )

    __hash__ = None  # type: ignore[assignment]  # unhashable (__eq__ compares arrays); typeshed wants a method


def _static_texture(T_wc: RigidTransform, rays: np.ndarray, z: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """(H, W) float32 multiplicative texture: floor tiles (0.5 m, grout lines), grain on walls/wood."""
    H, W = z.shape
    zz = np.where(np.isfinite(z), z, 0.0)
    P = np.stack([rays[..., 0] * zz, rays[..., 1] * zz, zz], -1) @ np.asarray(T_wc.R).T + np.asarray(T_wc.t) / 1000.0
    tex = np.ones((H, W), np.float32)
    fl = mat == scene_mod.MAT_FLOOR
    gx, gy = P[..., 0] / 0.5, P[..., 1] / 0.5
    checker = (np.floor(gx) + np.floor(gy)) % 2 == 0
    grout = (np.abs(gx - np.round(gx)) < 0.02) | (np.abs(gy - np.round(gy)) < 0.02)
    tex[fl & checker] = 0.9
    tex[fl & grout] = 0.6
    import cv2

    noise = np.random.default_rng(7).standard_normal((H // 4, W // 4)).astype(np.float32)
    g = cv2.resize(cv2.GaussianBlur(noise, (0, 0), 1.5), (W, H), interpolation=cv2.INTER_LINEAR)
    grain = np.isin(mat, [scene_mod.MAT_WALL, scene_mod.MAT_WOOD, scene_mod.MAT_CABINET])
    tex[grain] *= 1.0 + 0.05 * g[grain]
    return tex


class KinectRig:
    """See module docstring."""

    def __init__(
        self,
        optics: Optics,
        T_world_camera: RigidTransform,
        scene: scene_mod.Scene,
        albedo: np.ndarray,
        ir: np.ndarray,
        model: kinect.KinectModel,
        clock: kinect.KinectClock,
        seed: tuple,
        host_start_ns: int,
    ):
        self.optics = optics
        self.T = T_world_camera
        self.scene = scene
        self.ir = ir
        self.model = model
        self.clock = clock
        self.seed = tuple(int(s) for s in seed)
        self.host_start_ns = int(host_start_ns)
        self.rays = optics.rays()
        self.colour = kinect.ColourRenderer(
            self.rays, albedo, model, noise_seed=np.random.SeedSequence(self.seed + (5,)).generate_state(1)[0]
        )
        self._static = None
        self._last_n: int | None = None

    def static_buffers(self):
        """Ideal z (H, W) float32 m, mat (H, W) int16, nrm (H, W, 3) float32 of the static scene (cached)."""
        if self._static is None:
            H, W = self.optics.height, self.optics.width
            z = np.full((H, W), np.inf, np.float32)
            mat = np.full((H, W), -1, np.int16)
            nrm = np.zeros((H, W, 3), np.float32)
            bx, pl = scene_mod.to_camera(self.T, boxes=self.scene.boxes, planes=self.scene.planes)
            p = raycast.empty_prims()
            p = raycast.CamPrims(p.caps, p.cap_mat, p.ells, p.ell_mat, bx, self.scene.box_mat, pl, self.scene.plane_mat)
            raycast.render(self.rays, self.optics, p, z, mat, nrm)
            tex = _static_texture(self.T, self.rays, z, mat)
            self.colour.set_static(z, mat, nrm, tex)
            self._static = (z, mat, nrm)
        return self._static

    def exposure_ns(self, n: int) -> float:
        return float(self.clock.exposure_ns(self.host_start_ns, np.array([n]))[0])

    def frame(self, n: int, dynamic: raycast.CamPrims | None, phase: str, colour_hook=None) -> KinectFrame:
        """Frame n (0-based) with ``dynamic`` camera-frame primitives (None: static scene only).

        Frames should be requested in order (auto-exposure state); randomness is keyed
        by (seed, n), so the same n gives the same frame.
        """
        zs, ms, ns = self.static_buffers()
        if dynamic is not None:
            z, mat, nrm = zs.copy(), ms.copy(), ns.copy()
            raycast.render(self.rays, self.optics, dynamic, z, mat, nrm)
            body_mask = z < zs
        else:
            z, mat, nrm = zs, ms, ns
            body_mask = np.zeros(zs.shape, bool)
        rng = np.random.default_rng(self.seed + (4, int(n)))
        depth = kinect.depth_artifacts(z, mat, nrm, self.rays, self.ir, self.model, rng)
        dt = 1.0 / self.clock.fps if self._last_n is None else (n - self._last_n) / self.clock.fps
        if self._last_n is not None and n <= self._last_n:
            self.colour.gain = None
        self._last_n = n
        rgb = self.colour.frame(z, mat, nrm, body_mask, rng, dt, colour_hook)
        ts = self.clock.device_offset_us + int(
            round(n * 1e6 / self.clock.fps + rng.normal(0.0, self.clock.ts_jitter_us))
        )
        lat = self.clock.latency_min_ns + rng.exponential(self.clock.latency_extra_ns)
        host = int(round(self.exposure_ns(n) + lat))
        return KinectFrame(n + 1, ts, host, depth, rgb, phase)
