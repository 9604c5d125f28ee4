"""Gap filling of marker trajectories: cubic spline, rigid-body fill, pattern fill (thesis §6.4.3:
"interpolating for the missing ones", done by hand in the vendor software there).

Methods (each fills one gap [a, b) of one marker k from *measured* samples only — a
filled sample is never a donor):

- ``spline``: cubic spline through up to ``context`` measured samples on each side
  (scipy ``CubicSpline``, natural ends); needs samples on both sides.
- ``rigid``: markers on the same segment (donors, ≥ 3, present through the whole gap)
  define the segment's motion; the marker's position in the segment frame at the frame
  before the gap (and after it) is carried through the gap by the donors' best-fit
  rotation + translation (Kabsch/SVD); the two one-sided estimates are blended linearly.
- ``pattern``: one donor marker (the most constant distance); the marker follows the
  donor's trajectory with an offset interpolated linearly between the gap edges.

:func:`fill_gaps` applies the policy: gaps up to ``spline_max_s`` by spline, longer ones up
to ``max_gap_s`` by rigid, else pattern; gaps longer than ``max_gap_s`` stay NaN
(``Status.MISSING``/``REJECTED``), and no value is ever forward-filled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from postproc.runs import runs
from postproc.segments import DistanceStats, distance_stats, donors
from postproc.status import Status


@dataclass(frozen=True)
class FillParams:
    """Gap-filling policy (seconds are converted to frames with the MOCAP rate)."""

    spline_max_s: float = 0.1
    max_gap_s: float = 1.0
    context: int = 8
    donor_max_spread_mm: float = 8.0
    n_rigid_donors: int = 4
    #: a rigid donor cluster must predict the marker across the gap (before -> after + after -> before)
    #: within this sum, else rigid fill declines (2 x the donor tolerance)
    rigid_max_cross_mm: float = 16.0
    #: without a local check, spline rather than pattern up to this gap (bench/gapfill.py: on the three
    #: real files the spline beats pattern fill up to ~0.3 s, pattern wins beyond)
    spline_medium_s: float = 0.3


def fill_spline(P: np.ndarray, k: int, a: int, b: int, context: int = 8) -> np.ndarray | None:
    """Cubic-spline estimate of marker ``k`` on frames [a, b); P (T, K, 3) mm. None if not possible."""
    T = P.shape[0]
    v = np.isfinite(P[:, k, 0])
    left = np.flatnonzero(v[max(0, a - 4 * context):a])[-context:] + max(0, a - 4 * context)
    right = np.flatnonzero(v[b:min(T, b + 4 * context)])[:context] + b
    if left.size < 1 or right.size < 1 or left.size + right.size < 2:
        return None
    t = np.concatenate([left, right]).astype(np.float64)
    y = P[t.astype(int), k]
    tt = np.arange(a, b, dtype=np.float64)
    if t.size < 4:
        return np.stack([np.interp(tt, t, y[:, c]) for c in range(3)], axis=1)
    return CubicSpline(t, y, axis=0, bc_type="natural")(tt)


def _kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best rotation R (N,3,3) and translation t (N,3) with dst ≈ R src + t.

    src : (M, 3) donor positions at the reference frame; dst : (N, M, 3) at each gap frame.
    """
    cs = src.mean(axis=0)
    cd = dst.mean(axis=1)
    H = np.einsum("mi,nmj->nij", src - cs, dst - cd[:, None, :])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", U, Vt)))
    D = np.zeros_like(H)
    D[:, 0, 0] = 1
    D[:, 1, 1] = 1
    D[:, 2, 2] = d
    R = np.einsum("nji,njk,nlk->nil", Vt, D, U)  # V D U^T
    t = cd - np.einsum("nij,j->ni", R, cs)
    return R, t


def _refs(v: np.ndarray, a: int, b: int) -> list[int]:
    T = v.shape[0]
    out = []
    if a - 1 >= 0 and v[a - 1]:
        out.append(a - 1)
    if b < T and v[b]:
        out.append(b)
    return out


def _blend(ests: list[np.ndarray], refs: list[int], a: int, b: int) -> np.ndarray:
    if len(ests) == 1:
        return ests[0]
    w = (np.arange(a, b) - refs[0]) / float(refs[1] - refs[0])
    return ests[0] * (1 - w)[:, None] + ests[1] * w[:, None]


def _rigid_sets(spread: np.ndarray, cand: list[int], n: int, tol: float, max_sets: int = 6) -> list[list[int]]:
    """Candidate donor sets: greedy clusters of mutually near-rigid markers, one per leading donor."""
    sets: list[list[int]] = []
    for first in cand[:max_sets]:
        s = [first]
        for j in cand:
            if j not in s and all(spread[j, i] <= tol for i in s):
                s.append(j)
            if len(s) == n:
                break
        if len(s) >= 3 and sorted(s) not in [sorted(x) for x in sets]:
            sets.append(s)
    return sets


def _rigid_predict(P: np.ndarray, k: int, ref: int, donors_: list[int], frames: np.ndarray) -> np.ndarray | None:
    s = P[ref, donors_]
    sv = np.linalg.svd(s - s.mean(axis=0), compute_uv=False)
    if sv[1] < 5.0:  # donors (nearly) collinear: rotation about their line undetermined
        return None
    R, t = _kabsch(s, P[frames][:, donors_])
    return np.einsum("nij,j->ni", R, P[ref, k]) + t


def fill_rigid(P: np.ndarray, k: int, a: int, b: int, cand: list[int], n_donors: int = 4,
               spread: np.ndarray | None = None, tol: float = 8.0, local_spline: bool = False,
               context: int = 8, max_cross_err_mm: float = np.inf) -> np.ndarray | None:
    """Rigid-body estimate of marker ``k`` on [a, b) from donor markers ``cand`` (best first).

    Donor sets are clusters of mutually near-rigid markers (pairwise ``spread`` <= ``tol`` mm);
    with samples on both sides of the gap, the set that best predicts the marker *across*
    the gap (reference before -> frame after, and back) is used.
    """
    v = np.isfinite(P[:, :, 0])
    refs = _refs(v[:, k], a, b)
    if not refs:
        return None
    ok = [j for j in cand if v[a:b, j].all() and all(v[r, j] for r in refs)]
    if len(ok) < 3:
        return None
    sets = _rigid_sets(spread, ok, n_donors, tol) if spread is not None else [ok[:n_donors]]
    best, best_err = None, np.inf
    for ds in sets:
        if len(refs) == 2:
            p1 = _rigid_predict(P, k, refs[0], ds, np.array([refs[1]]))
            p0 = _rigid_predict(P, k, refs[1], ds, np.array([refs[0]]))
            if p1 is None or p0 is None:
                continue
            err = float(np.linalg.norm(p1[0] - P[refs[1], k]) + np.linalg.norm(p0[0] - P[refs[0], k]))
        else:
            err = 0.0
        if err < best_err:
            best, best_err = ds, err
        if len(refs) == 1:
            break
    if best is None or best_err > max_cross_err_mm:
        return None
    frames = np.arange(a, b)
    if local_spline and len(refs) == 2:
        est = _rigid_local_spline(P, k, a, b, best, refs[0], context)
        if est is not None:
            return est
    ests = [_rigid_predict(P, k, r, best, frames) for r in refs]
    if any(e is None for e in ests):
        return None
    return _blend(ests, refs, a, b)  # type: ignore[arg-type]


def _rigid_local_spline(P: np.ndarray, k: int, a: int, b: int, ds: list[int], ref: int, context: int) -> np.ndarray | None:
    """Marker ``k`` in the donors' frame, spline-interpolated across the gap, carried by the donors.

    The marker's coordinates relative to the segment (donor cluster ``ds``) are measured on up to
    ``context`` frames each side of the gap (where marker and donors are present), a cubic spline
    through them bridges the gap (soft-tissue drift), and the donors' motion maps it back.
    Off by default: on the real files of bench/gapfill.py it was worse than the linear blend for
    gaps >= 0.3 s (the spline of the local coordinates overshoots).
    """
    T = P.shape[0]
    v = np.isfinite(P[:, :, 0])
    ok = v[:, k] & v[:, ds].all(axis=1)
    left = np.flatnonzero(ok[max(0, a - 4 * context):a])[-context:] + max(0, a - 4 * context)
    right = np.flatnonzero(ok[b:min(T, b + 4 * context)])[:context] + b
    if left.size < 2 or right.size < 2:
        return None
    ctx = np.concatenate([left, right])
    src = P[ref, ds]
    sv = np.linalg.svd(src - src.mean(axis=0), compute_uv=False)
    if sv[1] < 5.0:
        return None
    Rc, tc = _kabsch(src, P[ctx][:, ds])
    loc = np.einsum("nji,nj->ni", Rc, P[ctx, k] - tc)  # R^T (m - t)
    lg = CubicSpline(ctx.astype(float), loc, axis=0, bc_type="natural")(np.arange(a, b, dtype=float))
    Rg, tg = _kabsch(src, P[a:b][:, ds])
    return np.einsum("nij,nj->ni", Rg, lg) + tg


def fill_pattern(P: np.ndarray, k: int, a: int, b: int, cand: list[int], max_tries: int = 6) -> np.ndarray | None:
    """Pattern estimate of marker ``k`` on [a, b): follows one donor with a linearly varying offset.

    Among the first ``max_tries`` donors present throughout the gap, the one whose offset to the
    marker changes least across the gap is used.
    """
    v = np.isfinite(P[:, :, 0])
    refs = _refs(v[:, k], a, b)
    if not refs:
        return None
    ok = [j for j in cand if v[a:b, j].all() and all(v[r, j] for r in refs)][:max_tries]
    if not ok:
        return None
    if len(refs) == 2:
        change = [np.linalg.norm((P[refs[1], k] - P[refs[1], j]) - (P[refs[0], k] - P[refs[0], j])) for j in ok]
        j = ok[int(np.argmin(change))]
    else:
        j = ok[0]
    ests = [P[a:b, j] + (P[r, k] - P[r, j]) for r in refs]
    return _blend(ests, refs, a, b)


METHODS = {"spline": Status.SPLINE, "rigid": Status.RIGID, "pattern": Status.PATTERN}


def fill_one(P: np.ndarray, k: int, a: int, b: int, method: str, stats: DistanceStats | None,
             params: FillParams = FillParams(), rate_hz: float = 100.0) -> np.ndarray | None:
    """Fill gap [a, b) of marker ``k`` by ``method`` ('spline' | 'rigid' | 'pattern' | 'auto' = the
    cleaning policy, which needs ``rate_hz``); None if impossible."""
    if method == "spline":
        if a == 0 or b >= P.shape[0]:
            return None
        return fill_spline(P, k, a, b, params.context)
    if stats is None:
        stats = distance_stats(P)
    cand = donors(stats, k, params.donor_max_spread_mm)
    if method == "rigid":
        return fill_rigid(P, k, a, b, cand, params.n_rigid_donors, stats.spread, params.donor_max_spread_mm,
                          max_cross_err_mm=params.rigid_max_cross_mm)
    if method == "auto":
        return fill_policy(P, k, a, b, cand, stats, rate_hz, params)[0]
    if method == "pattern":
        return fill_pattern(P, k, a, b, cand)
    raise ValueError(f"unknown fill method {method!r}")


def _try(P: np.ndarray, k: int, a: int, b: int, m: str, cand: list[int], stats: DistanceStats,
         params: FillParams) -> np.ndarray | None:
    T = P.shape[0]
    if m == "spline":
        return fill_spline(P, k, a, b, params.context) if 0 < a and b < T else None
    if m == "rigid":
        return fill_rigid(P, k, a, b, cand, params.n_rigid_donors, stats.spread,
                          params.donor_max_spread_mm, max_cross_err_mm=params.rigid_max_cross_mm)
    return fill_pattern(P, k, a, b, cand)


def _local_check(P: np.ndarray, k: int, a: int, b: int, methods: list[str], cand: list[int],
                 stats: DistanceStats, params: FillParams) -> dict[str, float]:
    """RMSE of each method on pseudo-gaps of the same length cut into the measured samples next
    to the real gap (before and after, where there is room); {} when there is no room."""
    T = P.shape[0]
    n = b - a
    c = params.context
    v = np.isfinite(P[:, k, 0])
    sites = []
    if a - n - 2 * c >= 0 and v[a - n - 2 * c:a].all():
        sites.append(a - n - c)
    if b + n + 2 * c <= T and v[b:b + n + 2 * c].all():
        sites.append(b + c)
    if not sites:
        return {}
    err: dict[str, list[float]] = {m: [] for m in methods}
    for s0 in sites:
        Q = P.copy()
        truth = P[s0:s0 + n, k].copy()
        Q[s0:s0 + n, k] = np.nan
        for m in methods:
            e = _try(Q, k, s0, s0 + n, m, cand, stats, params)
            if e is not None:
                err[m].append(float(np.mean(np.sum((e - truth) ** 2, axis=1))))
    return {m: float(np.sqrt(np.mean(x))) for m, x in err.items() if len(x) == len(sites)}


def fill_policy(P: np.ndarray, k: int, a: int, b: int, cand: list[int], stats: DistanceStats, rate_hz: float,
                params: FillParams = FillParams()) -> tuple[np.ndarray | None, str]:
    """The policy of :func:`fill_gaps` for one gap [a, b) of marker ``k``: (estimate or None, method).

    Gaps up to ``spline_max_s``: spline (else rigid, else pattern). Longer gaps up to
    ``max_gap_s``: rigid when a donor cluster predicts the marker across the gap; otherwise
    pattern or spline, whichever has the smaller error on pseudo-gaps of the same length cut
    into the marker's own measured samples beside the gap (local cross-validation), and without
    room for that: spline up to ``spline_medium_s``, pattern beyond. Longer gaps: not filled.
    """
    n = b - a
    if n > int(round(params.max_gap_s * rate_hz)):
        return None, ""
    if n <= int(round(params.spline_max_s * rate_hz)):
        for m in ("spline", "rigid", "pattern"):
            est = _try(P, k, a, b, m, cand, stats, params)
            if est is not None:
                return est, m
        return None, ""
    est = _try(P, k, a, b, "rigid", cand, stats, params)
    if est is not None:  # validated across the gap (rigid_max_cross_mm)
        return est, "rigid"
    ests = {m: _try(P, k, a, b, m, cand, stats, params) for m in ("pattern", "spline")}
    avail = [m for m, e in ests.items() if e is not None]
    if not avail:
        return None, ""
    if len(avail) == 2:
        check = _local_check(P, k, a, b, avail, cand, stats, params)
        if len(check) == 2:
            m = min(check, key=check.get)  # type: ignore[arg-type]
            return ests[m], m
        m = "spline" if n <= int(round(params.spline_medium_s * rate_hz)) else "pattern"
        return ests[m], m
    return ests[avail[0]], avail[0]


def fill_gaps(P: np.ndarray, status: np.ndarray, rate_hz: float, params: FillParams = FillParams(),
              stats: DistanceStats | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fill every gap of every marker by the policy (:func:`fill_policy`); return (positions, status).

    P : (T, K, 3) mm, NaN where missing or rejected (only finite samples are used as sources).
    status : (T, K) uint8 :class:`Status` codes (MEASURED / SWAPPED for present samples).
    Returns new arrays; filled samples get SPLINE / RIGID / PATTERN, others keep their code.
    """
    P = np.asarray(P, dtype=np.float64)
    out = P.copy()
    st = np.array(status, dtype=np.uint8, copy=True)
    T, K, _ = P.shape
    if stats is None:
        stats = distance_stats(P)
    v = np.isfinite(P[:, :, 0])
    for k in range(K):
        if not v[:, k].any():
            continue
        cand = donors(stats, k, params.donor_max_spread_mm)
        for a, b in runs(~v[:, k]):
            est, m = fill_policy(P, k, a, b, cand, stats, rate_hz, params)
            if est is not None:
                out[a:b, k] = est
                st[a:b, k] = METHODS[m]
    return out, st
