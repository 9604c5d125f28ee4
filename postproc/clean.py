"""MOCAP cleaning with provenance: phantom rejection, label-swap repair, spike and distance checks,
then gap filling (thesis §6.4.3: "removing phantom markers and interpolating for the missing ones").

Steps, in order (every decision is recorded per sample in ``status`` and counted in ``report``):

1. Unlabelled columns (``Unlabeled01``, ``*12``, ``M003``, empty names) are phantoms by
   definition: removed, counted.
2. Label swaps: for candidate pairs (a joint's two markers, a marker and its left/right
   counterpart), a frame where exchanging the two labels makes the trajectories continue
   far better than keeping them (linear prediction from the last two present samples, also
   across short gaps; with one marker absent: the other appears where the absent one was
   predicted — a hand-over, unless it was seen in the last frames and stays nearer its own last
   sample than that) toggles the pair's swap state; stretches between two such frames
   are relabelled (``SWAPPED``).
3. Spikes: a sample far off the mid-point of its neighbours (acceleration above
   ``a_max``) is rejected.
4. Distance constraints: distances to markers that keep a near-constant distance to the
   marker (learned, :mod:`postproc.segments`) must stay within tolerance; a sample that breaks
   most of them while they agree with each other is rejected.
5. Gap filling (:mod:`postproc.gapfill`) of missing and rejected samples up to ``max_gap_s``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from postproc.gapfill import FillParams, fill_gaps
from postproc.markers import MarkerData
from postproc.markerset import MarkerSet
from postproc.runs import longest_run
from postproc.segments import distance_stats, donors
from postproc.status import FILLED, Status

_UNLABELLED = re.compile(r"^(\s*|\*\d*|unlabel+ed.*|unnamed.*|unknown.*|m\d{3,}|marker\d*_?\d*|\d+)$", re.IGNORECASE)


def is_unlabelled(name: str) -> bool:
    """True for names a labelling software gives unidentified points."""
    return bool(_UNLABELLED.match(name))


@dataclass(frozen=True)
class CleanParams:
    a_max_m_s2: float = 400.0  #: acceleration above which an isolated sample is a spike
    spike_floor_mm: float = 12.0  #: ... but never below this deviation
    swap_min_jump_mm: float = 25.0  #: a swap must remove at least this prediction error
    swap_ratio: float = 0.25  #: swapped prediction error / kept prediction error below this
    dist_tol_mm: float = 20.0  #: distance-constraint tolerance (at least)
    dist_k: float = 8.0  #: ... or this many robust spreads
    partner_max_spread_mm: float = 6.0
    fill: FillParams = field(default_factory=FillParams)


@dataclass(frozen=True)
class CleanResult:
    """Cleaned labelled markers with per-sample provenance.

    data : MarkerData, labelled markers only, rejected samples removed, gaps filled.
    status : (T, K) uint8 :class:`Status`.
    rejected : (T, K) bool — measured samples that were rejected (filled or not afterwards).
    phantom_columns : names of the unlabelled columns removed.
    swaps : (marker a, marker b, first frame index, stop index) of each repaired swap.
    report : counts (JSON-ready).
    """

    data: MarkerData
    status: np.ndarray
    rejected: np.ndarray
    phantom_columns: tuple[str, ...]
    swaps: tuple[tuple[str, str, int, int], ...]
    report: dict


def _mirror(name: str) -> str | None:
    for a, b in (("R_", "L_"), ("L_", "R_"), ("R.", "L."), ("L.", "R."), ("R", "L"), ("L", "R")):
        if name.startswith(a):
            return b + name[len(a) :]
    return None


def swap_pairs(labels: tuple[str, ...], ms: MarkerSet | None) -> list[tuple[int, int]]:
    """Candidate (a, b) index pairs for label-swap repair."""
    idx = {n: i for i, n in enumerate(labels)}
    out: set[tuple[int, int]] = set()
    if ms is not None:
        for _, mk in ms.joints:
            for i in range(len(mk)):
                for j in range(i + 1, len(mk)):
                    if mk[i] in idx and mk[j] in idx:
                        a, b = sorted((idx[mk[i]], idx[mk[j]]))
                        out.add((a, b))
    for n, i in idx.items():
        m = _mirror(n)
        if m is not None and m in idx:
            a, b = sorted((i, idx[m]))
            out.add((a, b))
    return sorted(out)


def _predict(X: np.ndarray, max_gap: int) -> np.ndarray:
    """(T, 3) linear prediction of each sample from the last two present samples before it
    (also across short gaps, up to ``max_gap`` frames); NaN where there are none.

    X : (T, 3) with NaN rows for missing samples.
    """
    T = X.shape[0]
    ok = np.isfinite(X[:, 0])
    idx = np.where(ok, np.arange(T), -1)
    last = np.maximum.accumulate(idx)  # last present index <= t
    l1 = np.concatenate([[-1], last[:-1]])  # last present index < t
    l2 = np.full(T, -1)
    good = l1 >= 0
    l2[good] = np.concatenate([[-1], last[:-1]])[l1[good]]  # last present index < l1
    out = np.full((T, 3), np.nan)
    t = np.arange(T)
    sel = (l1 >= 0) & (l2 >= 0) & (t - l1 <= max_gap) & (l1 - l2 <= max_gap)
    a, b = l1[sel], l2[sel]
    out[sel] = X[a] + (X[a] - X[b]) * ((t[sel] - a) / (a - b))[:, None]
    return out


def _last(X: np.ndarray, max_gap: int) -> np.ndarray:
    """(T, 3) the last present sample before each frame, if within ``max_gap`` frames; NaN otherwise.

    X : (T, 3) with NaN rows for missing samples.
    """
    T = X.shape[0]
    idx = np.where(np.isfinite(X[:, 0]), np.arange(T), -1)
    l1 = np.concatenate([[-1], np.maximum.accumulate(idx)[:-1]])
    out = np.full((T, 3), np.nan)
    sel = (l1 >= 0) & (np.arange(T) - l1 <= max_gap)
    out[sel] = X[l1[sel]]
    return out


def repair_swaps(
    P: np.ndarray, pairs: list[tuple[int, int]], params: CleanParams, max_gap: int = 20
) -> list[tuple[int, int, int, int]]:
    """Find and undo label swaps in place. P (T, K, 3) mm. Returns (a, b, start, stop) per stretch.

    Events are found on the data as recorded: entering and leaving a swapped stretch both look
    like an exchange of the two trajectories against their linear prediction from the last two
    present samples (also across short gaps, where a swap often starts); events toggle the state.
    """
    T = P.shape[0]
    done: list[tuple[int, int, int, int]] = []
    if T < 3:
        return done
    for a, b in pairs:
        pa, pb = _predict(P[:, a], max_gap), _predict(P[:, b], max_gap)
        xa, xb = P[:, a], P[:, b]
        ka, kb = np.linalg.norm(xa - pa, axis=1), np.linalg.norm(xb - pb, axis=1)  # keep
        sa, sb = np.linalg.norm(xb - pa, axis=1), np.linalg.norm(xa - pb, axis=1)  # swapped
        with np.errstate(invalid="ignore"):
            both = np.isfinite(ka + kb + sa + sb)
            keep = np.where(both, ka + kb, np.where(np.isfinite(kb + sb), kb, ka))
            swap = np.where(both, sa + sb, np.where(np.isfinite(kb + sb), sb, sa))
            # one marker without a prediction (it reappears after a long gap): judge by the other
            ev = (keep - swap > params.swap_min_jump_mm) & (swap < params.swap_ratio * keep)
            # hand-over: one marker vanishes and the other, unseen for a while, appears right where
            # the vanished one was predicted (within a quarter of their usual distance)
            dab = np.linalg.norm(xa - xb, axis=1)
            if np.isfinite(dab).any():
                tol = 0.25 * float(np.nanmedian(dab))
                fa, fb = np.isfinite(xa[:, 0]), np.isfinite(xb[:, 0])
                jump = params.swap_min_jump_mm
                # without a linear prediction (fewer than two recent samples: it just reappeared), a marker
                # still seen in the last frames that stays nearer its own last sample than to the vanished
                # one's prediction continues its own track, whatever their distance (hands together)
                ha = np.linalg.norm(xa - _last(xa, max_gap), axis=1)
                hb = np.linalg.norm(xb - _last(xb, max_gap), axis=1)
                own_a, own_b = np.isfinite(ha) & (ha <= sb), np.isfinite(hb) & (hb <= sa)
                away_a = (~np.isfinite(pa[:, 0]) & ~own_a) | ((ka - sb > jump) & (sb < params.swap_ratio * ka))
                away_b = (~np.isfinite(pb[:, 0]) & ~own_b) | ((kb - sa > jump) & (sa < params.swap_ratio * kb))
                ev |= fa & ~fb & away_a & (sb < tol)
                ev |= fb & ~fa & away_b & (sa < tol)
        raw_ev = np.flatnonzero(ev).tolist()
        # an event right after another is the same exchange seen twice (after a hand-over the new
        # marker's prediction still leans on its stale pre-gap samples): keep the first
        events = [e for i, e in enumerate(raw_ev) if i == 0 or e - raw_ev[i - 1] > 1]
        for i in range(0, len(events), 2):
            s = events[i]
            e = events[i + 1] if i + 1 < len(events) else T
            P[s:e, [a, b]] = P[s:e, [b, a]]
            done.append((a, b, s, e))
    return done


def _spikes(P: np.ndarray, rate_hz: float, params: CleanParams) -> np.ndarray:
    """(T, K) bool: isolated samples far off the mid-point of their neighbours."""
    dt = 1.0 / rate_hz
    thr = max(params.spike_floor_mm, params.a_max_m_s2 * dt * dt * 1000.0)
    mid = 0.5 * (P[:-2] + P[2:])
    dev = np.linalg.norm(P[1:-1] - mid, axis=2)
    out = np.zeros(P.shape[:2], dtype=bool)
    with np.errstate(invalid="ignore"):
        out[1:-1] = dev > thr
    return out


def _distance_violations(P: np.ndarray, params: CleanParams) -> np.ndarray:
    """(T, K) bool: samples breaking most of their near-constant distances."""
    T, K, _ = P.shape
    stats = distance_stats(P, max_frames=800)
    bad = np.zeros((T, K), dtype=bool)
    for k in range(K):
        part = donors(stats, k, params.partner_max_spread_mm)[:6]
        if len(part) < 2:
            continue
        tol = np.maximum(params.dist_tol_mm, params.dist_k * stats.spread[k, part])
        d = np.linalg.norm(P[:, [k]] - P[:, part], axis=2)  # (T, n)
        dev = np.abs(d - stats.median[k, part])
        # a partner counts only if the distance stays well within tolerance in 80 % of the frames
        # (a joint that flexes now and then makes a distance constant "most of the time" only)
        with np.errstate(invalid="ignore"):
            p90 = np.array(
                [np.percentile(c[np.isfinite(c)], 80) if np.isfinite(c).sum() > 10 else np.inf for c in dev.T]
            )
        keep = p90 <= 0.5 * tol
        if keep.sum() < 2:
            continue
        d, dev, tol = d[:, keep], dev[:, keep], tol[keep]
        with np.errstate(invalid="ignore"):
            viol = dev > tol
        present = np.isfinite(d)
        nv = viol.sum(axis=1)
        npres = present.sum(axis=1)
        bad[:, k] = (npres >= 2) & (nv >= 2) & (nv > 0.5 * npres)
    return bad


def clean(d: MarkerData, ms: MarkerSet | None = None, params: CleanParams = CleanParams()) -> CleanResult:
    """Clean ``d`` (see module docstring). Only labelled columns survive."""
    keep = [k for k, n in enumerate(d.labels) if not is_unlabelled(n)]
    phantoms = tuple(n for n in d.labels if is_unlabelled(n))
    labels = tuple(d.labels[k] for k in keep)
    P = d.positions[:, keep].copy()
    T, K, _ = P.shape
    measured = np.isfinite(P).all(axis=2)
    pairs = swap_pairs(labels, ms)
    swaps = repair_swaps(P, pairs, params)
    swapped = np.zeros((T, K), dtype=bool)
    for a, b, s, e in swaps:
        swapped[s:e, a] = swapped[s:e, b] = True
    spikes = _spikes(P, d.rate_hz, params) & measured
    P[spikes] = np.nan
    dist_bad = _distance_violations(P, params) & measured & ~spikes
    P[dist_bad] = np.nan
    rejected = spikes | dist_bad
    status = np.full((T, K), Status.MISSING, dtype=np.uint8)
    status[measured] = Status.MEASURED
    status[measured & swapped] = Status.SWAPPED
    status[rejected] = Status.REJECTED
    filled, status = fill_gaps(P, status, d.rate_hz, params.fill)
    n_meas = int(measured.sum())
    report = {
        "frames": T,
        "markers": K,
        "phantom_columns": len(phantoms),
        "phantom_samples": int(
            np.isfinite(d.positions[:, [k for k in range(d.n_markers) if k not in keep]]).all(axis=2).sum()
        )
        if phantoms
        else 0,
        "measured_samples": n_meas,
        "rejected_spike": int(spikes.sum()),
        "rejected_distance": int(dist_bad.sum()),
        "rejected_percent": round(100.0 * float(rejected.sum()) / max(n_meas, 1), 3),
        "swaps_repaired": len(swaps),
        "swapped_samples": int((measured & swapped).sum()),
        "filled": {Status(s).name.lower(): int((status == s).sum()) for s in FILLED},
        "left_missing": int(((status == Status.MISSING) | (status == Status.REJECTED)).sum()),
        "longest_unfilled_gap_frames": max((longest_run(~np.isfinite(filled[:, k, 0])) for k in range(K)), default=0),
    }
    out = d.with_positions(filled, labels=labels)
    return CleanResult(
        out, status, rejected, phantoms, tuple((labels[a], labels[b], s, e) for a, b, s, e in swaps), report
    )
