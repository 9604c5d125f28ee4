"""Donor scores: how well a local coordinate track bridges spans of the gap's length and carries the marker
across the real gap (module docstring of :mod:`postproc.gapfill`)."""

from __future__ import annotations

import numpy as np

from postproc.gapfill.context import _Context
from postproc.gapfill.params import FillParams


def _span_errors(loc: np.ndarray, n: int) -> np.ndarray:
    """Squared error (mm²) of bridging a gap of ``n`` frames in the local coordinates ``loc`` (W, 3):
    for every frame triple (s, s + h, s + n + 1) of the window, h = (n + 1) // 2, the distance of
    loc(s + h) from the straight line between loc(s) and loc(s + n + 1) — what the fill's linear blend
    gets wrong at mid-gap. (W - n - 1,) with NaN where the marker or a donor is missing."""
    W = loc.shape[0]
    if W < n + 2:
        return np.zeros(0)
    h = (n + 1) // 2
    s = np.arange(W - n - 1)
    lam = h / (n + 1.0)
    e = loc[s + h] - (loc[s] + lam * (loc[s + n + 1] - loc[s]))
    return np.sum(e**2, axis=1)


def _site_errors(loc: np.ndarray, ctx: _Context) -> np.ndarray:
    """(S, O) squared error (mm²) of interpolating ``loc`` (W, 3) linearly across the policy's
    pseudo-gaps, at each scored offset; NaN where a donor is missing there."""
    if ctx.starts.size == 0:
        return np.zeros((0, ctx.offs.size))
    s, m, o = ctx.starts, ctx.m, ctx.offs
    L0, L1 = loc[s], loc[s + m + 1]
    Lf = loc[s[:, None] + o[None, :]]
    lam = (o / (m + 1.0))[None, :, None]
    e = Lf - (L0[:, None] + lam * (L1 - L0)[:, None])
    return np.sum(e**2, axis=2)


def _rms(sq: np.ndarray) -> float:
    ok = np.isfinite(sq)
    return float(np.sqrt(np.mean(sq[ok]))) if ok.any() else float("inf")


def _cross_errors(loc: np.ndarray, ctx: _Context, w: int) -> np.ndarray:
    """Squared error (mm²) of carrying the marker across the real gap: from the frame before it to the
    ``w`` frames after it and back (one-sided gaps: from the edge frame to the ``w`` frames beyond it,
    away from the gap), in the local coordinates ``loc`` (W, 3) of the window. NaN where missing."""
    W = loc.shape[0]
    idx = [int(np.searchsorted(ctx.win, r)) for r in ctx.refs]
    if len(idx) == 2:
        i0, i1 = idx
        aft = np.arange(i1, min(W, i1 + w))
        bef = np.arange(max(0, i0 - w + 1), i0 + 1)
        return np.concatenate([np.sum((loc[aft] - loc[i0]) ** 2, axis=1), np.sum((loc[bef] - loc[i1]) ** 2, axis=1)])
    i0 = idx[0]
    side = np.arange(max(0, i0 - w), i0) if ctx.refs[0] < ctx.a else np.arange(i0 + 1, min(W, i0 + 1 + w))
    return np.sum((loc[side] - loc[i0]) ** 2, axis=1)


def _score(loc: np.ndarray, ctx: _Context, params: FillParams) -> float:
    """How well a donor group carries the marker across the gap, from its local coordinates ``loc``
    (W, 3) over the window: RMS of (a) bridging every span of the gap's length in the window
    (:func:`_span_errors`, when there are ``min_sites`` such spans) and (b) the cross-gap prediction
    (:func:`_cross_errors`), added in quadrature (mm)."""
    cw = max(3, int(round(params.cross_window_s * ctx.rate_hz)))
    c = _rms(_cross_errors(loc, ctx, cw))
    se = _span_errors(loc, ctx.n)
    a = _rms(se) if np.isfinite(se).sum() >= params.min_sites else 0.0
    return float(np.hypot(a, c))
