"""``pattern`` device: a fast procedural depth + colour source for benchmarks and tests.

A pool of frames is rendered once at ``open()`` (a room: back wall, floor, a
person-sized blob and a ball moving across), with Kinect-like depth — depth from
a quantised disparity (1/8 px steps, f·b = 580 px × 75 mm) plus disparity noise,
a shadow band of holes beside the near object, random dropouts, no reading
beyond 4.5 m — and colour with sensor noise. ``read()`` then only indexes the
pool (and copies the frame, as a driver hands over a fresh buffer), so an
unthrottled benchmark measures the recorder, not the pattern.

Spec ``pattern:key=value,...`` (all optional):
  fps=30          frames per second per stream (0 = as fast as read)
  seed=0          rng seed of the rendered pool
  pool=8          number of distinct frames rendered
  frames=N        deliver N frame pairs, then end normally (DeviceStopped, expected)
  stop_after=N    fault: after N pairs the device reports it stopped (not expected)
  stall_after=N   fault: after N pairs the device silently delivers nothing more
  skip_every=K    fault: the device skips one frame index every K pairs (device gaps)
"""

from __future__ import annotations

import time

import numpy as np

from capture.devices import register_device
from capture.devices.base import DeviceError, DeviceFrame, DeviceInfo, DeviceStopped

W, H = 640, 480
FX = FY = 525.0
CX, CY = (W - 1) / 2, (H - 1) / 2
FB = 580.0 * 75.0  # focal length (px) × baseline (mm): disparity (px) = FB / z (mm)
_INT_KEYS = {"seed", "pool", "frames", "stop_after", "stall_after", "skip_every"}


def parse_opts(rest: str) -> dict[str, float]:
    """'fps=30,seed=1' -> {'fps': 30.0, 'seed': 1}; raises DeviceError naming a bad key."""
    out: dict[str, float] = {}
    for part in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, val = part.partition("=")
        if not eq or key not in _INT_KEYS | {"fps"}:
            raise DeviceError(
                f"pattern device: bad option '{part}'; use key=value with keys fps, {', '.join(sorted(_INT_KEYS))}"
            )
        try:
            out[key] = int(val) if key in _INT_KEYS else float(val)
        except ValueError:
            raise DeviceError(f"pattern device: option {key}='{val}' is not a number") from None
    return out


def render_pool(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Render ``n`` frames. Returns depth (n, H, W) uint16 mm and colour (n, H, W, 3) uint8."""
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    wall = 3400.0 + 0.6 * (xs - CX)  # slightly oblique back wall
    floor_rows = ys > CY + 10
    floor = np.full_like(wall, np.inf)
    floor[floor_rows] = 1100.0 * FY / (ys[floor_rows] - CY)  # camera 1.1 m above the floor
    base = np.minimum(wall, floor)
    base_rgb = np.empty((H, W, 3), np.float32)
    base_rgb[...] = (180.0, 170.0, 150.0)
    base_rgb[..., 0] += 30 * (xs / W)
    base_rgb[floor < wall] = (110.0, 90.0, 70.0)
    depth = np.empty((n, H, W), np.uint16)
    color = np.empty((n, H, W, 3), np.uint8)
    for i in range(n):
        ph = 2 * np.pi * i / n
        z = base.copy()
        rgb = base_rgb.copy()
        # a person-sized blob (torso ellipse + head) moving left-right at ~2 m
        px, pz = CX + 140 * np.sin(ph), 2000.0 + 300 * np.cos(ph)
        torso = ((xs - px) / 55) ** 2 + ((ys - 250) / 110) ** 2 < 1
        head = ((xs - px) / 28) ** 2 + ((ys - 115) / 32) ** 2 < 1
        body = torso | head
        z[body] = pz - 80 * np.sqrt(np.clip(1 - ((xs[body] - px) / 60) ** 2, 0, 1))
        rgb[torso] = (40.0, 70.0, 160.0)
        rgb[head] = (200.0, 160.0, 130.0)
        # a ball nearer the camera
        bx, by = CX - 180 * np.cos(ph), 330 + 40 * np.sin(2 * ph)
        ball = (xs - bx) ** 2 + (ys - by) ** 2 < 30**2
        z[ball] = 1300.0
        rgb[ball] = (220.0, 40.0, 40.0)
        # Kinect-like depth: quantised noisy disparity, shadow holes, dropouts, range limit
        disp = FB / z + rng.normal(0, 0.04, z.shape).astype(np.float32)
        zq = FB / (np.round(disp * 8) / 8)
        near = body | ball
        shadow = np.zeros_like(near)
        shadow[:, :-8] = near[:, 8:] & ~near[:, :-8]  # holes left of near objects' left edges
        holes = shadow | (rng.random(z.shape) < 0.01) | (zq > 4500)
        zq[holes] = 0
        depth[i] = np.clip(zq, 0, 65535).astype(np.uint16)
        color[i] = np.clip(rgb + rng.normal(0, 2.0, rgb.shape), 0, 255).astype(np.uint8)
    return depth, color


class PatternDevice:
    """Procedural device; see module docstring. Not a virtual-clock device (real time pacing)."""

    virtual_clock = False

    def __init__(self, rest: str = "", *, fps: float | None = None, **_ignored) -> None:
        self.opts = parse_opts(rest)
        if fps is not None:
            self.opts["fps"] = float(fps)
        self.fps = float(self.opts.get("fps", 30.0))
        if self.fps < 0:
            raise DeviceError(f"pattern device: fps={self.fps} must be >= 0 (0 = unthrottled)")
        self.pool_n = int(self.opts.get("pool", 8))
        if self.pool_n < 1:
            raise DeviceError("pattern device: pool must be >= 1")
        self._depth: np.ndarray | None = None
        self._color: np.ndarray | None = None
        self._tick = 0  # pairs delivered
        self._index = 0  # device frame index of the next pair
        self._t0 = 0.0

    def open(self) -> DeviceInfo:
        rng = np.random.default_rng(int(self.opts.get("seed", 0)))
        self._depth, self._color = render_pool(self.pool_n, rng)
        self._depth.setflags(write=False)
        self._color.setflags(write=False)
        return DeviceInfo(
            uri="pattern:" + ",".join(f"{k}={v}" for k, v in sorted(self.opts.items())),
            vendor="kinlab",
            name="procedural pattern",
            serial="pattern-0",
            width=W,
            height=H,
            fps=self.fps,
            K=((FX, 0.0, CX), (0.0, FY, CY), (0.0, 0.0, 1.0)),
            D=(0.0, 0.0, 0.0, 0.0, 0.0),
            notes=(("depth_registration", "depth_to_color (synthetic)"), ("depth_color_sync", "on")),
        )

    def start(self) -> None:
        self._t0 = time.monotonic()

    def read(self, timeout_s: float) -> list[DeviceFrame]:
        o = self.opts
        if "frames" in o and self._tick >= o["frames"]:
            raise DeviceStopped(f"pattern device: end after {self._tick} frame pairs", expected=True)
        if "stop_after" in o and self._tick >= o["stop_after"]:
            raise DeviceStopped(f"pattern device stopped delivering after {self._tick} frame pairs (fault injection)")
        if "stall_after" in o and self._tick >= o["stall_after"]:
            time.sleep(timeout_s)
            return []
        if self.fps > 0:
            wait = self._t0 + self._tick / self.fps - time.monotonic()
            if wait > timeout_s:
                time.sleep(timeout_s)
                return []
            if wait > 0:
                time.sleep(wait)
        if o.get("skip_every") and self._tick and self._tick % o["skip_every"] == 0:
            self._index += 1
        idx = self._index
        period_us = 1e6 / (self.fps or 30.0)
        ts = int(round(idx * period_us))
        k = idx % self.pool_n
        assert self._depth is not None and self._color is not None, "open() first"
        # fresh arrays, as a real driver hands over: the recorder's memory use is then the real one
        out = [
            DeviceFrame("depth", idx, ts, self._depth[k].copy()),
            DeviceFrame("color", idx, ts + 100, self._color[k].copy()),
        ]
        self._tick += 1
        self._index += 1
        return out

    def begin_trial(self) -> str | None:
        return None

    def stop(self) -> None:
        pass

    def close(self) -> None:
        self._depth = self._color = None


register_device("pattern", lambda rest, **opts: PatternDevice(rest, **opts))
