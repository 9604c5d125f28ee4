"""Re-check hypotheses placed where the depth puts the body (beyond the thesis).

The re-check (:meth:`tracker.pf.ParticleFilter.recheck`) compares the estimate with other
poses — limbs swapped, the first frame's pose, the limbs on an upright trunk, the default
standing pose — all at the *estimate's* root position. When the whole body moves faster than
the filter's root dynamics (σ = 2 cm per frame) follow, e.g. a person rising from a chair
(≈ 4 cm per frame), the estimate lags below the body and explains the legs' depth with
bent legs; hypotheses at that lagging root are as low as the estimate and lose the comparison,
so the filter does not recover (UTD-MHAD S1 A24, sit-to-stand, seed 0: the estimate's pelvis
20–26 cm below the reference at frames 22–30, its joints 18–29 cm off to the end, while the default pose placed at the right
height fits the depth better, fit cost 0.0014–0.0024 against the estimate's 0.0038–0.0045 at
frames 26–40).

:func:`hypotheses` gives the same poses with their root moved to where the depth alone puts an
upright body's pelvis (the silhouette's hip row, :func:`tracker.initpose._pelvis_surface`, the
place the automatic initialisation uses, §7.2 future work), when that place is farther than
``min_shift`` from the estimate's root. They are proposals only: the re-check refines each and
keeps the estimate unless one explains the depth clearly better, so for a body that is not
upright (seated, squatting, bent over: the hip row is elsewhere) they lose the comparison unless
the estimate fits worse still (docs/tracker.md, the real-data section, for what they change).
"""

from __future__ import annotations

import numpy as np

from tracker import initpose
from tracker import skeleton as sk


def pelvis_target(
    mask: np.ndarray, depth: np.ndarray, dims: sk.BodyDims, K: np.ndarray, dist: np.ndarray | None
) -> np.ndarray | None:
    """(3,) m: the pelvis of an upright body with silhouette ``mask`` (H, W) bool and depth
    ``depth`` (H, W) mm (a frame's :class:`tracker.detect.Detections`), pushed back from the
    surface by the pelvis' depth suppression; None when the silhouette gives no hip row."""
    p = initpose._pelvis_surface(mask, depth, K, dist)
    if p is None or not np.all(np.isfinite(p)):
        return None
    p = p.copy()
    p[2] += dims.suppression[sk.PT["P"]]
    return p


def hypotheses(
    x: np.ndarray,
    x_first: np.ndarray | None,
    mask: np.ndarray,
    depth: np.ndarray,
    dims: sk.BodyDims,
    K: np.ndarray,
    dist: np.ndarray | None,
    min_shift: float = 0.08,
) -> list[np.ndarray]:
    """States (28,) for the re-check: the estimate ``x``, its limbs on an upright trunk, the first
    frame's pose ``x_first`` and the default standing pose, each with its root at
    :func:`pelvis_target`; [] when that lies within ``min_shift`` m of the estimate's root (the
    re-check's own hypotheses are already there) or cannot be found."""
    if not np.all(np.isfinite(x)):
        return []
    p = pelvis_target(mask, depth, dims, K, dist)
    if p is None or float(np.linalg.norm(p - x[:3])) < min_shift:
        return []
    out = []
    h = x.copy()
    h[:3] = p
    out.append(h)
    up = h.copy()
    up[3:12] = 0.0
    out.append(up)
    if x_first is not None and np.all(np.isfinite(x_first)):
        f = x_first.copy()
        f[:3] = p
        out.append(f)
    out.append(sk.rest_state(tz=float(p[2]), ty=float(p[1]), tx=float(p[0])))
    return out
