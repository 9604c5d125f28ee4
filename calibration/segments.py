"""Static placements of the board: in the colour frames and in the MOCAP export.

The extrinsics run holds the board still at K placements and carries it in
between. A placement in the images is a run of consecutive frames in which the
chessboard is found and its corners move less than ``max_motion_px``; in the
MOCAP export, a run of samples in which the visible points move less than
``max_speed_mm_s``. Placements of the two are paired in time order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ImagePlacement:
    """A static placement seen by the colour camera.

    frames : (F,) int indices into the frame list; corners : (N, 2) mean corners;
    corner_std_px : float, RMS frame-to-frame scatter of the corners.
    """

    frames: tuple[int, ...]
    corners: np.ndarray
    corner_std_px: float


@dataclass(frozen=True)
class MocapPlacement:
    """A static placement in the MOCAP export.

    samples : (first, last+1) sample range; points : (P, 3) mean position of each column
    visible in it, mm; columns : P column names; scatter_mm : (P,) RMS scatter per point.
    """

    samples: tuple[int, int]
    points: np.ndarray
    columns: tuple[str, ...]
    scatter_mm: np.ndarray


def image_placements(
    corners: list[np.ndarray | None], max_motion_px: float = 0.5, min_frames: int = 3
) -> list[ImagePlacement]:
    """Group per-frame corners ((N, 2) or None) into static placements."""
    out: list[ImagePlacement] = []
    run: list[int] = []

    def close():
        if len(run) >= min_frames:
            C = np.stack([corners[i] for i in run])
            mean = C.mean(axis=0)
            std = float(np.sqrt(((C - mean) ** 2).sum(axis=2).mean()))
            out.append(ImagePlacement(tuple(run), mean, std))

    for i, c in enumerate(corners):
        if c is None:
            close()
            run = []
            continue
        if run and float(np.median(np.linalg.norm(c - corners[run[-1]], axis=1))) > max_motion_px:
            close()
            run = []
        run.append(i)
    close()
    return out


def mocap_placements(
    xyz: np.ndarray,
    names: tuple[str, ...],
    rate_hz: float,
    max_speed_mm_s: float = 40.0,
    min_duration_s: float = 0.1,
    min_points: int = 4,
) -> list[MocapPlacement]:
    """Static placements in a (T, C, 3) MOCAP array (NaN = missing).

    A sample is static when the median speed of its visible points is below
    ``max_speed_mm_s``; each point's speed is taken over ±100 ms (so that 2 mm MOCAP noise
    still reads as still), the window clipped to that point's trajectory (a static board's
    trajectories end when it is picked up); static runs shorter than ``min_duration_s`` are dropped,
    and 10 % of each run is trimmed at both ends before averaging.
    Each placement keeps the columns visible in at least half of its samples.
    """
    T, C = xyz.shape[:2]
    h = max(1, int(round(0.1 * rate_hz)))
    speeds = np.full((T, C), np.nan)
    idx = np.arange(T)
    for c in range(C):
        fin = np.isfinite(xyz[:, c]).all(axis=1)
        if fin.sum() < 2:
            continue
        # start / end (inclusive) of the finite run each sample belongs to
        starts = np.where(fin & ~np.r_[False, fin[:-1]], idx, -1)
        ends = np.where(fin & ~np.r_[fin[1:], False], idx, T)
        run_start = np.maximum.accumulate(starts)
        run_end = np.minimum.accumulate(ends[::-1])[::-1]
        a = np.maximum(run_start, idx - h)
        b = np.minimum(run_end, idx + h)
        ok = fin & (b - a >= h)  # a window clipped to the trajectory, at least half as long
        a, b = a[ok], b[ok]
        speeds[ok, c] = np.linalg.norm(xyz[b, c] - xyz[a, c], axis=1) / ((b - a) / rate_hz)
    n_valid = np.isfinite(speeds).sum(axis=1)
    med = np.nanmedian(np.where(n_valid[:, None] > 0, speeds, 0.0), axis=1)  # rows with no point: 0, masked below
    static = (n_valid >= min_points) & (med < max_speed_mm_s)
    out = []
    i = 0
    min_len = max(2, int(min_duration_s * rate_hz))
    while i < T:
        if not static[i]:
            i += 1
            continue
        j = i
        while j < T and static[j]:
            j += 1
        if j - i >= min_len:
            trim = (j - i) // 10
            seg = xyz[i + trim : j - trim]
            vis = np.isfinite(seg).all(axis=2)
            keep = vis.mean(axis=0) >= 0.5
            with np.errstate(invalid="ignore"):
                mean = np.nanmean(seg[:, keep], axis=0)
                scat = np.sqrt(np.nanmean(((seg[:, keep] - mean) ** 2).sum(axis=2), axis=0))
            cols = tuple(n for n, k in zip(names, keep) if k)
            if len(cols) >= min_points:
                out.append(MocapPlacement((i, j), mean, cols, scat))
        i = j
    return out
