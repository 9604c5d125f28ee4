"""Which markers move together: near-constant mutual distances, learned from the data.

Markers on one rigid segment keep their mutual distance; skin and marker wobble
make it *nearly* constant (a few mm). :func:`distance_stats` measures every pair
over the frames where both are present; :func:`donors` ranks, for one marker, the
other markers by how constant their distance to it is — the candidates for
rigid-body and pattern gap filling and for the distance-constraint checks of
cleaning.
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
    """Markers whose distance to marker ``k`` is nearly constant, most constant first.

    Returns indices j != k with spread(k, j) <= ``max_spread_mm`` and at least ``min_count``
    frames together.
    """
    s = stats.spread[k].copy()
    s[k] = np.inf
    ok = np.isfinite(s) & (s <= max_spread_mm) & (stats.count[k] >= min_count)
    idx = np.flatnonzero(ok)
    return [int(i) for i in idx[np.argsort(s[idx])]]
