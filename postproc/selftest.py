"""Gap-fill self-test on a user's own data: cut synthetic gaps into measured samples, fill them, score.

For each gap length, ``n_gaps`` gaps are cut at random (marker, start) places where the
marker was measured for the gap plus ``context`` frames on each side; all gaps of one
length are cut into one copy at once (so donors are sometimes missing too, as in real
data), distance statistics are learned from that copy, and every method fills every gap.
RMSE (mm) per method is over the samples of the gaps that *all three* methods could fill (a fair
comparison); coverage says which fraction of the gaps each method could fill at all. ``auto``
is the cleaning policy (what ``kinlab mocap clean`` does); its own RMSE covers every gap it filled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.gapfill import FillParams, fill_one
from postproc.markers import MarkerData
from postproc.segments import distance_stats

DEFAULT_GAPS_S = (0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)
METHODS = ("spline", "rigid", "pattern")
ALL_METHODS = METHODS + ("auto",)  # auto = the cleaning policy (spline short, rigid else pattern long)


@dataclass(frozen=True)
class SelftestRow:
    gap_s: float
    gap_frames: int
    method: str
    n_gaps: int          # gaps cut
    n_common: int        # gaps all methods filled (the RMSE set)
    coverage: float      # fraction of cut gaps this method filled
    rmse_mm: float       # over the common set
    rmse_own_mm: float   # over every gap this method filled
    rmse_pair_mm: float = float("nan")         # over the gaps this method and the spline both filled
    spline_pair_mm: float = float("nan")       # the spline's RMSE over those same gaps


def _cut_sites(valid: np.ndarray, n: int, ctx: int, n_gaps: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    T, K = valid.shape
    ok = []
    taken = np.zeros_like(valid)
    for _ in range(n_gaps * 50):
        if len(ok) >= n_gaps:
            break
        k = int(rng.integers(K))
        if T - n - 2 * ctx <= 0:
            break
        a = int(rng.integers(ctx, T - n - ctx))
        if valid[a - ctx:a + n + ctx, k].all() and not taken[a - ctx:a + n + ctx, k].any():
            ok.append((k, a))
            taken[a - ctx:a + n + ctx, k] = True
    return ok


def selftest(d: MarkerData, rng: np.random.Generator, gaps_s: tuple[float, ...] = DEFAULT_GAPS_S,
             n_gaps: int = 40, params: FillParams = FillParams(), markers: list[str] | None = None,
             progress=None) -> list[SelftestRow]:  # type: ignore[no-untyped-def]
    """Cut, fill and score; see the module docstring. ``markers`` restricts the cut markers."""
    P0 = d.positions
    valid = d.valid().copy()
    if markers is not None:
        keep = np.zeros(d.n_markers, dtype=bool)
        keep[[d.index(m) for m in markers]] = True
        valid[:, ~keep] = False
    rows: list[SelftestRow] = []
    for g in gaps_s:
        n = max(1, int(round(g * d.rate_hz)))
        sites = _cut_sites(valid, n, params.context, n_gaps, rng)
        if not sites:
            continue
        P = P0.copy()
        for k, a in sites:
            P[a:a + n, k] = np.nan
        stats = distance_stats(P)
        errs: dict[str, list[np.ndarray | None]] = {m: [] for m in ALL_METHODS}
        for k, a in sites:
            truth = P0[a:a + n, k]
            for m in ALL_METHODS:
                est = fill_one(P, k, a, a + n, m, stats, params, d.rate_hz)
                errs[m].append(None if est is None else np.sum((est - truth) ** 2, axis=1))
            if progress is not None:
                progress()
        common = [i for i in range(len(sites)) if all(errs[m][i] is not None for m in METHODS)]
        for m in ALL_METHODS:
            own = [e for e in errs[m] if e is not None]
            com = [errs[m][i] for i in common]
            rmse = float(np.sqrt(np.mean(np.concatenate(com)))) if com else float("nan")
            rmse_own = float(np.sqrt(np.mean(np.concatenate(own)))) if own else float("nan")
            pair = [i for i in range(len(sites)) if errs[m][i] is not None and errs["spline"][i] is not None]
            rp = float(np.sqrt(np.mean(np.concatenate([errs[m][i] for i in pair])))) if pair else float("nan")
            sp = float(np.sqrt(np.mean(np.concatenate([errs["spline"][i] for i in pair])))) if pair else float("nan")
            rows.append(SelftestRow(g, n, m, len(sites), len(common), len(own) / len(sites), rmse, rmse_own, rp, sp))
    return rows
