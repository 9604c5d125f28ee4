"""The gap-fill methods' registry: one signature, looked up by name.

Every method is ``f(P, k, a, b, ctx, params) -> Candidate | None``: P (T, K, 3) mm (NaN = missing; only
finite samples are sources), marker ``k``, gap frames [a, b), ``ctx`` the gap's shared
:class:`~postproc.gapfill.context._Context` (validation window, ranked donors, practice gaps; None where
the gap has no measured edge: donor methods then decline), :class:`~postproc.gapfill.params.FillParams`.
Modules register their methods with :func:`register` when :mod:`postproc.gapfill` is imported.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from postproc.gapfill.context import _Context
from postproc.gapfill.params import FillParams, GapFill


@dataclass(frozen=True)
class Candidate:
    """A method's fill of one gap and what the policy checks it on.

    fill : the :class:`GapFill`.
    local : (W, 3) mm over ``ctx.win`` or None — what the fill bridges linearly (donor group: the marker in the
        group's frame; pca: measured − reconstruction), scored on the policy's practice gaps; None for the spline.
    extrapolation : pca: the gap's largest score leverage over the largest among the training frames
        (> 1: poses beyond those fitted); NaN for the other methods.
    """

    fill: GapFill
    local: np.ndarray | None = None
    extrapolation: float = float("nan")


FillMethod = Callable[[np.ndarray, int, int, int, "_Context | None", FillParams], "Candidate | None"]

#: name -> method, filled by :func:`register`
FILL_METHODS: dict[str, FillMethod] = {}


def register(name: str) -> Callable[[FillMethod], FillMethod]:
    """Decorator: add a method to :data:`FILL_METHODS` under ``name`` (a name is registered once)."""

    def deco(f: FillMethod) -> FillMethod:
        if name in FILL_METHODS:
            raise ValueError(f"gap-fill method {name!r} registered twice")
        FILL_METHODS[name] = f
        return f

    return deco


def get_method(name: str) -> FillMethod:
    """The registered method ``name``; ValueError naming the known ones otherwise."""
    try:
        return FILL_METHODS[name]
    except KeyError:
        raise ValueError(f"unknown fill method {name!r} (known: {', '.join(sorted(FILL_METHODS))}, auto)") from None
