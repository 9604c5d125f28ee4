"""Gap-fill self-test on a user's own data: cut synthetic gaps into measured samples, fill them, score.

For each gap length, ``n_gaps`` gaps are cut at random (marker, start) places where the
marker was measured for the gap plus ``context`` frames on each side; all gaps of one
length are cut into one copy at once (so donors are sometimes missing too, as in real
data), and every method fills every gap from that copy (donors are chosen from the copy's
measured samples only, never from the cut-out truth).

Per gap (:class:`GapResult`): the RMSE of each method that accepted it, and which fill it was
(rigid with how many donors, what the cleaning policy chose). Per gap length and method
(:class:`SelftestRow`): how many gaps the method accepted, and the RMSE over the **common** set —
the gaps *every* method accepted, the same gaps for all — plus its RMSE over all the gaps it
accepted. ``auto`` is the cleaning policy (what ``kinlab mocap clean`` does).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from postproc.errors import PostprocError
from postproc.gapfill import FillParams, fill_all
from postproc.markers import MarkerData

DEFAULT_GAPS_S = (0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)
METHODS = ("spline", "rigid", "pattern", "pca", "auto")  # auto = the cleaning policy


@dataclass(frozen=True)
class GapResult:
    """One cut gap: marker, frames [start, start + gap_frames), RMSE (mm) per method (NaN = declined),
    and the fill each method used (``GapFill.kind``: 'rigid3+', 'rigid2+1', 'pattern', ...; '' = declined)."""

    gap_s: float
    gap_frames: int
    marker: str
    start: int
    rmse_spline: float
    rmse_rigid: float
    rmse_pattern: float
    rmse_auto: float
    kind_rigid: str
    kind_auto: str
    rmse_pca: float = float("nan")

    def rmse(self, method: str) -> float:
        return float(getattr(self, f"rmse_{method}"))


@dataclass(frozen=True)
class SelftestRow:
    """One gap length, one method. RMSE pooled over samples (mm)."""

    gap_s: float
    gap_frames: int
    method: str
    n_gaps: int  # gaps cut
    n_accepted: int  # gaps this method filled
    n_common: int  # gaps every method filled (the comparison set, the same for all methods)
    rmse_mm: float  # over the common set
    spline_mm: float  # the spline's RMSE over the same common set
    gain_pct: float  # 100 * (1 - rmse / spline) on the common set
    rmse_own_mm: float  # over every gap this method filled
    kinds: str = ""  # which fills it used, e.g. "rigid3+ 31 rigid2+1 6"

    @property
    def coverage(self) -> float:
        """Accepted share of the cut gaps."""
        return self.n_accepted / self.n_gaps if self.n_gaps else float("nan")


def _cut_sites(valid: np.ndarray, n: int, ctx: int, n_gaps: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    T, K = valid.shape
    ok: list[tuple[int, int]] = []
    taken = np.zeros_like(valid)
    for _ in range(n_gaps * 50):
        if len(ok) >= n_gaps:
            break
        k = int(rng.integers(K))
        if T - n - 2 * ctx <= 0:
            break
        a = int(rng.integers(ctx, T - n - ctx))
        if valid[a - ctx : a + n + ctx, k].all() and not taken[a - ctx : a + n + ctx, k].any():
            ok.append((k, a))
            taken[a - ctx : a + n + ctx, k] = True
    return ok


def _pooled(x: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x else float("nan")


def summarize(gaps: list[GapResult]) -> list[SelftestRow]:
    """Per gap length and method rows from per-gap results (of one or several runs)."""
    rows: list[SelftestRow] = []
    for g in sorted({r.gap_s for r in gaps}):
        rs = [r for r in gaps if r.gap_s == g]
        common = [r for r in rs if all(np.isfinite(r.rmse(m)) for m in METHODS)]
        sp = _pooled([r.rmse("spline") for r in common])
        for m in METHODS:
            own = [r.rmse(m) for r in rs if np.isfinite(r.rmse(m))]
            rm = _pooled([r.rmse(m) for r in common])
            if m == "rigid":
                kinds = Counter(r.kind_rigid for r in rs if r.kind_rigid)
            elif m == "auto":
                kinds = Counter(r.kind_auto for r in rs if r.kind_auto)
            else:
                kinds = Counter()
            ks = " ".join(f"{k} {v}" for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]))
            gain = 100.0 * (1.0 - rm / sp) if common and sp > 0 else float("nan")
            rows.append(
                SelftestRow(g, rs[0].gap_frames, m, len(rs), len(own), len(common), rm, sp, gain, _pooled(own), ks)
            )
    return rows


def selftest_gaps(
    d: MarkerData,
    rng: np.random.Generator,
    gaps_s: tuple[float, ...] = DEFAULT_GAPS_S,
    n_gaps: int = 40,
    params: FillParams = FillParams(),
    markers: list[str] | None = None,
    progress=None,
) -> list[GapResult]:
    """Cut, fill and score every gap; see the module docstring. ``markers`` restricts the cut markers."""
    if n_gaps < 1:
        raise PostprocError(f"{d.source}: --gaps {n_gaps}: the number of gaps cut per length must be at least 1")
    if not gaps_s or min(gaps_s) <= 0:
        raise PostprocError(f"{d.source}: gap lengths {gaps_s} s: give positive lengths in seconds")
    P0 = d.positions
    valid = d.valid().copy()
    if markers is not None:
        keep = np.zeros(d.n_markers, dtype=bool)
        keep[[d.index(m) for m in markers]] = True
        valid[:, ~keep] = False
    out: list[GapResult] = []
    for g in gaps_s:
        n = max(1, int(round(g * d.rate_hz)))
        sites = _cut_sites(valid, n, params.context, n_gaps, rng)
        P = P0.copy()
        for k, a in sites:
            P[a : a + n, k] = np.nan
        for k, a in sites:
            truth = P0[a : a + n, k]
            rm, kinds = {}, {}
            fills = fill_all(P, k, a, a + n, d.rate_hz, params)
            for m in METHODS:
                f = fills[m]
                rm[m] = float("nan") if f is None else float(np.sqrt(np.mean(np.sum((f.est - truth) ** 2, axis=1))))
                kinds[m] = "" if f is None else f.kind
            out.append(
                GapResult(
                    g,
                    n,
                    d.labels[k],
                    a,
                    rm["spline"],
                    rm["rigid"],
                    rm["pattern"],
                    rm["auto"],
                    kinds["rigid"],
                    kinds["auto"],
                    rm["pca"],
                )
            )
            if progress is not None:
                progress()
    return out


def selftest(
    d: MarkerData,
    rng: np.random.Generator,
    gaps_s: tuple[float, ...] = DEFAULT_GAPS_S,
    n_gaps: int = 40,
    params: FillParams = FillParams(),
    markers: list[str] | None = None,
    progress=None,
) -> list[SelftestRow]:
    """:func:`selftest_gaps` summarised per gap length and method (:func:`summarize`)."""
    return summarize(selftest_gaps(d, rng, gaps_s, n_gaps, params, markers, progress))


def format_table(rows: list[SelftestRow], title: str = "") -> str:
    """The per-method table (plain text) that ``kinlab mocap selftest`` and ``bench/gapfill.py`` print.

    One line per gap length: gaps cut, common gaps, then per method the RMSE (mm) on the common
    gaps and the accepted share, the gain of rigid / pattern / auto over the spline on the common
    gaps, and which rigid fills and which policy choices were made.
    """
    by: dict[float, dict[str, SelftestRow]] = {}
    for r in rows:
        by.setdefault(r.gap_s, {})[r.method] = r
    lines = [title] if title else []
    hdr = (
        f"{'gap s':>5} {'fr':>3} {'cut':>4} {'comm':>4} | "
        + " ".join(f"{m:>14}" for m in METHODS)
        + " | gain% vs spline r/p/pca/a | rigid fills; auto chose"
    )
    lines += [hdr, f"{'':>5} {'':>3} {'':>4} {'':>4} | " + " ".join(f"{'RMSE  accept':>14}" for _ in METHODS) + " |"]
    for g in sorted(by):
        m = by[g]
        s = m["spline"]
        cells = " ".join(f"{m[x].rmse_mm:7.2f} {100 * m[x].coverage:5.0f}%" for x in METHODS)
        gains = "/".join(f"{m[x].gain_pct:.0f}" for x in ("rigid", "pattern", "pca", "auto"))
        lines.append(
            f"{g:5.2f} {s.gap_frames:3d} {s.n_gaps:4d} {s.n_common:4d} | {cells} | {gains:>25} | "
            f"{m['rigid'].kinds}; {m['auto'].kinds}"
        )
    return "\n".join(lines)
