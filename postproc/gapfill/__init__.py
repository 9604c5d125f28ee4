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

Layout (one module per method, registered by name in :mod:`~postproc.gapfill.registry`, all with the
signature ``f(P, k, a, b, ctx, params) -> Candidate | None``): ``spline``, ``rigid`` / ``rigid2+1`` /
``rigid2`` (rigid.py; the donor search in donor.py, the group motions in rigidfit.py, the scores in
score.py), ``pattern``, ``pca``; the policy in policy.py; the shared gap context in context.py;
:class:`FillParams` and :class:`GapFill` in params.py.
"""

from __future__ import annotations

# the methods register themselves on import (spline, rigid*, pattern, pca)
from postproc.gapfill.params import FillParams, GapFill, rigid_kind
from postproc.gapfill.pattern import fill_pattern
from postproc.gapfill.pca import fill_pca, pca_basis, pca_reconstruct
from postproc.gapfill.policy import METHODS, fill_all, fill_gaps, fill_one, fill_policy
from postproc.gapfill.registry import FILL_METHODS, Candidate, get_method, register
from postproc.gapfill.rigid import fill_rigid
from postproc.gapfill.spline import fill_spline

__all__ = [
    "FILL_METHODS",
    "METHODS",
    "Candidate",
    "FillParams",
    "GapFill",
    "fill_all",
    "fill_gaps",
    "fill_one",
    "fill_pattern",
    "fill_pca",
    "fill_policy",
    "fill_rigid",
    "fill_spline",
    "get_method",
    "pca_basis",
    "pca_reconstruct",
    "register",
    "rigid_kind",
]
