"""The donor-group search shared by the rigid and pattern fills (module docstring of :mod:`postproc.gapfill`)."""

from __future__ import annotations

from itertools import combinations

import numpy as np

from postproc.gapfill.context import _Context
from postproc.gapfill.params import FillParams, GapFill, rigid_kind
from postproc.gapfill.rigidfit import _fit, _gap_residual, _local
from postproc.gapfill.score import _score


def _donor_fill(
    P: np.ndarray,
    k: int,
    a: int,
    b: int,
    ctx: _Context,
    sizes: tuple[int, ...],
    params: FillParams,
    method: str,
    kind: str | None = None,
) -> tuple[GapFill, np.ndarray] | None:
    """Best donor group of the given sizes by :func:`_score`, and its fill; also returns the marker's
    coordinates (W, 3) in that group's frame over the window (for the policy's comparison with the spline).
    ``kind`` (e.g. 'rigid2+1'): only groups of that :func:`~postproc.gapfill.params.rigid_kind`."""
    top = ctx.cand[: params.n_candidates]
    ref = ctx.refs[0]
    best = None
    firm = {j for j in top if ctx.spread[j] <= params.donor_max_spread_mm}
    for n in sizes:
        for S in combinations(top, n):
            n_firm = sum(j in firm for j in S)
            if n_firm < min(n, 2):  # >= 2 rigid donors (1 for pattern); the rest fix the roll
                continue
            if kind is not None and rigid_kind(n_firm, n) != kind:
                continue
            if n >= 2:
                src = P[ref, list(S)]
                sv = np.linalg.svd(src - src.mean(axis=0), compute_uv=False)
                if (n == 2 and sv[0] < params.min_extent_mm) or (n >= 3 and sv[1] < params.min_extent_mm):
                    continue
            w = np.array([1.0 / (ctx.spread[j] ** 2 + params.noise_mm**2) for j in S])
            R, t = _fit(P, ref, S, w, ctx.win)
            if not np.isfinite(R[np.searchsorted(ctx.win, np.r_[ctx.refs, ctx.a : ctx.a + ctx.n]), 0, 0]).all():
                continue  # the group's fit declined at a gap edge or in the gap (a pair turned ~180°)
            loc = _local(P, k, R, t, ctx.win)
            e = _score(loc, ctx, params)
            if params.gap_rigidity and n >= 2:
                e = float(np.hypot(e, _gap_residual(P, ref, S, w, R, t, ctx)))
            if not np.isfinite(e):
                continue
            if best is None or e < best[0]:
                best = (e, S, w, loc)
    if best is None:
        return None
    e, S, w, loc_win = best
    order = np.argsort(-w, kind="stable")
    S, w = tuple(S[i] for i in order), w[order]
    refs = np.array(ctx.refs)
    Rr, tr = _fit(P, ref, S, w, refs)
    locs = _local(P, k, Rr, tr, refs)
    frames = np.arange(a, b)
    Rg, tg = _fit(P, ref, S, w, frames)
    if len(refs) == 2:
        lam = ((frames - refs[0]) / float(refs[1] - refs[0]))[:, None]
        loc = locs[0] * (1 - lam) + locs[1] * lam
    else:
        loc = np.broadcast_to(locs[0], (frames.size, 3))
    est = np.einsum("nij,nj->ni", Rg, loc) + tg
    n_rigid = sum(ctx.spread[j] <= params.donor_max_spread_mm for j in S)
    return GapFill(est, method, tuple(int(j) for j in S), n_rigid, e), loc_win
