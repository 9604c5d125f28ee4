"""Initial poses: from ground truth (the thesis' initialisation, §4.3.3) or automatically from
the detections of one frame (§7.2 future work, no ground truth used).
"""

from __future__ import annotations

import numpy as np

from tracker import ik
from tracker import skeleton as sk
from tracker.detect import Detections, backproject

#: DOFs the filter tracks (Table 6.1); the others stay at 0 in every fit.
TRACKED = np.zeros(sk.D, bool)
TRACKED[[i for i in range(sk.D) if sk.DOF_NAMES[i] not in ("back_x", "back_y", "head_y")]] = True


def from_truth(gt: np.ndarray, dims: sk.BodyDims) -> np.ndarray | None:
    """Least-squares state (28,) fitting the ground-truth joints gt (14, 3) m that are known.

    Needs the torso (head, both shoulders, both hips); limbs without ground truth stay near
    the default pose (the fit's prior). None when the torso is not known.
    """
    ok = np.all(np.isfinite(gt), axis=1)
    if not ok[[0, 2, 3, 8, 9]].all():
        return None
    hips = gt[[8, 9]]
    c = np.nanmean(hips, axis=0) if np.all(np.isfinite(hips)) else np.nanmean(gt[ok], axis=0)
    x0 = sk.rest_state(tz=float(c[2]), ty=float(c[1]), tx=float(c[0]))
    return ik.fit_state(gt, sk.EVAL_INDEX, x0, dims, active=TRACKED, prior=0.01)


def _pelvis_surface(mask: np.ndarray, depth: np.ndarray, K: np.ndarray, dist: np.ndarray | None) -> np.ndarray | None:
    """The body surface (3,) m at the hip row of an upright silhouette (0.45–0.5 of the way from
    its top to its bottom), the central quarter of its width; None when too little is there."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    top, bottom = rows[0], rows[-1]
    r0 = int(top + 0.45 * (bottom - top))
    r1 = int(top + 0.50 * (bottom - top)) + 1
    vv, uu = np.nonzero(mask[r0:r1])
    if vv.size < 10:
        return None
    vv = vv + r0
    uc = np.median(uu)
    band = np.abs(uu - uc) < 0.25 * (np.percentile(uu, 95) - np.percentile(uu, 5) + 1)
    z = depth[vv[band], uu[band]].astype(float) / 1000.0
    return np.median(backproject(uu[band].astype(float), vv[band].astype(float), z, K, dist), axis=0)


def from_depth_only(
    mask: np.ndarray,
    depth: np.ndarray,
    dims: sk.BodyDims,
    K: np.ndarray,
    dist: np.ndarray | None = None,
    obs=None,
    iters: int = 15,
) -> np.ndarray | None:
    """State (28,) without detections: the default upright pose (arms slightly out) with its pelvis
    behind the silhouette's hip row, then — when ``obs`` (a :class:`tracker.cues.Observation`
    with its cloud) is given — refined against the depth (:mod:`tracker.refine`)."""
    p = _pelvis_surface(mask, depth, K, dist)
    if p is None:
        return None
    p = p.copy()
    p[2] += dims.suppression[sk.PT["P"]]
    x0 = sk.rest_state(tz=float(p[2]), ty=float(p[1]), tx=float(p[0]), arms_out=0.25)
    if obs is None:
        return x0
    from tracker.refine import refine

    return refine(x0, dims, obs, sk.bone_samples(dims, tuple(range(sk.NB))), iters=iters)


def auto(det: Detections, dims: sk.BodyDims, K: np.ndarray, dist: np.ndarray | None, obs) -> np.ndarray | None:
    """Automatic initialisation (no ground truth): the better-fitting (:func:`tracker.refine.fit_cost`)
    of the detection-based pose (:func:`from_detections`, refined) and the depth-only one
    (:func:`from_depth_only`)."""
    from tracker.refine import fit_cost, refine

    samples = sk.bone_samples(dims, tuple(range(sk.NB)))
    cands = []
    xd = from_detections(det, dims, K, dist)
    if xd is not None:
        cands.append(refine(xd, dims, obs, samples, iters=15))
    xo = from_depth_only(det.mask, det.depth, dims, K, dist, obs)
    if xo is not None:
        cands.append(xo)
    if not cands:
        return None
    return min(cands, key=lambda x: fit_cost(x, dims, obs, samples))


def from_detections(
    det: Detections, dims: sk.BodyDims, K: np.ndarray, dist: np.ndarray | None = None
) -> np.ndarray | None:
    """State (28,) from one frame's detections: needs the head and ≥ 3 of the hands and feet.

    The pelvis target is the body surface at the hip row (0.47 of the way from the top of the
    silhouette to its bottom, the pelvis' place in an upright adult), pushed back by the
    pelvis' depth suppression; endpoints are pushed back by theirs. None when too little is seen.
    """
    found = np.all(np.isfinite(det.endpoints), axis=1)
    if not found[0] or found[1:].sum() < 3:
        return None
    p = _pelvis_surface(det.mask, det.depth, K, dist)
    if p is None:
        return None
    p = p.copy()
    p[2] += dims.suppression[sk.PT["P"]]
    targets = [p]
    points = [sk.PT["P"]]
    for k in np.flatnonzero(found):
        q = det.endpoints[k].copy()
        q[2] += dims.suppression[sk.ENDPOINT_INDEX[k]]
        targets.append(q)
        points.append(sk.ENDPOINT_INDEX[k])
    x0 = sk.rest_state(tz=float(p[2]), ty=float(p[1]), tx=float(p[0]))
    return ik.fit_state(np.array(targets), np.array(points), x0, dims, active=TRACKED, prior=0.15)
