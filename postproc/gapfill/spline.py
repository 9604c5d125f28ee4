"""Cubic-spline fill (method ``spline``)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from postproc.gapfill.context import _Context
from postproc.gapfill.params import FillParams, GapFill
from postproc.gapfill.registry import Candidate, register


def fill_spline(P: np.ndarray, k: int, a: int, b: int, context: int = 8) -> np.ndarray | None:
    """Cubic-spline estimate (n, 3) of marker ``k`` on frames [a, b); P (T, K, 3) mm. None if not possible."""
    T = P.shape[0]
    v = np.isfinite(P[:, k, 0])
    left = np.flatnonzero(v[max(0, a - 4 * context) : a])[-context:] + max(0, a - 4 * context)
    right = np.flatnonzero(v[b : min(T, b + 4 * context)])[:context] + b
    if left.size < 1 or right.size < 1:
        return None
    t = np.concatenate([left, right]).astype(np.float64)
    y = P[t.astype(int), k]
    tt = np.arange(a, b, dtype=np.float64)
    if t.size < 4:
        return np.stack([np.interp(tt, t, y[:, c]) for c in range(3)], axis=1)
    return CubicSpline(t, y, axis=0, bc_type="natural")(tt)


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
