"""Runs (gaps) in boolean time series."""

from __future__ import annotations

import numpy as np


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [start, stop) where ``mask`` (T,) bool is True."""
    m = np.asarray(mask, dtype=bool).astype(np.int8)
    d = np.diff(np.concatenate(([0], m, [0])))
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), stops.tolist()))


def interior_gaps(valid: np.ndarray) -> list[tuple[int, int]]:
    """Gaps [start, stop) of ``valid`` (T,) bool that have a valid sample on both sides."""
    v = np.asarray(valid, dtype=bool)
    return [(a, b) for a, b in runs(~v) if a > 0 and b < v.size]


def longest_run(mask: np.ndarray) -> int:
    """Length of the longest True run of ``mask`` (T,) bool (0 if none)."""
    r = runs(mask)
    return max((b - a for a, b in r), default=0)
