"""Per-sample provenance codes of a cleaned marker trajectory (uint8, (T, K) arrays)."""

from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
    """What kinlab did to one sample of one marker."""

    MISSING = 0  #: never measured and not filled (NaN)
    MEASURED = 1  #: measured, kept as is
    SPLINE = 2  #: filled: cubic spline
    RIGID = 3  #: filled: rigid-body fill from markers on the same segment
    PATTERN = 4  #: filled: pattern fill from one donor marker
    REJECTED = 5  #: measured but rejected (phantom, spike, distance violation) and left NaN
    SWAPPED = 6  #: measured, relabelled (label-swap repair)
    PCA = 7  #: filled: low-rank (PCA) reconstruction from the other markers (opt-in in the policy)


MEASURED_LIKE = (Status.MEASURED, Status.SWAPPED)
FILLED = (Status.SPLINE, Status.RIGID, Status.PATTERN, Status.PCA)
NAMES = {s.value: s.name.lower() for s in Status}
