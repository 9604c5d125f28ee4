"""Face blurring of colour frames: the head box from the head joint, pixelated on a fixed grid.

The head joint ``H`` (camera frame; ground truth where the trial has it, else the tracker's) is the
centre of a cube of half-size ``R = r_head × (1 + margin)``; its 8 corners are projected with the
calibration's lens model (:func:`calibration.camera.project_points`, the one projection of the
project) and their bounding box, widened outwards to the :data:`GRID` (16 px), is the head box.

* ``r_head`` = :data:`HEAD_RADIUS_PER_NECK` × the trial's median neck–head distance ``|H − N|``
  (a head's half-height is about 0.6 of the distance from the neck joint to the head centre:
  0.12 m of 0.2 m), :data:`HEAD_RADIUS_DEFAULT_M` where the neck is never seen;
* ``margin`` = :data:`MARGIN` of the source: 0.3 for ground truth (marker mid-points, cm-exact),
  0.8 for the tracker (its head may be several cm off).

The box is **pixelated**: blocks of ``B`` px (a multiple of the grid: ``B = 16 × max(1, round(w / 64))``
for a box ``w`` px wide, so a head is at most ~4–5 blocks across at any range) are replaced by their
mean colour. Blocks start on the 16-px grid, so *every 16 × 16 grid block inside a blurred box is a
single colour*: :func:`is_blurred` checks exactly that (``kinlab dataset verify``); a camera image is
never constant over 16 × 16 px where a face is (sensor noise alone prevents it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRID = 16
HEAD_RADIUS_PER_NECK = 0.6
HEAD_RADIUS_DEFAULT_M = 0.12
MARGIN = {"groundtruth": 0.3, "tracking": 0.8}


@dataclass(frozen=True)
class Box:
    """Pixel box [x0, x1) × [y0, y1), grid-aligned and clipped to the image."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def empty(self) -> bool:
        return self.x1 <= self.x0 or self.y1 <= self.y0

    def to_list(self) -> list[int]:
        return [self.x0, self.y0, self.x1, self.y1]

    @classmethod
    def from_list(cls, v: list[int]) -> Box:
        return cls(*(int(a) for a in v))


def head_radius_m(H: np.ndarray, N: np.ndarray) -> float:
    """Head radius (m) from head and neck joints H, N (T, 3) metres (NaN where unseen)."""
    d = np.linalg.norm(np.asarray(H, float) - np.asarray(N, float), axis=-1)
    d = d[np.isfinite(d) & (d > 0.05) & (d < 0.5)]
    return HEAD_RADIUS_PER_NECK * float(np.median(d)) if d.size else HEAD_RADIUS_DEFAULT_M


def _grid_box(x0: float, y0: float, x1: float, y1: float, width: int, height: int) -> Box:
    gx0 = max(0, int(math.floor(x0 / GRID)) * GRID)
    gy0 = max(0, int(math.floor(y0 / GRID)) * GRID)
    gx1 = min(width, int(math.ceil(x1 / GRID)) * GRID)
    gy1 = min(height, int(math.ceil(y1 / GRID)) * GRID)
    return Box(gx0, gy0, max(gx0, gx1), max(gy0, gy1))


def head_box(
    H_m: np.ndarray, radius_m: float, margin: float, K: np.ndarray, dist: np.ndarray, width: int, height: int
) -> Box | None:
    """The grid-aligned head box of head centre ``H_m`` (3,) camera frame metres; None where H is not
    finite (no head position). An empty box: the head is out of view. A head closer to the camera
    plane than R covers the whole image (its corners have no projection)."""
    H = np.asarray(H_m, float)
    if not np.all(np.isfinite(H)):
        return None
    R = radius_m * (1.0 + margin)
    if H[2] <= -R:
        return Box(0, 0, 0, 0)  # behind the camera
    if H[2] - R <= 0.05:
        return Box(0, 0, width, height)
    c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float) * R + H
    from calibration.camera import project_points

    uv = project_points(c, K, dist)
    if not np.all(np.isfinite(uv)):
        return Box(0, 0, width, height)
    return _grid_box(uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max(), width, height)


def expand(box: Box, frac: float, width: int, height: int) -> Box:
    """A box grown by ``frac`` of its size on every side, re-aligned to the grid (detector hits)."""
    w, h = box.x1 - box.x0, box.y1 - box.y0
    return _grid_box(box.x0 - frac * w, box.y0 - frac * h, box.x1 + frac * w, box.y1 + frac * h, width, height)


def block_size(box: Box) -> int:
    return GRID * max(1, round((box.x1 - box.x0) / (4 * GRID)))


def pixelate(img: np.ndarray, box: Box) -> None:
    """Replace each block of the box in ``img`` (H, W, 3) uint8 by its mean colour, in place."""
    if box.empty:
        return
    B = block_size(box)
    for y in range(box.y0, box.y1, B):
        y1 = min(y + B, box.y1)
        for x in range(box.x0, box.x1, B):
            x1 = min(x + B, box.x1)
            blk = img[y:y1, x:x1]
            blk[...] = np.round(blk.reshape(-1, img.shape[2]).mean(axis=0)).astype(img.dtype)


def is_blurred(img: np.ndarray, box: Box) -> bool:
    """True if every 16 × 16 grid block of ``box`` in ``img`` (H, W, C) is one colour (see module docstring)."""
    if box.empty:
        return True
    sub = img[box.y0 : box.y1, box.x0 : box.x1].astype(np.int16)
    h, w = sub.shape[:2]
    for y in range(0, h, GRID):
        for x in range(0, w, GRID):
            blk = sub[y : y + GRID, x : x + GRID].reshape(-1, sub.shape[2])
            if np.any(blk != blk[0]):
                return False
    return True


def blurred_mask(img: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels in a 16 × 16 grid block of one colour (what the blur leaves; for benches)."""
    H, W = img.shape[:2]
    out = np.zeros((H, W), bool)
    for y in range(0, H, GRID):
        for x in range(0, W, GRID):
            blk = img[y : y + GRID, x : x + GRID].reshape(-1, img.shape[2])
            if np.all(blk == blk[0]):
                out[y : y + GRID, x : x + GRID] = True
    return out
