"""Pattern fill (method ``pattern``): the marker follows one firm donor."""

from __future__ import annotations

import numpy as np

from postproc.gapfill.context import _Context, _context
from postproc.gapfill.donor import _donor_fill
from postproc.gapfill.params import FillParams, GapFill
from postproc.gapfill.registry import Candidate, register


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


@register("pattern")
def pattern_method(P: np.ndarray, k: int, a: int, b: int, ctx: _Context | None, params: FillParams) -> Candidate | None:
    """Registry entry: the best single firm donor in the gap's window (``ctx``)."""
    if ctx is None or not ctx.cand:
        return None
    r = _donor_fill(P, k, a, b, ctx, (1,), params, "pattern")
    return None if r is None else Candidate(r[0], r[1])
