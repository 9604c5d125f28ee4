"""The gap-fill policy's parameters and the record of one filled gap."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FillParams:
    """Gap-filling policy (seconds are converted to frames with the MOCAP rate)."""

    spline_max_s: float = 0.1
    max_gap_s: float = 1.0
    #: measured samples each side the spline passes through
    context: int = 8
    #: validation window each side of a gap (donor rigidity, pseudo-gaps): this or twice the gap, whichever is longer
    window_s: float = 1.0
    #: frames beyond each gap edge on which a donor group's cross-gap prediction is scored
    cross_window_s: float = 0.1
    #: spans (donor score) / pseudo-gaps (policy check) needed; the policy's pseudo-gaps are halved until there are
    min_sites: int = 5
    #: frames scored inside each pseudo-gap (evenly spaced)
    n_offsets: int = 5
    #: pseudo-gaps on which the policy compares the chosen donor fill with the spline
    n_check: int = 8
    #: most locally rigid donors among which groups are tried (groups of 2-4: C(n,2)+C(n,3)+C(n,4))
    n_candidates: int = 6
    #: a donor's distance to the marker must keep this local spread (mm, soft-tissue scale); a group needs
    #: two such donors (pattern: one), further members only fix the rotation about their axis
    donor_max_spread_mm: float = 8.0
    #: marker noise floor in the donor weights 1 / (spread^2 + noise^2)
    noise_mm: float = 1.0
    #: a group whose donors span less than this (2nd singular value, mm) is collinear: rotation undetermined
    min_extent_mm: float = 5.0
    #: add the donor group's own departure from rigid motion during the gap to its score
    gap_rigidity: bool = True
    #: without room for a local check, spline rather than a donor fill up to this gap
    spline_medium_s: float = 0.3
    #: offer the PCA fill to the policy as a candidate. Off: on the three real files it made the policy worse
    #: at some lengths (catastrophic picks the practice gaps did not foresee); with the leverage guard that
    #: stops those it is hardly ever picked (docs/postproc.md, Measured)
    pca_in_policy: bool = False
    #: PCA fill: leading components kept, the fewest explaining this share of the window's (weighted) variance
    pca_var: float = 0.9999
    #: PCA fill: markers join the reconstruction (most present first) while the window's complete frames stay at
    #: least this share of the marker's measured frames there
    pca_min_present: float = 0.5
    #: PCA fill: marker weights exp(-d / (this * median d)), d = distance to the gapped marker (inf: equal weights)
    pca_weight_scale: float = 1.0
    #: PCA fill: complete frames of the window needed
    pca_min_frames: int = 30


@dataclass(frozen=True)
class GapFill:
    """One filled gap.

    est : (n, 3) float mm, the estimate on the gap's n frames.
    method : 'spline' | 'rigid' | 'pattern' | 'pca'.
    donors : marker indices used (rigid / pattern, most weight first; pca: the observed markers of the reconstruction).
    n_rigid : donors within ``donor_max_spread_mm`` of rigid; the rest (lower weight) fix the rotation.
    cv_mm : RMS error predicting the marker across the gap on the validation frames (NaN for spline).
    """

    est: np.ndarray
    method: str
    donors: tuple[int, ...] = ()
    n_rigid: int = 0
    cv_mm: float = float("nan")

    @property
    def kind(self) -> str:
        """'spline', 'pattern', 'pca', or 'rigid' + donor count ('rigid3+', 'rigid2+1', 'rigid2' ...)."""
        if self.method != "rigid":
            return self.method
        return rigid_kind(self.n_rigid, len(self.donors))


def rigid_kind(n_rigid: int, n_donors: int) -> str:
    """'rigid3+' (three or more firm donors), 'rigid2+1' (two firm + one looser), 'rigid2' (a firm pair) ..."""
    if n_rigid >= 3:
        return "rigid3+"
    extra = n_donors - n_rigid
    return f"rigid{n_rigid}" + (f"+{extra}" if extra else "")
