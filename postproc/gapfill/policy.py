"""The cleaning's gap-fill policy: which method fills a gap (:func:`fill_policy`), every gap of a trial
(:func:`fill_gaps`), every method side by side (:func:`fill_all`, for the self-test and the benchmark)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from postproc.errors import PostprocError
from postproc.gapfill.context import _Context, _context
from postproc.gapfill.params import FillParams, GapFill
from postproc.gapfill.pca import _pca_site_errors
from postproc.gapfill.registry import get_method
from postproc.gapfill.score import _site_errors
from postproc.gapfill.spline import _spline
from postproc.runs import runs
from postproc.status import Status

#: per-sample provenance code of each method
METHODS = {"spline": Status.SPLINE, "rigid": Status.RIGID, "pattern": Status.PATTERN, "pca": Status.PCA}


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
        names = ["rigid", "pattern"] + (["pca"] if (all_methods or params.pca_in_policy) else [])
        for m in names:
            c = get_method(m)(P, k, a, b, ctx, params)
            if c is not None:
                if c.local is None:  # every method but the spline gives it (registry.Candidate)
                    raise PostprocError(f"gap-fill method {m!r} gave no local trajectory for the policy to check")
                out[m], errs[m] = c.fill, c.local
                if m == "pca":
                    errs["pca_ext"] = np.array(c.extrapolation)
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
    """Fill gap [a, b) of marker ``k`` by ``method`` (a name of :data:`~postproc.gapfill.registry.FILL_METHODS`:
    'spline' | 'rigid' | 'rigid2+1' | 'rigid2' | 'pattern' | 'pca'; or 'auto' = the cleaning policy); None if
    impossible. ValueError for an unknown name."""
    if method == "auto":
        return fill_policy(P, k, a, b, rate_hz, params)
    f = get_method(method)
    ctx = None if method == "spline" else _context(P, k, a, b, None, rate_hz, params)
    c = f(P, k, a, b, ctx, params)
    return None if c is None else c.fill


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
