"""Gap filling of marker trajectories: cubic spline, rigid-body fill, pattern fill (thesis §6.4.3:
"interpolating for the missing ones", done by hand in the vendor software there).

Each method fills one gap [a, b) of one marker k from *measured* samples only — a filled
sample is never a donor — and returns a :class:`GapFill` (estimate + what was used) or None.

- ``spline``: cubic spline through up to ``context`` measured samples on each side
  (scipy ``CubicSpline``, natural ends); needs samples on both sides.
- ``rigid``: donors chosen by **measured local rigidity**, never by marker names. Candidates are the
  markers present through the whole gap and at its edges, ranked by the spread of their distance to
  k over k's measured frames in a window around the gap (``window_s`` or twice the gap each side;
  :func:`postproc.segments.local_spread`). A donor is *firm* when that spread is within
  ``donor_max_spread_mm``. Among the ``n_candidates`` best, every group of 2–4 with at least two firm
  donors is scored on k's own measured frames (:func:`_score`): how well the gap's length is bridged
  in the group's frame anywhere in the window, and how well the group carries k across the real gap
  (from the frame before it to the frames after it, and back), plus the group's own departure from a
  rigid motion *during* the gap, where the donors are visible (:func:`_gap_residual`); added in
  quadrature = ``cv_mm``. The best group is used — so a group does not straddle a joint that moves. Groups of ≥ 3 are fitted by
  weighted Kabsch/SVD (weight 1/(spread² + noise²): with two firm donors and a looser third marker, the
  third only fixes the rotation about the firm pair's axis); a pair alone is fitted without twist about
  its axis. k's position in the group's frame at the frame before the gap and at the frame after it is
  interpolated linearly across the gap and carried by the group's motion. With fewer than two firm
  donors present the rigid fill declines (None).
- ``pattern``: one firm donor (the best by the same score); the marker follows it with an offset
  interpolated linearly between the gap edges.
- ``pca``: low-rank reconstruction from the marker intercorrelations (Federolf 2013; Gløersen & Federolf
  2016), for markers without a rigid partner: in the same window, from the markers present through the
  gap, per-frame mean removed, distance-weighted PCA of the complete frames, the marker regressed on the
  leading components' scores (:func:`pca_reconstruct`); the reconstruction's offset to the measured
  marker at the gap edges is interpolated across the gap.

:func:`fill_gaps` applies the policy (:func:`fill_policy`); gaps longer than ``max_gap_s`` stay NaN
(``Status.MISSING``/``REJECTED``), and no value is ever forward-filled.
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass, replace
from itertools import combinations

import numpy as np
from scipy.interpolate import CubicSpline

from postproc.runs import runs
from postproc.segments import local_spread
from postproc.status import Status

try:  # small (D, D) problems: one BLAS thread avoids thread start-up costs that dwarf them on a shared machine
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl missing: same results, only slower under load
    ThreadpoolController = None

_POOLS: list = []


def _one_blas_thread():  # type: ignore[no-untyped-def]
    """Context limiting BLAS to one thread (the controller's library scan is done once)."""
    if ThreadpoolController is None:
        return nullcontext()
    if not _POOLS:
        _POOLS.append(ThreadpoolController())
    return _POOLS[0].limit(limits=1, user_api="blas")


@dataclass(frozen=True)
class FillParams:
    """Gap-filling policy (seconds are converted to frames with the MOCAP rate)."""

    spline_max_s: float = 0.1
    max_gap_s: float = 1.0
    #: measured samples each side the spline passes through
    context: int = 8
    #: validation window each side of a gap (donor rigidity, pseudo-gaps): this or twice the gap, whichever is longer
    window_s: float = 1.0
    #: frames beyond each gap edge on which a donor group's cross-gap prediction is scored
    cross_window_s: float = 0.1
    #: spans (donor score) / pseudo-gaps (policy check) needed; the policy's pseudo-gaps are halved until there are
    min_sites: int = 5
    #: frames scored inside each pseudo-gap (evenly spaced)
    n_offsets: int = 5
    #: pseudo-gaps on which the policy compares the chosen donor fill with the spline
    n_check: int = 8
    #: most locally rigid donors among which groups are tried (groups of 2-4: C(n,2)+C(n,3)+C(n,4))
    n_candidates: int = 6
    #: a donor's distance to the marker must keep this local spread (mm, soft-tissue scale); a group needs
    #: two such donors (pattern: one), further members only fix the rotation about their axis
    donor_max_spread_mm: float = 8.0
    #: marker noise floor in the donor weights 1 / (spread^2 + noise^2)
    noise_mm: float = 1.0
    #: a group whose donors span less than this (2nd singular value, mm) is collinear: rotation undetermined
    min_extent_mm: float = 5.0
    #: add the donor group's own departure from rigid motion during the gap to its score
    gap_rigidity: bool = True
    #: without room for a local check, spline rather than a donor fill up to this gap
    spline_medium_s: float = 0.3
    #: offer the PCA fill to the policy as a candidate. Off: on the three real files it made the policy worse
    #: at some lengths (catastrophic picks the practice gaps did not foresee); with the leverage guard that
    #: stops those it is hardly ever picked (docs/postproc.md, Measured)
    pca_in_policy: bool = False
    #: PCA fill: leading components kept, the fewest explaining this share of the window's (weighted) variance
    pca_var: float = 0.9999
    #: PCA fill: markers join the reconstruction (most present first) while the window's complete frames stay at
    #: least this share of the marker's measured frames there
    pca_min_present: float = 0.5
    #: PCA fill: marker weights exp(-d / (this * median d)), d = distance to the gapped marker (inf: equal weights)
    pca_weight_scale: float = 1.0
    #: PCA fill: complete frames of the window needed
    pca_min_frames: int = 30


@dataclass(frozen=True)
class GapFill:
    """One filled gap.

    est : (n, 3) float mm, the estimate on the gap's n frames.
    method : 'spline' | 'rigid' | 'pattern' | 'pca'.
    donors : marker indices used (rigid / pattern, most weight first; pca: the observed markers of the reconstruction).
    n_rigid : donors within ``donor_max_spread_mm`` of rigid; the rest (lower weight) fix the rotation.
    cv_mm : RMS error predicting the marker across the gap on the validation frames (NaN for spline).
    """

    est: np.ndarray
    method: str
    donors: tuple[int, ...] = ()
    n_rigid: int = 0
    cv_mm: float = float("nan")

    @property
    def kind(self) -> str:
        """'spline', 'pattern', or 'rigid' + donor count ('rigid3+', 'rigid2+1', 'rigid2' ...)."""
        if self.method != "rigid":
            return self.method
        extra = len(self.donors) - self.n_rigid
        if self.n_rigid >= 3:
            return "rigid3+"
        return f"rigid{self.n_rigid}" + (f"+{extra}" if extra else "")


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


def _kabsch(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted best rotation R (N,3,3) and translation t (N,3) with dst ≈ R src + t.

    src : (M, 3) donor positions at the reference frame; dst : (N, M, 3) at each target frame;
    w : (M,) weights (None = equal).
    """
    M = src.shape[0]
    w = np.ones(M) if w is None else np.asarray(w, dtype=np.float64)
    w = w / w.sum()
    cs = w @ src
    cd = np.tensordot(dst, w, axes=([1], [0]))  # (N, 3) weighted centroids
    A = (w[:, None] * (src - cs)).T  # (3, M)
    H = A @ (dst - cd[:, None, :])  # (N, 3, 3) = Σ_m w_m (src_m - cs)(dst_nm - cd_n)^T
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    V = np.swapaxes(Vt, 1, 2).copy()
    V[:, :, 2] *= d[:, None]  # V D, D = diag(1, 1, d)
    R = V @ np.swapaxes(U, 1, 2)  # V D U^T (matmul: the einsum chains were a hot spot)
    t = cd - R @ cs
    return R, t


#: a donor pair's axis turned further than this (cosine) from the reference has no well-defined
#: smallest rotation (its rotation axis is lost near 180°): :func:`_axis_fit` declines such frames
AXIS_MIN_COS = -0.99


def _axis_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two donors: the smallest rotation taking the donor axis at the reference (src (2, 3)) to the
    axis at each target frame (dst (N, 2, 3)) — no twist about the axis — and the translation of
    their mid-point. Returns R (N, 3, 3), t (N, 3); NaN (declined, as for a missing donor) in the
    frames where the axis is turned nearly 180° (cosine < :data:`AXIS_MIN_COS`)."""
    u0 = src[1] - src[0]
    u0 = u0 / np.linalg.norm(u0)
    u = dst[:, 1] - dst[:, 0]
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)
    v = np.cross(u0, u)
    c = u @ u0
    Vx = np.zeros((u.shape[0], 3, 3))
    Vx[:, 0, 1], Vx[:, 0, 2], Vx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    Vx[:, 1, 0], Vx[:, 2, 0], Vx[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    R = np.eye(3)[None] + Vx + np.einsum("nij,njk->nik", Vx, Vx) / np.maximum(1.0 + c, 1e-9)[:, None, None]
    t = dst.mean(axis=1) - np.einsum("nij,j->ni", R, src.mean(axis=0))
    flip = c < AXIS_MIN_COS
    R[flip], t[flip] = np.nan, np.nan
    return R, t


def _refs(v: np.ndarray, a: int, b: int) -> list[int]:
    T = v.shape[0]
    out = []
    if a - 1 >= 0 and v[a - 1]:
        out.append(a - 1)
    if b < T and v[b]:
        out.append(b)
    return out


@dataclass(frozen=True)
class _Context:
    """What every donor fill of one gap shares: the validation window and the ranked donors."""

    a: int  # first frame of the gap
    refs: list[int]  # measured frames of k next to the gap (a - 1 and/or b)
    win: np.ndarray  # (W,) frames of the validation window around the gap
    cand: list[int]  # donors present through the gap and at the refs, most locally rigid first
    spread: dict[int, float]  # local distance spread (mm) to k over the window's measured frames
    n: int  # gap length (frames)
    m: int  # length of the policy's pseudo-gaps (the gap's, shorter without room)
    starts: np.ndarray  # (S,) pseudo-gap starts: window indices s with k measured on s .. s + m + 1
    offs: np.ndarray  # (O,) offsets 1..m of the scored frames inside each pseudo-gap
    rate_hz: float


def _context(
    P: np.ndarray, k: int, a: int, b: int, cand: list[int] | None, rate_hz: float, params: FillParams
) -> _Context | None:
    T, K, _ = P.shape
    v = np.isfinite(P[:, :, 0])
    refs = _refs(v[:, k], a, b)
    if not refs:
        return None
    n = b - a
    W = max(int(round(params.window_s * rate_hz)), 2 * n)
    win = np.arange(max(0, a - W), min(T, b + W))
    kv = v[win, k]
    pool = [j for j in (range(K) if cand is None else cand) if j != k]
    pool = [j for j in pool if v[a:b, j].all() and all(v[r, j] for r in refs)]
    s = local_spread(P, k, np.array(pool, dtype=int), win[kv], min_frames=min(3, int(kv.sum())))
    order = np.argsort(s, kind="stable")
    ranked = [pool[i] for i in order if np.isfinite(s[i])]
    # the policy's pseudo-gaps [s + 1, s + m] inside the marker's measured samples of the window
    bad = np.concatenate([[0], np.cumsum(~kv)])
    m, starts = n, np.zeros(0, dtype=int)
    while m >= 1:
        st = np.arange(0, win.size - m - 1)
        st = st[bad[st + m + 2] - bad[st] == 0]
        if st.size >= params.min_sites:
            starts = st
            break
        m = m // 2
    m = max(m, 1)
    offs = np.unique(np.round(np.linspace(1, m, min(m, params.n_offsets))).astype(int))
    return _Context(a, refs, win, ranked, {pool[i]: float(s[i]) for i in order}, n, m, starts, offs, rate_hz)


def _fit(
    P: np.ndarray, ref: int, S: tuple[int, ...], w: np.ndarray, frames: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Motion of donor group ``S`` from its configuration at ``ref`` to each of ``frames`` (F,):
    R (F, 3, 3), t (F, 3); NaN where a donor is missing."""
    F = frames.size
    R = np.full((F, 3, 3), np.nan)
    t = np.full((F, 3), np.nan)
    ok = np.isfinite(P[frames][:, list(S), 0]).all(axis=1)
    if not ok.any():
        return R, t
    src = P[ref, list(S)]
    dst = P[frames[ok]][:, list(S)]
    if len(S) == 1:
        R[ok] = np.eye(3)
        t[ok] = dst[:, 0] - src[0]
    else:
        R[ok], t[ok] = _axis_fit(src, dst) if len(S) == 2 else _kabsch(src, dst, w)
    return R, t


def _local(P: np.ndarray, k: int, R: np.ndarray, t: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Marker ``k`` in the donor group's frame, R^T (p - t): (F, 3)."""
    return np.einsum("nji,nj->ni", R, P[frames, k] - t)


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


def _gap_residual(
    P: np.ndarray, ref: int, S: tuple[int, ...], w: np.ndarray, R: np.ndarray, t: np.ndarray, ctx: _Context
) -> float:
    """How far the donor group itself departs from a rigid motion *during* the gap (mm): the weighted RMS
    distance of each donor from where the group's fitted motion puts it, over the gap's frames."""
    i0 = int(np.searchsorted(ctx.win, ctx.a))
    sl = slice(i0, i0 + ctx.n)
    src = P[ref, list(S)]
    pred = np.einsum("nij,mj->nmi", R[sl], src) + t[sl][:, None, :]
    r2 = np.sum((pred - P[ctx.win[sl]][:, list(S)]) ** 2, axis=2)
    wn = w / w.sum()
    return float(np.sqrt(np.mean(r2 @ wn)))


def _donor_fill(
    P: np.ndarray, k: int, a: int, b: int, ctx: _Context, sizes: tuple[int, ...], params: FillParams, method: str
) -> tuple[GapFill, np.ndarray] | None:
    """Best donor group of the given sizes by :func:`_score`, and its fill; also returns the marker's
    coordinates (W, 3) in that group's frame over the window (for the policy's comparison with the spline)."""
    top = ctx.cand[: params.n_candidates]
    ref = ctx.refs[0]
    best = None
    firm = {j for j in top if ctx.spread[j] <= params.donor_max_spread_mm}
    for n in sizes:
        for S in combinations(top, n):
            if sum(j in firm for j in S) < min(n, 2):  # >= 2 rigid donors (1 for pattern); the rest fix the roll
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


def fill_rigid(
    P: np.ndarray,
    k: int,
    a: int,
    b: int,
    cand: list[int] | None = None,
    params: FillParams = FillParams(),
    rate_hz: float = 100.0,
) -> GapFill | None:
    """Rigid-body fill of marker ``k`` on [a, b) (see module docstring); P (T, K, 3) mm.

    ``cand`` restricts the donors (None: every other marker). None when fewer than 2 donors are
    present through the gap or no group can be validated.
    """
    ctx = _context(P, k, a, b, cand, rate_hz, params)
    if ctx is None or len(ctx.cand) < 2:
        return None
    r = _donor_fill(P, k, a, b, ctx, (2, 3, 4), params, "rigid")
    return None if r is None else r[0]


def fill_pattern(
    P: np.ndarray,
    k: int,
    a: int,
    b: int,
    cand: list[int] | None = None,
    params: FillParams = FillParams(),
    rate_hz: float = 100.0,
) -> GapFill | None:
    """Pattern fill of marker ``k`` on [a, b): follows the one donor whose offset to the marker is best
    interpolated linearly on the pseudo-gaps, with the offset interpolated between the gap edges."""
    ctx = _context(P, k, a, b, cand, rate_hz, params)
    if ctx is None or not ctx.cand:
        return None
    r = _donor_fill(P, k, a, b, ctx, (1,), params, "pattern")
    return None if r is None else r[0]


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
):  # type: ignore[no-untyped-def]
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


#: per-sample provenance code of each method
METHODS = {"spline": Status.SPLINE, "rigid": Status.RIGID, "pattern": Status.PATTERN, "pca": Status.PCA}


def _spline(P: np.ndarray, k: int, a: int, b: int, params: FillParams) -> GapFill | None:
    if a == 0 or b >= P.shape[0]:
        return None
    est = fill_spline(P, k, a, b, params.context)
    return None if est is None else GapFill(est, "spline")


def _spline_site_errors(P: np.ndarray, k: int, ctx: _Context, sites: np.ndarray, params: FillParams) -> np.ndarray:
    """(len(sites),) squared error (mm²) of the spline at the scored offsets of the pseudo-gaps ``sites``
    (indices into ctx.starts), averaged over the offsets."""
    Pk = P[:, k : k + 1].copy()
    out = np.full(sites.size, np.nan)
    for i, si in enumerate(sites):
        a0 = int(ctx.win[ctx.starts[si]]) + 1
        b0 = a0 + ctx.m
        truth = Pk[a0:b0, 0].copy()
        Pk[a0:b0, 0] = np.nan
        g = _spline(Pk, 0, a0, b0, params)
        Pk[a0:b0, 0] = truth
        if g is not None:
            out[i] = np.mean(np.sum((g.est[ctx.offs - 1] - truth[ctx.offs - 1]) ** 2, axis=1))
    return out


def fill_all(
    P: np.ndarray, k: int, a: int, b: int, rate_hz: float, params: FillParams = FillParams(), all_methods: bool = True
) -> dict[str, GapFill | None]:
    """Every method on gap [a, b) of marker ``k``: {'spline', 'rigid', 'pattern', 'pca', 'auto'} -> fill or None.

    'auto' is the cleaning policy (:func:`fill_policy`), sharing the donor search with the others.
    ``all_methods`` False: pca only when the policy uses it (``pca_in_policy``), else None.
    """
    out: dict[str, GapFill | None] = {
        "spline": _spline(P, k, a, b, params),
        "rigid": None,
        "pattern": None,
        "pca": None,
    }
    ctx = _context(P, k, a, b, None, rate_hz, params)
    errs: dict[str, np.ndarray] = {}  # method -> marker in its donor frame / PCA residual over the window (W, 3)
    if ctx is not None:
        for m, sizes, need in (("rigid", (2, 3, 4), 2), ("pattern", (1,), 1)):
            if len(ctx.cand) >= need:
                r = _donor_fill(P, k, a, b, ctx, sizes, params, m)
                if r is not None:
                    out[m], errs[m] = r
        r = _pca_fill(P, k, a, b, ctx, params) if (all_methods or params.pca_in_policy) else None
        if r is not None:
            out["pca"], errs["pca"], ext = r
            errs["pca_ext"] = np.array(ext)
    out["auto"] = _choose(P, k, a, b, out, errs, ctx, rate_hz, params)
    return out


def _choose(
    P: np.ndarray,
    k: int,
    a: int,
    b: int,
    fills: dict[str, GapFill | None],
    errs: dict[str, np.ndarray],
    ctx: _Context | None,
    rate_hz: float,
    params: FillParams,
) -> GapFill | None:
    n = b - a
    if n > int(round(params.max_gap_s * rate_hz)):
        return None
    spl = fills["spline"]
    rp = [g for g in (fills["rigid"], fills["pattern"]) if g is not None]
    cands = [min(rp, key=lambda g: g.cv_mm)] if rp else []
    # pca competes only on practice gaps of the gap's own length (no extrapolated error growth for it)
    # ... and where the gap's poses lie within those the model was fitted on (no extrapolation)
    if (
        params.pca_in_policy
        and fills["pca"] is not None
        and ctx is not None
        and ctx.starts.size
        and ctx.m == n
        and float(errs["pca_ext"]) <= 1.0
    ):
        cands.append(fills["pca"])
    if n <= int(round(params.spline_max_s * rate_hz)) or not cands:
        return spl if spl is not None else (min(cands, key=lambda g: g.cv_mm) if cands else None)
    if spl is None:
        return min(cands, key=lambda g: g.cv_mm)
    if ctx is not None and ctx.starts.size:
        best, best_ratio = None, np.inf
        for d in cands:
            e_don, e_spl = _check_grown(P, k, ctx, errs[d.method], params, d.method == "pca", n)
            if not np.isfinite(e_spl) or e_spl <= 0 or (d.method == "pca" and not np.isfinite(e_don)):
                continue  # pca without an out-of-sample error (too few frames left to refit) is no candidate
            ratio = (e_don if np.isfinite(e_don) else d.cv_mm) / e_spl
            if ratio < best_ratio:
                best, best_ratio = d, ratio
        if best is not None:
            return best if best_ratio <= 1.0 else spl
    return spl if n <= int(round(params.spline_medium_s * rate_hz)) else min(cands, key=lambda g: g.cv_mm)


def _check_grown(
    P: np.ndarray, k: int, ctx: _Context, loc: np.ndarray, params: FillParams, pca: bool, n: int
) -> tuple[float, float]:
    """:func:`_check` on the policy's pseudo-gaps; where they are shorter than the gap (``n`` frames), each
    method's error extrapolated to the gap's length with its own growth from m/2 to m (the spline's error
    grows faster with the length than a donor's)."""
    e_don, e_spl = _check(P, k, ctx, loc, params, pca)
    if ctx.m < n and ctx.m >= 2:
        m2 = ctx.m // 2
        c2 = replace(ctx, m=m2, offs=np.unique(np.round(np.linspace(1, m2, min(m2, params.n_offsets))).astype(int)))
        e_don2, e_spl2 = _check(P, k, c2, loc, params, pca)
        e_don, e_spl = (_grow(x, x2, n / ctx.m) for x, x2 in ((e_don, e_don2), (e_spl, e_spl2)))
    return e_don, e_spl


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


def _grow(e: float, e_half: float, ratio: float) -> float:
    """Error ``e`` at a pseudo-gap length m, extrapolated to ``ratio`` * m by its growth from m/2 (exponent 0–3)."""
    if not (np.isfinite(e) and np.isfinite(e_half)) or e <= 0 or e_half <= 0:
        return e
    return e * ratio ** float(np.clip(np.log2(e / e_half), 0.0, 3.0))


def _check(
    P: np.ndarray, k: int, ctx: _Context, loc: np.ndarray, params: FillParams, pca: bool = False
) -> tuple[float, float]:
    """(donor, spline) RMS error (mm) on up to ``n_check`` of the policy's pseudo-gaps, chosen where the
    donors are present; donor NaN where they never are, spline NaN without ``min_sites`` fills.
    ``pca``: ``loc`` is the PCA residual over the window (it picks the sites), the errors are those of
    :func:`_pca_site_errors` (refitted without each pseudo-gap's samples: out of sample)."""
    ed = _site_errors(loc, ctx)
    good = np.flatnonzero(np.isfinite(ed).all(axis=1)) if ed.size else np.zeros(0, dtype=int)
    pool = good if good.size else np.arange(ctx.starts.size)
    sites = pool[np.unique(np.round(np.linspace(0, pool.size - 1, min(params.n_check, pool.size))).astype(int))]
    if pca and good.size:
        ed = np.full_like(ed, np.nan)
        ed[sites] = _pca_site_errors(P, k, ctx, sites, params)
    es = _spline_site_errors(P, k, ctx, sites, params)
    ok = np.isfinite(es)
    if ok.sum() < min(params.min_sites, sites.size):
        return float("nan"), float("nan")
    e_spl = float(np.sqrt(np.mean(es[ok])))
    de = ed[sites][ok]
    fin = np.isfinite(de).all(axis=1)
    e_don = float(np.sqrt(np.mean(de[fin]))) if good.size and fin.any() else float("nan")
    return e_don, e_spl


def fill_one(
    P: np.ndarray, k: int, a: int, b: int, method: str, params: FillParams = FillParams(), rate_hz: float = 100.0
) -> GapFill | None:
    """Fill gap [a, b) of marker ``k`` by ``method`` ('spline' | 'rigid' | 'pattern' | 'pca' | 'auto' = the
    cleaning policy); None if impossible."""
    if method == "spline":
        return _spline(P, k, a, b, params)
    if method == "rigid":
        return fill_rigid(P, k, a, b, None, params, rate_hz)
    if method == "pattern":
        return fill_pattern(P, k, a, b, None, params, rate_hz)
    if method == "pca":
        return fill_pca(P, k, a, b, params, rate_hz)
    if method == "auto":
        return fill_policy(P, k, a, b, rate_hz, params)
    raise ValueError(f"unknown fill method {method!r}")


def fill_policy(
    P: np.ndarray, k: int, a: int, b: int, rate_hz: float, params: FillParams = FillParams()
) -> GapFill | None:
    """The policy of :func:`fill_gaps` for one gap [a, b) of marker ``k``; None = not filled.

    Gaps up to ``spline_max_s``: spline (else the donor fill). Longer gaps up to ``max_gap_s``: of rigid
    and pattern the one with the smaller donor score (``GapFill.cv_mm``); that one (and the pca fill,
    with ``pca_in_policy``) is compared with the spline on up to ``n_check`` pseudo-gaps cut into the
    marker's own measured samples of the window where the donors are present (where they never are, the
    donor's score stands for its error; the pca model is refitted without each pseudo-gap's samples, and
    pca is a candidate only where the pseudo-gaps have the gap's own length, it could be refitted on
    them, and the gap's score leverage stays within the fitted frames); the candidate with the smallest
    error ratio to the spline is used if that ratio is ≤ 1, else the spline. Pseudo-gaps are of the
    gap's length, or halved until there is room; then each method's error is extrapolated to the gap's
    length by its own growth from half that length (:func:`_grow`). Without any room: the spline up to
    ``spline_medium_s``, the best-scored candidate beyond. Longer gaps: None.
    """
    n = b - a
    if n > int(round(params.max_gap_s * rate_hz)):
        return None
    if n <= int(round(params.spline_max_s * rate_hz)):
        spl = _spline(P, k, a, b, params)
        if spl is not None:
            return spl
    return fill_all(P, k, a, b, rate_hz, params, all_methods=False)["auto"]


def fill_gaps(
    P: np.ndarray, status: np.ndarray, rate_hz: float, params: FillParams = FillParams()
) -> tuple[np.ndarray, np.ndarray]:
    """Fill every gap of every marker by the policy (:func:`fill_policy`); return (positions, status).

    P : (T, K, 3) mm, NaN where missing or rejected (only finite samples are used as sources).
    status : (T, K) uint8 :class:`Status` codes (MEASURED / SWAPPED for present samples).
    Returns new arrays; filled samples get SPLINE / RIGID / PATTERN (pca: :data:`METHODS`), others keep their code.
    """
    P = np.asarray(P, dtype=np.float64)
    out = P.copy()
    st = np.array(status, dtype=np.uint8, copy=True)
    T, K, _ = P.shape
    v = np.isfinite(P[:, :, 0])
    max_n = int(round(params.max_gap_s * rate_hz))
    for k in range(K):
        if not v[:, k].any():
            continue
        for a, b in runs(~v[:, k]):
            g = fill_policy(P, k, a, b, rate_hz, params) if b - a <= max_n else None
            if g is not None:
                out[a:b, k] = g.est
                st[a:b, k] = METHODS[g.method]
    return out, st
