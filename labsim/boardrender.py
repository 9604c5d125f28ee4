"""The Kinect's image of the calibration board: colour and depth of one frame of a calibration run.

Image model: the printed board (labsim.board albedo) intersected per ray with the true distorted
camera, box-filtered over each pixel's footprint, markers as shaded spheres, a textured wall behind,
exposure gain varying per frame, optical blur, motion blur along the board's image motion over the
exposure, Gaussian read noise, 8-bit quantisation. Depth: the board plane in mm (0 where no board).
Deterministic per (seed, frame).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cached_property

import numpy as np

from labsim.board import Board
from labsim.boardposes import centre_offset
from labsim.optics import Optics, RigidTransform


class BoardRenderer:
    """Renders frames of one run: ``board`` seen by ``optics``; ``read_noise`` grey levels, exposure
    ``exposure_s`` at ``fps`` (motion blur), the wall texture and noise seeded by ``seed``."""

    def __init__(self, board: Board, optics: Optics, seed: int, read_noise: float, exposure_s: float, fps: float):
        self.board = board
        self.optics = optics
        self.seed = int(seed)
        self.read_noise = float(read_noise)
        self.exposure_s = float(exposure_s)
        self.fps = float(fps)
        self._background = self._make_background()

    @cached_property
    def _rays(self) -> np.ndarray:
        """(H, W, 2) float64 undistorted normalised ray coordinates of the pixel centres."""
        return self.optics.rays().astype(np.float64)

    def _make_background(self) -> np.ndarray:
        import cv2

        rng = np.random.default_rng([self.seed, 77])
        o = self.optics
        small = rng.uniform(0.25, 0.55, size=(o.height // 16 + 1, o.width // 16 + 1)).astype(np.float32)
        bg: np.ndarray = cv2.resize(small, (o.width, o.height), interpolation=cv2.INTER_CUBIC)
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

    def render(self, i: int, pose_at: Callable[[float], RigidTransform]) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) uint16 mm) of frame i; ``pose_at(f)`` is T_camera_board at
        (fractional) frame f (the motion over the exposure blurs the image)."""
        import cv2

        rng = np.random.default_rng([self.seed, 1000 + i])
        T = pose_at(i)
        rad, frac, depth = self._render_board(T)
        img: np.ndarray = self._background + frac * (rad - self._background)
        self._draw_markers(img, T)
        img = cv2.GaussianBlur(img, (0, 0), 0.6)
        # motion blur along the image motion of the board centre over the exposure
        dt = self.exposure_s * self.fps  # exposure in frames
        c = centre_offset(self.board)
        a = self.optics.project(pose_at(i - dt / 2).apply(c))
        b = self.optics.project(pose_at(i + dt / 2).apply(c))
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
