"""Kinect v1 sensor model: what the OpenNI2 depth (registered to colour) and colour streams deliver.

Depth, from the ideal z-buffer (labsim.raycast) of body + scene, in this order:

1. **Projector shadow and IR-camera occlusion.** The IR projector sits 7.5 cm to the
   right (+x) of the IR camera and the IR camera 2.5 cm to the left of the colour
   camera (whose frame the registered depth uses). A surface point gets a depth only if
   both see it: a scan-line test in each viewpoint (``shadow_scan``) leaves holes on the
   *left* of foreground objects (projector shadow, width ∝ baseline·(1/z_f − 1/z_b)) and
   thin ones on their right (IR-camera occlusion).
2. **Disparity measurement.** Depth comes from disparity ``d = fb / z`` (``fb`` = IR focal
   length × baseline ≈ 580 px × 0.075 m); the sensor adds noise to ``d`` (per-pixel
   temporal ``sigma_disp`` plus a per-frame blotchy field ``sigma_disp_field``) and
   quantises it to 1/8 px, so the axial error and the depth step grow ∝ z²
   (Khoshelham & Elberink 2012, Eq. 9: σ_z = z²·σ_d / fb). Matching outliers: a share
   ``outlier_p`` of the pixels, in blocks of ``outlier_cell`` px, is off by ±``outlier_steps``
   quanta (the heavy tail of the real error; bench/sim_vs_real.py, docs/sensor-model.md).
3. **Blurred, jagged contours.** Beside every shadow/occlusion hole the 9×9 correlation
   window sees part of the unlit pattern, so matching fails there too with a probability
   falling from ``shadow_grow_p`` to 0 over ``shadow_grow_px`` pixels (projector shadows only). The window also fattens foreground objects:
   at a depth discontinuity a background pixel next to the foreground takes the
   foreground depth with probability ``edge_fatten``, or is lost with ``edge_hole``.
   Narrow gaps are not resolved: where a farther surface shows through a gap of at most ``gap_fill_px``
   pixels (along a row or a column) between two nearer surfaces less than ``gap_fill_dz_m`` apart in
   depth, the window sees the near pattern on both sides and the gap takes their depth (interpolated):
   an arm against the torso, the legs at the knees and shoes merge as on real people (bench/sim_vs_real.py).
4. **Invalid pixels**: outside ``near_m``–``far_m``; on IR-dark or specular materials
   (black screen, glass, dark hair, in blotches); at grazing incidence; outside the
   registration window (the IR camera's field of view mapped into the colour image).

Colour: albedo × (ambient + Lambert) shading, auto-exposure that adapts over ~0.5 s,
vignetting, sensor noise, slight demosaicing blur, sRGB gamma; the same distorted
rays as depth, so lens distortion (labsim.optics) is in both images.

Timing: ``KinectClock`` — 30 Hz frames from the device crystal (drift vs host), device
timestamps in µs with small jitter and an arbitrary offset, host arrival after a
one-sided USB/driver latency.

API
---
``KinectModel`` (frozen parameters), ``KinectClock`` (frozen),
``depth_artifacts(z, mat, nrm, rays, ir, model, rng) -> (H, W) uint16 mm``,
``ColourRenderer(optics, rays, albedo, texture, model)`` with ``.static(z, mat, nrm, world_pts)``
and ``.frame(z, mat, nrm, rng) -> (H, W, 3) uint8``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numba as nb
import numpy as np

from labsim.errors import LabsimError


@dataclass(frozen=True)
class KinectModel:
    """Parameters of the Kinect v1 depth and colour model (see module docstring).

    Values marked *calibrated* were chosen by bench/sim_realism.py against the real
    recording ../shared/data/oni/kinect_room_12frames.oni (docs/sensor-model.md).
    """

    fb: float = 43.5  # IR focal length (px) × projector baseline (m)
    disp_step: float = 0.125  # disparity quantisation (px)
    sigma_disp: float = 0.030  # px, per-pixel temporal disparity noise (calibrated)
    sigma_disp_field: float = 0.012  # px, per-frame low-frequency disparity noise (calibrated)
    projector_x_m: float = 0.040  # projector relative to the colour camera (+x): effective value (calibrated;
    # physically ≈ 0.05 m = 7.5 cm from the IR camera, which is 2.5 cm left of colour)
    ir_camera_x_m: float = -0.018  # IR camera relative to the colour camera: effective value (calibrated;
    # the physical 2.5 cm, less the cracks OpenNI's registration fills)
    near_m: float = 0.5
    far_m: float = 4.5
    shadow_grow_px: int = 1  # matching also fails this far beside a projector shadow (calibrated)
    shadow_grow_p: float = 0.5  # loss probability right beside the shadow, falling linearly (calibrated)
    edge_rel: float = 0.04  # |Δz|/z that counts as a depth discontinuity
    edge_fatten: float = 0.45  # calibrated
    edge_hole: float = 0.30  # calibrated
    grazing_cos: float = 0.10  # below: no depth
    grazing_soft_cos: float = 0.22  # below: depth lost with rising probability
    ir_ok: float = 0.6  # IR reflectance at/above which no depth is lost
    outlier_p: float = 0.003  # share of pixels in matching-outlier patches (calibrated, bench/sim_vs_real.py)
    outlier_steps: int = 2  # their disparity error, in quanta of disp_step (sign random per patch)
    outlier_cell: int = 3  # patch size (px): the correlation window mislocks over a small block
    gap_fill_px: int = 6  # gaps up to this wide (px at 640×480) between near surfaces take their depth (0: off)
    gap_fill_dz_m: float = 0.15  # ... when the two sides lie less than this apart in depth
    registration_window: tuple[int, int, int, int] = (15, 600, 41, 477)  # u0, u1, v0, v1 (calibrated)
    rgb_noise: float = 2.2  # 8-bit levels
    exposure_target: float = 0.20  # mean linear intensity auto-exposure aims at
    exposure_tau_s: float = 0.5
    fps: float = 30.0

    def __post_init__(self) -> None:
        for k in ("fb", "disp_step", "near_m", "far_m", "fps"):
            if not (getattr(self, k) > 0):
                raise LabsimError(f"kinect model: {k} must be > 0, got {getattr(self, k)}")
        for k in ("sigma_disp", "sigma_disp_field", "rgb_noise", "edge_fatten", "edge_hole"):
            if not (getattr(self, k) >= 0):
                raise LabsimError(f"kinect model: {k} must be >= 0, got {getattr(self, k)}")
        if self.far_m <= self.near_m:
            raise LabsimError(f"kinect model: far_m ({self.far_m}) must exceed near_m ({self.near_m})")
        if not (isinstance(self.shadow_grow_px, int) and 1 <= self.shadow_grow_px <= 16):
            raise LabsimError(f"kinect model: shadow_grow_px must be an integer 1–16, got {self.shadow_grow_px!r}")
        if not (0 <= self.outlier_p <= 1):
            raise LabsimError(f"kinect model: outlier_p must be within [0, 1], got {self.outlier_p}")
        if not (isinstance(self.outlier_steps, int) and isinstance(self.outlier_cell, int) and self.outlier_cell >= 1):
            raise LabsimError("kinect model: outlier_steps and outlier_cell must be integers (outlier_cell >= 1)")
        if self.edge_fatten + self.edge_hole > 1:
            raise LabsimError("kinect model: edge_fatten + edge_hole must be <= 1")
        if not (isinstance(self.gap_fill_px, int) and 0 <= self.gap_fill_px <= 32 and self.gap_fill_dz_m >= 0):
            raise LabsimError(
                f"kinect model: gap_fill_px must be an integer 0–32 and gap_fill_dz_m >= 0, got "
                f"{self.gap_fill_px!r}, {self.gap_fill_dz_m!r}"
            )


@dataclass(frozen=True)
class KinectClock:
    """Frame timing: frame n (0-based) is exposed at host time ``t0 + n / fps / (1 + drift)``;
    its device timestamp is ``offset_us + n · 1e6 / fps + jitter`` (µs, the device's own
    crystal); the host receives it ``latency_min_ns + Exp(latency_extra_ns)`` later."""

    fps: float = 30.0
    device_offset_us: int = 0
    drift_ppm: float = 12.0
    ts_jitter_us: float = 35.0
    latency_min_ns: int = 14_000_000
    latency_extra_ns: int = 2_500_000

    def __post_init__(self) -> None:
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise LabsimError(f"kinect clock: fps must be > 0, got {self.fps}")
        if self.latency_min_ns < 0 or self.latency_extra_ns < 0 or self.ts_jitter_us < 0:
            raise LabsimError("kinect clock: latencies and jitter must be >= 0")

    @classmethod
    def random(
        cls, rng: np.random.Generator, fps: float = 30.0, device_serial: str | None = None, host: str | None = None
    ) -> KinectClock:
        """A realistic clock. The device offset is drawn from ``rng`` (it changes with every power-up); with
        ``device_serial`` and ``host`` the crystal drift belongs to the device and the USB/driver latency to
        the device on that host (:func:`device_host_timing`), the same for every trial of that pair — as
        real hardware has it. Without them (older callers) all four come from ``rng``."""
        off = int(rng.integers(10**6, 10**10))
        drift, lat, extra = float(rng.uniform(-30, 30)), int(rng.uniform(10e6, 18e6)), int(rng.uniform(1e6, 4e6))
        if device_serial is not None and host is not None:
            drift, lat, extra = device_host_timing(device_serial, host)
        return cls(fps=fps, device_offset_us=off, drift_ppm=drift, latency_min_ns=lat, latency_extra_ns=extra)

    def exposure_ns(self, t0_ns: int, n: np.ndarray) -> np.ndarray:
        """(N,) true host times (float ns) of frames n (0-based)."""
        return t0_ns + np.asarray(n, float) * 1e9 / self.fps / (1.0 + self.drift_ppm * 1e-6)


def device_host_timing(device_serial: str, host: str) -> tuple[float, int, int]:
    """(drift_ppm, latency_min_ns, latency_extra_mean_ns) of Kinect ``device_serial`` on ``host``.

    The crystal's drift (±30 ppm) is the device's own; the minimum USB/driver latency between exposure and
    the host's receipt of a frame (10–18 ms) and the mean of its exponential jitter (1–4 ms) belong to the
    device on that host's USB controller and driver. Deterministic in the two names (CRC-32), independent
    of any trial seed: every trial of a session day shares them, as the hardware does.
    """
    import zlib

    if not (isinstance(device_serial, str) and device_serial and isinstance(host, str) and host):
        raise LabsimError(
            f"kinect clock: device serial and host must be non-empty strings, got {device_serial!r}, {host!r}"
        )
    dev = np.random.default_rng([zlib.crc32(device_serial.encode()), 0x4B1])
    pair = np.random.default_rng([zlib.crc32(device_serial.encode()), zlib.crc32(host.encode()), 0x115B])
    return float(dev.uniform(-30, 30)), int(pair.uniform(10e6, 18e6)), int(pair.uniform(1e6, 4e6))


#: the virtual lab's Kinect and recording host unless a caller names others
DEFAULT_DEVICE_SERIAL = "A00366A08721045A"
DEFAULT_HOST = "kinlab-recorder-1"


@nb.njit(cache=True)
def shadow_scan(z: np.ndarray, x: np.ndarray, b: float) -> np.ndarray:
    """(H, W) bool: pixels a viewpoint at +b (m, along camera x) does NOT see.

    z (H, W) depth (m, inf = nothing), x (H, W) normalised x of each pixel's ray.
    A point seen at normalised x with depth z appears at ``x - b / z`` from the other
    viewpoint; scanning away from the viewpoint's side, a point is hidden when a
    nearer point already occupies that or a farther position (order violated).
    """
    H, W = z.shape
    out = np.zeros((H, W), dtype=np.bool_)
    for v in range(H):
        if b > 0:
            m = 1e30
            for u in range(W - 1, -1, -1):
                zz = z[v, u]
                if not np.isfinite(zz):
                    continue
                xp = x[v, u] - b / zz
                if xp >= m:
                    out[v, u] = True
                else:
                    m = xp
        else:
            m = -1e30
            for u in range(W):
                zz = z[v, u]
                if not np.isfinite(zz):
                    continue
                xp = x[v, u] - b / zz
                if xp <= m:
                    out[v, u] = True
                else:
                    m = xp
    return out


def _field(rng: np.random.Generator, H: int, W: int, cell: int = 8) -> np.ndarray:
    """(H, W) float32 smooth N(0, ~1) noise (blotches of about ``cell`` px)."""
    lo = rng.standard_normal((H // cell + 2, W // cell + 2), dtype=np.float32)
    up = cv2.resize(lo, (W + 2 * cell, H + 2 * cell), interpolation=cv2.INTER_LINEAR)
    return up[cell : cell + H, cell : cell + W] * 1.6


@nb.njit(cache=True)
def _depth_kernel(
    z,
    mat,
    nrm,
    rays,
    ir,
    hidden,
    shadow,
    r_edge,
    noise,
    field,
    blot,
    fb,
    step,
    edge_rel,
    p_fat,
    p_hole,
    ir_ok,
    g_lo,
    g_hi,
    near,
    far,
    u0,
    u1,
    v0,
    v1,
    grow,
    grow_p,
    r_grow,
    outl,
):
    H, W = z.shape
    out = np.zeros((H, W), np.uint16)
    dist_r = np.empty(W, np.int64)
    dist_l = np.empty(W, np.int64)
    for v in range(max(v0, 0), min(v1 + 1, H)):
        # distance along the row to the nearest projector-shadow pixel, right and left
        nxt = 10**6
        for u in range(W - 1, -1, -1):
            if shadow[v, u]:
                nxt = u
            dist_r[u] = nxt - u
        prev = -(10**6)
        for u in range(W):
            if shadow[v, u]:
                prev = u
            dist_l[u] = u - prev
        for u in range(max(u0, 0), min(u1 + 1, W)):
            zz = z[v, u]
            m = mat[v, u]
            if not np.isfinite(zz) or m < 0 or hidden[v, u]:
                continue
            dmin = min(dist_r[u], dist_l[u])
            if dmin <= grow and r_grow[v, u] < grow_p * (1.0 - (dmin - 1) / grow):
                continue
            # nearest depth in the 3x3 window (edge fattening / loss at discontinuities)
            zmin = zz
            for dv in range(-1, 2):
                for du in range(-1, 2):
                    a, b = v + dv, u + du
                    if 0 <= a < H and 0 <= b < W:
                        zn = z[a, b]
                        if zn < zmin:
                            zmin = zn
            if zz - zmin > edge_rel * zz:
                r = r_edge[v, u]
                if r < p_fat:
                    zz = zmin
                elif r < p_fat + p_hole:
                    continue
            # surface: IR reflectance and incidence angle; lost in blotches
            x, y = rays[v, u, 0], rays[v, u, 1]
            c = abs(nrm[v, u, 0] * x + nrm[v, u, 1] * y + nrm[v, u, 2]) / np.sqrt(x * x + y * y + 1.0)
            p = (ir_ok - ir[m]) / ir_ok
            pg = (g_hi - c) / (g_hi - g_lo)
            if pg > p:
                p = pg
            if p > 0.0:
                ub = 1.0 / (1.0 + np.exp(-1.702 * blot[v, u]))  # ≈ Φ(blot): uniform blotch field
                if ub < p:
                    continue
            d = fb / zz + noise[v, u] + field[v, u] + outl[v, u]
            dq = np.floor(d / step + 0.5) * step
            if dq <= 0.0:
                continue
            zq = fb / dq
            if zq < near or zq > far:
                continue
            out[v, u] = np.uint16(np.floor(zq * 1000.0 + 0.5))
    return out


@nb.njit(cache=True)
def _fill_line_gaps(z, mat, nrm, g, rel, dz_max, transpose):
    """In place: along rows (or columns with ``transpose``), runs of ≤ g pixels farther (by ``rel``·z) than the
    nearer pixels bounding them on both sides, whose depths differ by < dz_max, take the interpolated depth and
    the material/normal of the nearer side they are closest to."""
    H, W = z.shape
    n_lines, n_len = (W, H) if transpose else (H, W)
    for a in range(n_lines):
        u = 1
        while u < n_len - 1:
            v0, u0 = (u - 1, a) if transpose else (a, u - 1)
            zl = z[v0, u0]
            v1, u1 = (u, a) if transpose else (a, u)
            if not (np.isfinite(zl) and z[v1, u1] > zl * (1.0 + rel)):
                u += 1
                continue
            k = u
            zmin = np.inf
            while k < n_len and k - u <= g:
                vk, uk = (k, a) if transpose else (a, k)
                if z[vk, uk] <= zl * (1.0 + rel):
                    break
                zmin = min(zmin, z[vk, uk])
                k += 1
            if k >= n_len or k - u > g or k == u:
                u = k if k > u else u + 1
                continue
            vk, uk = (k, a) if transpose else (a, k)
            zr = z[vk, uk]
            if zmin > zr * (1.0 + rel) and abs(zr - zl) < dz_max:
                n = k - u + 1
                for j in range(u, k):
                    f = (j - u + 1) / n
                    vj, uj = (j, a) if transpose else (a, j)
                    z[vj, uj] = zl + f * (zr - zl)
                    vs, us = (v0, u0) if f < 0.5 else (vk, uk)
                    mat[vj, uj] = mat[vs, us]
                    for c in range(3):
                        nrm[vj, uj, c] = nrm[vs, us, c]
            u = k


def fill_gaps(z: np.ndarray, mat: np.ndarray, nrm: np.ndarray, model: KinectModel):
    """Copies of (z, mat, nrm) with the narrow gaps filled (module docstring, step 3); unchanged if gap_fill_px = 0."""
    if model.gap_fill_px <= 0:
        return z, mat, nrm
    z2, m2, n2 = z.copy(), mat.copy(), np.ascontiguousarray(nrm).copy()
    for tr in (False, True):
        _fill_line_gaps(z2, m2, n2, model.gap_fill_px, model.edge_rel, model.gap_fill_dz_m, tr)
    return z2, m2, n2


def depth_artifacts(
    z: np.ndarray,
    mat: np.ndarray,
    nrm: np.ndarray,
    rays: np.ndarray,
    ir: np.ndarray,
    model: KinectModel,
    rng: np.random.Generator,
) -> np.ndarray:
    """Kinect depth (H, W) uint16 mm (0 = no depth) from the ideal z-buffer (steps 1–4 of the module docstring).

    Parameters
    ----------
    z : (H, W) float32 ideal depth, metres, +inf where nothing was hit.
    mat : (H, W) int16 material id (-1 none); nrm : (H, W, 3) float32 unit normals (camera frame).
    rays : (H, W, 2) undistorted normalised pixel coordinates.
    ir : (M,) IR reflectance per material.
    rng : all randomness of this frame (drawn in a fixed order).
    """
    H, W = z.shape
    z, mat, nrm = fill_gaps(z, mat, nrm, model)
    x = rays[..., 0]
    shadow = shadow_scan(z, x, model.projector_x_m)
    hidden = shadow | shadow_scan(z, x, model.ir_camera_x_m)
    r_edge = rng.random((H, W), dtype=np.float32)
    r_grow = rng.random((H, W), dtype=np.float32)
    noise = rng.standard_normal((H, W), dtype=np.float32) * np.float32(model.sigma_disp)
    field = _field(rng, H, W) * np.float32(model.sigma_disp_field)
    blot = _field(rng, H, W, cell=6)
    # outliers from a jumped copy of the stream: ``rng`` itself is not advanced, so every other draw of this
    # frame (noise, holes, and the colour and timestamps a caller draws next) stays as it was before outliers
    # numpy stub: bit_generator is typed as the BitGenerator base, which lacks jumped(); PCG64 (default_rng) has it
    outl = _outliers(np.random.Generator(rng.bit_generator.jumped()), H, W, model)  # type: ignore[attr-defined]
    u0, u1, v0, v1 = model.registration_window
    return _depth_kernel(
        z,
        mat,
        nrm,
        rays,
        np.asarray(ir, np.float64),
        hidden,
        shadow,
        r_edge,
        noise,
        field,
        blot,
        model.fb,
        model.disp_step,
        model.edge_rel,
        model.edge_fatten,
        model.edge_hole,
        model.ir_ok,
        model.grazing_cos,
        model.grazing_soft_cos,
        model.near_m,
        model.far_m,
        u0,
        u1,
        v0,
        v1,
        model.shadow_grow_px,
        model.shadow_grow_p,
        r_grow,
        outl,
    )


def _outliers(rng: np.random.Generator, H: int, W: int, model: KinectModel) -> np.ndarray:
    """(H, W) float32 disparity error (px) of matching outliers: on a grid of ``outlier_cell``-px blocks (offset
    at random each frame) each block is, with probability ``outlier_p``, off by ``±outlier_steps·disp_step``
    (sign at random), 0 elsewhere — so a pixel is an outlier with probability exactly ``outlier_p``."""
    c = model.outlier_cell
    oy, ox = (int(k) for k in rng.integers(0, c, 2))
    gh, gw = H // c + 2, W // c + 2
    u = rng.random((gh, gw))
    s = np.where(rng.random((gh, gw)) < 0.5, -1.0, 1.0)
    blk = np.where(u < model.outlier_p, s * model.outlier_steps * model.disp_step, 0.0).astype(np.float32)
    return np.ascontiguousarray(np.repeat(np.repeat(blk, c, 0), c, 1)[oy : oy + H, ox : ox + W])


@nb.njit(cache=True)
def _expose(static, body, body_mask, vig, gain, lut, bank, dy, dx):
    """Composite (body over static radiance), exposure, vignetting, sRGB LUT and sensor noise → (H, W, 3) uint8."""
    H, W, _ = static.shape
    out = np.empty((H, W, 3), np.uint8)
    for v in range(H):
        vv = (v - dy) % H
        for u in range(W):
            uu = (u - dx) % W
            g = vig[v, u] * gain
            src = body if body_mask[v, u] else static
            for c in range(3):
                q = int(src[v, u, c] * g * 4095.0)
                if q > 4095:
                    q = 4095
                elif q < 0:
                    q = 0
                val = int(lut[q]) + int(bank[vv, uu, c])
                out[v, u, c] = 0 if val < 0 else (255 if val > 255 else val)
    return out


class ColourRenderer:
    """Colour image of the Kinect (see module docstring). Static scene shading is computed once."""

    LIGHT = np.array([0.25, -0.75, -0.6])  # camera frame: from above (−y), slightly right, towards the camera

    def __init__(self, rays: np.ndarray, albedo: np.ndarray, model: KinectModel, noise_seed: int):
        self.rays = rays
        self.albedo = albedo.astype(np.float32)
        self.model = model
        H, W, _ = rays.shape
        L = self.LIGHT / np.linalg.norm(self.LIGHT)
        self.L = L.astype(np.float32)
        r2 = rays[..., 0] ** 2 + rays[..., 1] ** 2
        self.vignette = (1.0 - 0.35 * r2).astype(np.float32)[..., None]
        self.gain: float | None = None
        lut = np.clip((np.arange(4096, dtype=np.float64) / 4095.0) ** (1 / 2.2) * 255.0 + 0.5, 0, 255)
        self.lut = lut.astype(np.uint8)
        nrng = np.random.default_rng(noise_seed)
        self.noise_bank = [
            np.clip(nrng.normal(0.0, model.rgb_noise, (H, W, 3)), -127, 127).astype(np.int16) for _ in range(4)
        ]
        self.static_rad: np.ndarray | None = None  # set_static() sets both
        self.static_z: np.ndarray | None = None

    def shade(self, mat: np.ndarray, nrm: np.ndarray, tex: np.ndarray | None = None) -> np.ndarray:
        """(…, 3) linear radiance of surface pixels with materials mat, normals nrm."""
        a = self.albedo[np.where(mat >= 0, mat, 0)]
        lam = np.clip(nrm @ self.L, 0.0, 1.0)
        s = 0.45 + 0.65 * lam
        rad = a * s[..., None]
        if tex is not None:
            rad = rad * tex[..., None]
        rad[mat < 0] = 0.0
        return rad.astype(np.float32)

    def set_static(self, z: np.ndarray, mat: np.ndarray, nrm: np.ndarray, tex: np.ndarray) -> None:
        self.static_z = z
        self.static_rad = self.shade(mat, nrm, tex)

    def frame(
        self,
        z: np.ndarray,
        mat: np.ndarray,
        nrm: np.ndarray,
        body_mask: np.ndarray,
        rng: np.random.Generator,
        dt_s: float,
        hook=None,
    ) -> np.ndarray:
        """(H, W, 3) uint8 RGB of one frame; ``body_mask`` marks pixels where a moving object is the nearest
        surface; ``hook(rad, z, mat, nrm)`` may paint into the linear radiance in place."""
        static_rad = self.static_rad
        if static_rad is None:
            raise LabsimError("colour camera: set_static() the room before rendering a frame")
        if hook is not None:
            rad = static_rad.copy()
            if body_mask.any():
                rad[body_mask] = self.shade(mat[body_mask], nrm[body_mask])
            hook(rad, z, mat, nrm)
            mean = float(rad[::8, ::8].mean())
            brad, bmask = rad, np.zeros(body_mask.shape, np.bool_)
        else:
            # composite lazily: static radiance + shaded body pixels (no full-image copy)
            brad = np.zeros_like(static_rad)
            if body_mask.any():
                brad[body_mask] = self.shade(mat[body_mask], nrm[body_mask])
            sub = static_rad[::8, ::8].copy()
            ms = body_mask[::8, ::8]
            sub[ms] = brad[::8, ::8][ms]
            mean = float(sub.mean())
            bmask = body_mask
        target_gain = self.model.exposure_target / max(mean, 1e-4)
        if self.gain is None:
            self.gain = target_gain
        else:
            k = 1.0 - math.exp(-dt_s / self.model.exposure_tau_s)
            self.gain += k * (target_gain - self.gain)
        g = self.gain * float(np.exp(rng.normal(0.0, 0.01)))
        bank = self.noise_bank[int(rng.integers(len(self.noise_bank)))]
        H, W = body_mask.shape
        dx, dy = int(rng.integers(0, W)), int(rng.integers(0, H))
        base = static_rad if hook is None else brad
        out = _expose(base, brad, bmask, self.vignette[..., 0], np.float32(g), self.lut, bank, dy, dx)
        return cv2.GaussianBlur(out, (3, 3), 0.6)
