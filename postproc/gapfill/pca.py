"""PCA fill (method ``pca``): low-rank reconstruction from the marker intercorrelations (Federolf 2013;
Gløersen & Federolf 2016)."""

from __future__ import annotations

from contextlib import nullcontext

import numpy as np

from postproc.gapfill.context import _Context, _context
from postproc.gapfill.params import FillParams, GapFill
from postproc.gapfill.registry import Candidate, register
from postproc.gapfill.score import _score

try:  # small (D, D) problems: one BLAS thread avoids thread start-up costs that dwarf them on a shared machine
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl missing: same results, only slower under load
    ThreadpoolController = None

_POOLS: list = []


def _one_blas_thread():
    """Context limiting BLAS to one thread (the controller's library scan is done once)."""
    if ThreadpoolController is None:
        return nullcontext()
    if not _POOLS:
        _POOLS.append(ThreadpoolController())
    return _POOLS[0].limit(limits=1, user_api="blas")


def pca_basis(X: np.ndarray, w: np.ndarray, var: float, max_rank: int) -> tuple[np.ndarray, np.ndarray]:
    """Principal components of the weighted rows ``(X - mean) * w``.

    X : (F, D) complete training rows; w : (D,) column weights; keeps the fewest components explaining
    ``var`` of the weighted variance, at most ``max_rank``. Returns mean (D,) and components Vt (r, D).
    """
    mu = X.mean(axis=0)
    Xc = (X - mu) * w
    e, V = np.linalg.eigh(Xc.T @ Xc)  # the (D, D) scatter matrix: cheaper than an SVD of the rows
    e, Vt = np.clip(e[::-1], 0.0, None), V[:, ::-1].T
    tot = e.sum()
    r = int(np.searchsorted(np.cumsum(e) / tot, var) + 1) if tot > 0 else 1
    return mu, Vt[: max(1, min(r, max_rank, Vt.shape[0]))]


def pca_reconstruct(
    O: np.ndarray, Y: np.ndarray, train: np.ndarray, w: np.ndarray, var: float, max_rank: int, leverage: bool = False
):
    """Low-rank reconstruction of Y from O (Federolf 2013; weights as Gløersen & Federolf 2016).

    O : (W, Do) observed coordinates per frame (NaN rows = incomplete); Y : (W, Dy) the gapped marker's
    coordinates (NaN where missing); train : (W,) bool, frames with O and Y complete that fit the model;
    w : (Do,) column weights. PCA of the weighted training rows of O (:func:`pca_basis`); Y regressed by
    least squares on the leading components' scores (with an intercept) over the training frames; then
    every frame with O complete gets Y from its scores. Returns (W, Dy), NaN where O is incomplete;
    ``leverage``: also (W,) the squared score distance sum_q (z_q / sd_q)^2 from the training mean (NaN
    where O is incomplete) — how far a frame's pose lies from those the model was fitted on.
    """
    ok = np.isfinite(O).all(axis=1)
    mu, Vt = pca_basis(O[train], w, var, max_rank)
    Z = np.ones((O.shape[0], Vt.shape[0] + 1))
    Z[ok, 1:] = ((O[ok] - mu) * w) @ Vt.T
    beta, *_ = np.linalg.lstsq(Z[train], Y[train], rcond=None)  # (r + 1, Dy)
    out = np.full((O.shape[0], Y.shape[1]), np.nan)
    out[ok] = Z[ok] @ beta
    if not leverage:
        return out
    sd = np.maximum(Z[train, 1:].std(axis=0), 1e-12)
    lev = np.full(O.shape[0], np.nan)
    lev[ok] = np.sum((Z[ok, 1:] / sd) ** 2, axis=1)
    return out, lev


def _pca_window(
    P: np.ndarray, k: int, ctx: _Context, params: FillParams, hide: np.ndarray | None = None
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray] | None:
    """Low-rank reconstruction of marker ``k`` over the window ``ctx.win`` from the markers present through
    the gap: (used markers, estimate (W, 3) mm, NaN where a used marker is missing, leverage (W,) of
    :func:`pca_reconstruct`, training frames (W,) bool) or None.

    Markers join, most present first, while the window's complete frames (``k`` and every marker so far
    measured) stay at least ``pca_min_present`` of ``k``'s measured frames there and ``pca_min_frames``.
    Per frame the mean of the used markers is subtracted from all (global translation out, as in
    Federolf 2013); each marker's columns are weighted by exp(-d / (``pca_weight_scale`` · median d)),
    d its median distance to ``k`` (nearby markers shape the components, Gløersen & Federolf 2016);
    :func:`pca_reconstruct`; translation
    added back. ``hide`` (W,) bool: window frames where ``k`` is treated as missing (practice gaps).
    """
    win = ctx.win
    Pw = P[win[0] : win[-1] + 1]  # (W, K, 3) view: the window is contiguous
    vw = np.isfinite(Pw[:, ctx.cand, 0])  # (W, C)
    kf = np.isfinite(Pw[:, k, 0])
    kv = kf if hide is None else kf & ~hide
    if len(ctx.cand) < 2 or kv.sum() < params.pca_min_frames:
        return None
    pres = vw[kv].mean(axis=0)
    used: list[int] = []
    rows = kv.copy()
    need = max(params.pca_min_frames, params.pca_min_present * kv.sum())
    for i in np.argsort(-pres, kind="stable"):
        r2 = rows & vw[:, i]
        if r2.sum() >= need:
            used.append(ctx.cand[i])
            rows = r2
    if len(used) < 2:
        return None
    Q = Pw[:, used]  # (W, M, 3)
    c = Q.mean(axis=1)  # (W, 3) per-frame mean of the used markers
    O = (Q - c[:, None]).reshape(win.size, -1)  # (W, 3M)
    Y = Pw[:, k] - c  # (W, 3)
    d = np.median(np.linalg.norm(Q[rows] - Pw[rows, k][:, None], axis=2), axis=0)  # (M,)
    w = np.repeat(np.exp(-d / max(params.pca_weight_scale * float(np.median(d)), 1e-9)), 3)
    max_rank = max(1, min(O.shape[1], int(rows.sum()) // 4))
    with _one_blas_thread():
        est, lev = pca_reconstruct(O, Y, rows, w, params.pca_var, max_rank, leverage=True)
    return used, est + c, lev, rows


def _pca_fill(
    P: np.ndarray, k: int, a: int, b: int, ctx: _Context, params: FillParams
) -> tuple[GapFill, np.ndarray, float] | None:
    """PCA fill of gap [a, b): the reconstruction, plus the offset to the measured marker at the gap edges
    interpolated linearly across the gap (so the fill meets the measured ends). Also returns the residual
    (W, 3) measured - reconstruction over the window, the quantity whose linear bridging the fill relies on
    (scored like a donor group's local coordinates), and the gap's extrapolation ratio (largest leverage
    in the gap over the largest among the training frames; > 1: poses beyond those fitted)."""
    r = _pca_window(P, k, ctx, params)
    if r is None:
        return None
    used, est, lev, train = r
    res = P[ctx.win, k] - est
    i = np.searchsorted(ctx.win, np.array(ctx.refs))
    off = res[i]
    ia = int(np.searchsorted(ctx.win, a))
    g = est[ia : ia + (b - a)]
    if not (np.isfinite(off).all() and np.isfinite(g).all()):
        return None
    frames = np.arange(a, b)
    if len(ctx.refs) == 2:
        lam = ((frames - ctx.refs[0]) / float(ctx.refs[1] - ctx.refs[0]))[:, None]
        o = off[0] * (1 - lam) + off[1] * lam
    else:
        o = off[0]
    # the score needs the used markers beyond the gap too; where they are not, it is inf (never preferred
    # by the score, still compared with the spline on practice gaps)
    e = _score(res, ctx, params)
    # the gap's poses beyond all those the model was fitted on (> 1: extrapolation)
    ext = float(np.nanmax(lev[ia : ia + (b - a)]) / max(float(np.nanmax(lev[train])), 1e-12))
    return GapFill(g + o, "pca", tuple(int(j) for j in used), 0, e), res, ext


def fill_pca(
    P: np.ndarray, k: int, a: int, b: int, params: FillParams = FillParams(), rate_hz: float = 100.0
) -> GapFill | None:
    """Low-rank (PCA) reconstruction fill of marker ``k`` on [a, b) from the other markers present through
    the gap (:func:`_pca_window`, :func:`_pca_fill`); P (T, K, 3) mm. None without enough complete frames."""
    ctx = _context(P, k, a, b, None, rate_hz, params)
    if ctx is None:
        return None
    r = _pca_fill(P, k, a, b, ctx, params)
    return None if r is None else r[0]


def _pca_site_errors(P: np.ndarray, k: int, ctx: _Context, sites: np.ndarray, params: FillParams) -> np.ndarray:
    """(len(sites), O) squared error (mm²) of the PCA fill at the scored offsets of the pseudo-gaps ``sites``
    (indices into ctx.starts), each with the model refitted without the marker's samples inside that
    pseudo-gap (out of sample); NaN where it declines."""
    out = np.full((sites.size, ctx.offs.size), np.nan)
    truth = P[ctx.win, k]
    lam = (ctx.offs / (ctx.m + 1.0))[:, None]
    for i, si in enumerate(sites):
        s0 = int(ctx.starts[si])
        hide = np.zeros(ctx.win.size, dtype=bool)
        hide[s0 + 1 : s0 + ctx.m + 1] = True
        r = _pca_window(P, k, ctx, params, hide)
        if r is None:
            continue
        est = r[1]
        res = truth - est
        f = est[s0 + ctx.offs] + res[s0] * (1 - lam) + res[s0 + ctx.m + 1] * lam
        out[i] = np.sum((f - truth[s0 + ctx.offs]) ** 2, axis=1)
    return out


@register("pca")
def pca_method(P: np.ndarray, k: int, a: int, b: int, ctx: _Context | None, params: FillParams) -> Candidate | None:
    """Registry entry: :func:`_pca_fill` in the gap's window (``ctx``)."""
    r = None if ctx is None else _pca_fill(P, k, a, b, ctx, params)
    return None if r is None else Candidate(r[0], r[1], r[2])
