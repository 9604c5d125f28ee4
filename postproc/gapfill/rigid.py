"""Rigid-body fills (methods ``rigid``: the best group of 2–4 donors; ``rigid2+1``: two firm donors and a looser
third fixing the roll; ``rigid2``: a firm pair, no twist)."""

from __future__ import annotations

import numpy as np

from postproc.gapfill.context import _Context, _context
from postproc.gapfill.donor import _donor_fill
from postproc.gapfill.params import FillParams, GapFill
from postproc.gapfill.registry import Candidate, register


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


def _rigid(sizes: tuple[int, ...], kind: str | None):
    def method(P: np.ndarray, k: int, a: int, b: int, ctx: _Context | None, params: FillParams) -> Candidate | None:
        if ctx is None or len(ctx.cand) < 2:
            return None
        r = _donor_fill(P, k, a, b, ctx, sizes, params, "rigid", kind)
        return None if r is None else Candidate(r[0], r[1])

    return method


register("rigid")(_rigid((2, 3, 4), None))
register("rigid2+1")(_rigid((3,), "rigid2+1"))
register("rigid2")(_rigid((2,), "rigid2"))
