"""Long gaps on long trials: PCA reconstruction over the whole trial (issue 15 item 4).

Cleaning fills gaps up to ``FillParams.max_gap_s`` (1 s) from a window around each gap; longer gaps stay
missing. On a long trial — a minute of walking or running — the same poses recur many times, so the
low-rank model of the marker intercorrelations fitted over the **whole trial** (Federolf 2013;
Gløersen & Federolf 2016; ``postproc.gapfill._pca_fill``) can reconstruct a marker through a gap of several
seconds. It is used only where it is checked:

* the trial lasts at least ``min_trial_s`` and the gap is longer than the cleaning's limit (a gap may run to
  the end of the recording: the reconstruction needs the other markers, not the marker's own edges; with
  one measured edge the offset to it is carried through the gap);
* the donors are the other markers' cleaned samples (measured or filled: a flicker of a donor, spline-filled,
  must not end the donor's use over a minute-long gap), the model is fitted on the marker's measured frames;
* practice gaps of ``min(longest gap, practice_s)`` (halved to 0.1 s until there is room) cut into the
  marker's own measured samples (``n_check``, the model refitted without them: out of sample), once per
  marker, are reconstructed to ``max_check_mm`` RMS or better — else its gaps stay missing (reason in the
  report);
* the gap's poses lie within those the model was fitted on (largest score leverage in the gap ≤ the largest
  over the fitted frames: the gap-fill policy's guard) — the practice gaps cannot see an extrapolation
  (S2 M16 20 s, LELBM: leverage ratio 762, 13 mm RMS against the truth, practice gaps fine).

Filled samples get ``Status.PCA``; joints interpolated across them are flagged "spans a filled gap" (1),
never "measured". ``kinlab postproc --no-long-fill`` turns it off.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class LongFillParams:
    min_trial_s: float = 20.0
    n_check: int = 2
    practice_s: float = 1.0
    max_check_mm: float = 10.0


MIN_REFS = 1  #: measured edges of the gap needed (1: a gap may run to the end of the recording)


def _fill_one(P: np.ndarray, k: int, a: int, b: int, rate_hz: float, fp):
    """PCA fill of gap [a, b) of marker k with the whole trial as the window: (est (n, 3), ext) or None."""
    from postproc.gapfill.context import _context
    from postproc.gapfill.pca import _pca_fill

    T = P.shape[0]
    params = dataclasses.replace(fp, window_s=T / rate_hz + 1.0)
    ctx = _context(P, k, a, b, None, rate_hz, params)
    if ctx is None or len(ctx.refs) < MIN_REFS:
        return None
    r = _pca_fill(P, k, a, b, ctx, params)
    if r is None:
        return None
    g, _res, ext = r
    return g.est, ext


def fill_long_gaps(
    cr,
    markers: tuple[str, ...],
    params: LongFillParams = LongFillParams(),
    fill_params=None,
    rng: np.random.Generator | None = None,
):
    """``cr`` (postproc.clean.CleanResult) with the long gaps of ``markers`` filled where checked (module
    docstring); returns (new CleanResult, report {"gaps", "filled", "declined": {reason: n}, "frames_filled"})."""
    from postproc.gapfill import FillParams
    from postproc.runs import runs
    from postproc.status import Status

    fp = fill_params or FillParams()
    rng = rng or np.random.default_rng(0)
    d = cr.data
    T = d.n_frames
    rate = d.rate_hz
    rep: dict[str, Any] = {"gaps": 0, "filled": 0, "frames_filled": 0, "declined": {}}
    if T / rate < params.min_trial_s:
        rep["skipped"] = f"trial shorter than {params.min_trial_s:g} s"
        return cr, rep
    P = np.array(d.positions, dtype=np.float64)
    st = np.array(cr.status, copy=True)
    have = (st != Status.MISSING) & (st != Status.REJECTED)
    Psrc = np.where(have[..., None], P, np.nan)  # donors: cleaned samples (measured or filled)
    lo = int(round(fp.max_gap_s * rate))
    n_pr = max(2, int(round(params.practice_s * rate)))

    def decline(why: str, n: int = 1) -> None:
        rep["declined"][why] = rep["declined"].get(why, 0) + n

    for m in markers:
        if m not in d.labels:
            continue
        k = d.labels.index(m)
        meas = np.isin(st[:, k], [Status.MEASURED, Status.SWAPPED])
        gaps = [(a, b) for a, b in runs(~have[:, k]) if b - a > lo]
        if not gaps:
            continue
        rep["gaps"] += len(gaps)
        Pk = Psrc.copy()
        Pk[~meas, k] = np.nan  # the marker itself: its measured samples only
        # practice gaps, once per marker (the reconstruction is per frame from the donors, so its error hardly
        # grows with the gap's length; only the offset carried from the edges does): min(longest gap,
        # practice_s), halved down to 0.1 s until the marker's measured samples have room for one
        L = min(max(b - a for a, b in gaps), n_pr)
        ok_start = np.zeros(0, int)
        while L >= max(2, int(0.1 * rate)):
            ok_start = np.nonzero(np.convolve(meas.astype(int), np.ones(L + 2, int), "valid") == L + 2)[0]
            if ok_start.size:
                break
            L //= 2
        if ok_start.size == 0:
            decline("no room for a practice gap", len(gaps))
            continue
        errs = []
        for s0 in rng.choice(ok_start, size=min(params.n_check, ok_start.size), replace=False):
            a2, b2 = int(s0) + 1, int(s0) + 1 + L
            Q = Pk.copy()
            truth = Q[a2:b2, k].copy()
            Q[a2:b2, k] = np.nan
            rr = _fill_one(Q, k, a2, b2, rate, fp)
            if rr is not None:
                errs.append(float(np.sqrt(np.mean(np.sum((rr[0] - truth) ** 2, axis=1)))))
        if not errs or max(errs) > params.max_check_mm:
            decline(f"practice gaps reconstructed worse than {params.max_check_mm:g} mm", len(gaps))
            continue
        for a, b in gaps:
            r = _fill_one(Pk, k, a, b, rate, fp)
            if r is None:
                decline("no model (too few complete frames or donors)")
                continue
            if not r[1] <= 1.0:  # the gap's poses beyond those fitted: extrapolation (the gap-fill policy's guard)
                decline("poses beyond the fitted ones")
                continue
            P[a:b, k] = r[0]
            st[a:b, k] = Status.PCA
            rep["filled"] += 1
            rep["frames_filled"] += b - a
        rep.setdefault("practice_rms_mm", {})[m] = {"rms_mm": round(max(errs), 2), "gap_s": L / rate}
    if rep["filled"] == 0:
        return cr, rep
    new = dataclasses.replace(cr, data=dataclasses.replace(d, positions=P), status=st)
    return new, rep
