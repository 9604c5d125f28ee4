"""Systematic resampling (thesis §4.3.3 [84, 94]), vectorised and clamped (../shared/STYLE.md)."""

from __future__ import annotations

import numpy as np


def systematic(W: np.ndarray, M: int, rng: np.random.Generator) -> np.ndarray:
    """Ancestor indices of ``M`` offspring from normalised weights ``W`` (N,). Returns (M,) int.

    One uniform draw, ``M`` evenly spaced pointers; the index is clamped to ``N − 1`` because
    a round-off in ``cumsum`` may leave its last value just below 1.
    """
    N = W.shape[0]
    return np.minimum(np.searchsorted(np.cumsum(W), (rng.random() + np.arange(M)) / M), N - 1)


def normalise_log(lw: np.ndarray) -> np.ndarray:
    """Normalised weights from log-weights (N,) by log-sum-exp; all −inf → uniform."""
    m = np.max(lw)
    if not np.isfinite(m):
        return np.full(lw.shape, 1.0 / lw.shape[0])
    w = np.exp(lw - m)
    return w / w.sum()


def ess(W: np.ndarray) -> float:
    """Effective sample size of normalised weights."""
    return float(1.0 / np.sum(W * W))
