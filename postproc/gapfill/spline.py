"""Cubic-spline fill (method ``spline``)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from postproc.gapfill.context import _Context
from postproc.gapfill.params import FillParams, GapFill
from postproc.gapfill.registry import Candidate, register

#: linear weights of the natural cubic spline per sample pattern (knots relative to the gap start, gap length):
#: the spline is linear in the samples, and a trial's gaps repeat a few patterns (full contexts) many times
_WEIGHTS: dict[tuple[tuple[int, ...], int], np.ndarray] = {}
_WEIGHTS_MAX = 4096


def spline_weights(t_rel: np.ndarray, n: int) -> np.ndarray:
    """(n, m) weights W with W @ y = the natural cubic spline through (t_rel, y) at 0 .. n-1 (scipy
    ``CubicSpline`` of the identity; cached per pattern). t_rel : (m,) int knots, m >= 4, relative to the gap."""
    key = (tuple(int(x) for x in t_rel), int(n))
    W = _WEIGHTS.get(key)
    if W is None:
        if len(_WEIGHTS) >= _WEIGHTS_MAX:
            _WEIGHTS.clear()
        m = t_rel.size
        W = CubicSpline(t_rel.astype(np.float64), np.eye(m), axis=0, bc_type="natural")(np.arange(n, dtype=np.float64))
        _WEIGHTS[key] = W
    return W


def fill_spline(P: np.ndarray, k: int, a: int, b: int, context: int = 8) -> np.ndarray | None:
    """Cubic-spline estimate (n, 3) of marker ``k`` on frames [a, b); P (T, K, 3) mm. None if not possible.

    Natural cubic spline through up to ``context`` measured samples each side (:func:`spline_weights`:
    the same as scipy ``CubicSpline`` on them, to rounding); linear with fewer than 4 samples."""
    T = P.shape[0]
    v = np.isfinite(P[:, k, 0])
    left = np.flatnonzero(v[max(0, a - 4 * context) : a])[-context:] + max(0, a - 4 * context)
    right = np.flatnonzero(v[b : min(T, b + 4 * context)])[:context] + b
    if left.size < 1 or right.size < 1:
        return None
    t = np.concatenate([left, right])
    y = P[t, k]
    if t.size < 4:
        tt = np.arange(a, b, dtype=np.float64)
        tf = t.astype(np.float64)
        return np.stack([np.interp(tt, tf, y[:, c]) for c in range(3)], axis=1)
    return spline_weights(t - a, b - a) @ y


def _spline(P: np.ndarray, k: int, a: int, b: int, params: FillParams) -> GapFill | None:
    if a == 0 or b >= P.shape[0]:
        return None
    est = fill_spline(P, k, a, b, params.context)
    return None if est is None else GapFill(est, "spline")


@register("spline")
def spline_method(P: np.ndarray, k: int, a: int, b: int, ctx: _Context | None, params: FillParams) -> Candidate | None:
    """Registry entry: :func:`fill_spline` (needs measured samples on both sides; ``ctx`` unused)."""
    g = _spline(P, k, a, b, params)
    return None if g is None else Candidate(g)
