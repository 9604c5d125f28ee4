"""Which markers move together: near-constant mutual distances, measured from the data.

Markers on one rigid segment keep their mutual distance; skin and marker wobble
make it *nearly* constant (a few mm). Two views, both from the data alone (never from
marker names):

- :func:`distance_stats` / :func:`donors`: every pair over the whole trial (median and
  robust spread) — the distance-constraint checks of cleaning use these.
- :func:`local_spread`: the spread of the distance between one marker and its
  candidates over the measured frames *around one gap* — gap filling chooses its donors by
  this, so a donor group is rigid where the gap is (a marker near a joint keeps a nearly
  constant distance to both segments over a whole trial, but not while the joint moves).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DistanceStats:
    """Pairwise distance statistics of K markers.

    median : (K, K) float, median distance in mm (NaN when never both present).
    spread : (K, K) float, robust spread (1.4826 * MAD) in mm.
    count : (K, K) int, frames where both were present.
    """

    median: np.ndarray
    spread: np.ndarray
    count: np.ndarray


def distance_stats(positions: np.ndarray, max_frames: int = 2000) -> DistanceStats:
    """Pairwise distance median / spread over the frames where both markers are present.

    positions : (T, K, 3) mm with NaN. At most ``max_frames`` evenly spaced frames are used.
    """
    p = np.asarray(positions, dtype=np.float64)
    T, K, _ = p.shape
    if T > max_frames:
        p = p[np.linspace(0, T - 1, max_frames).astype(int)]
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=3)  # (T, K, K), NaN where either missing
    ok = np.isfinite(d)
    cnt = ok.sum(axis=0)
    med = np.full((K, K), np.nan)
    spr = np.full((K, K), np.nan)
    has = cnt >= 3
    if has.any():
        ds = np.where(ok, d, np.inf)
        ds.sort(axis=0)
        ii, jj = np.nonzero(has)
        for i, j in zip(ii, jj):
            v = ds[: cnt[i, j], i, j]
            m = np.median(v)
            med[i, j] = m
            spr[i, j] = 1.4826 * np.median(np.abs(v - m))
    return DistanceStats(med, spr, cnt)


def donors(stats: DistanceStats, k: int, max_spread_mm: float = 8.0, min_count: int = 10) -> list[int]:
    """Markers whose distance to marker ``k`` is nearly constant over the trial, most constant first.

    Returns indices j != k with spread(k, j) <= ``max_spread_mm`` and at least ``min_count``
    frames together.
    """
    s = stats.spread[k].copy()
    s[k] = np.inf
    ok = np.isfinite(s) & (s <= max_spread_mm) & (stats.count[k] >= min_count)
    idx = np.flatnonzero(ok)
    return [int(i) for i in idx[np.argsort(s[idx])]]


def local_spread(
    positions: np.ndarray, k: int, cand: np.ndarray, frames: np.ndarray, min_frames: int = 3
) -> np.ndarray:
    """Spread (mm) of the distance marker ``k`` – marker ``cand[i]`` over ``frames``: the 10–90 %
    inter-quantile range / 2.563 (the standard deviation for normal scatter; a few mislabelled samples
    do not inflate it, but a joint that moves in more than a tenth of the frames does — a median-based
    spread would hide motion in up to half of them).

    positions : (T, K, 3) mm with NaN; cand : (C,) int marker indices; frames : (F,) int frame
    indices (e.g. the measured frames just before and just after a gap of ``k``).
    Returns (C,) float: the spread over the frames where both are present; +inf where fewer than
    ``min_frames`` such frames exist.
    """
    P = np.asarray(positions, dtype=np.float64)
    cand = np.asarray(cand, dtype=int)
    frames = np.asarray(frames, dtype=int)
    if cand.size == 0 or frames.size == 0:
        return np.full(cand.size, np.inf)
    d = np.linalg.norm(P[frames][:, cand] - P[frames, k][:, None, :], axis=2)  # (F, C)
    ok = np.isfinite(d)
    n = ok.sum(axis=0)
    out = np.full(cand.size, np.inf)
    has = n >= max(min_frames, 1)
    if has.any():
        q10, q90 = np.nanpercentile(d[:, has], [10, 90], axis=0)
        out[has] = (q90 - q10) / 2.5631  # = the standard deviation for normal scatter
    return out
