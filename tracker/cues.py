"""Particle weighting cues (thesis §6.3, §4.3.4): explicit distance, depth, implicit distance.

Each cue returns a distance per particle (N,); :func:`rescale` maps a cue's distances over
the particle set linearly onto [0, 1] (§4.3.4 "we rescale all the distances into unit scale
ranging from 0 to 1 linearly"), and :func:`log_weight` combines them as
``log w = −ln(A) · Σ_c α_c d_c`` — the log of ``Π_c (A^(−d_c))^(α_c)`` (Eq. 4.15, Eq. 4.18).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tracker import skeleton as sk


@dataclass(frozen=True)
class Observation:
    """What the cues compare particles with, for one frame.

    depth : (H, W) float32 metres of the body foreground, 0 off the body.
    m1 : (Hg, Wg) float32 grid m1 map (−1 off the body), ``step`` pixels apart.
    endpoints : (5, 3) identified endpoint positions (ENDPOINTS order), NaN where not found.
    K : (3, 3) intrinsics; dist : (5,) plumb-bob distortion of the (colour-registered) image.
    """

    depth: np.ndarray = field(repr=False)
    m1: np.ndarray = field(repr=False)
    step: int
    endpoints: np.ndarray
    K: np.ndarray
    dist: np.ndarray | None = None
    cloud: np.ndarray | None = field(default=None, repr=False)  # (M, 3) foreground points, m (coverage cue)


def _pixels(pts: np.ndarray, obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integer pixels of points (N, S, 3) and an in-image mask."""
    from tracker.detect import project

    uv = project(pts, obs.K, obs.dist)
    H, W = obs.depth.shape
    # behind the camera (or overflowing far off the axis) the lens model gives NaN/inf: outside
    front = (pts[..., 2] > 0) & np.isfinite(uv).all(axis=-1)
    u = np.rint(np.clip(np.where(front, uv[..., 0], -1.0), -1.0, W)).astype(np.int64)
    v = np.rint(np.clip(np.where(front, uv[..., 1], -1.0), -1.0, H)).astype(np.int64)
    inside = (u >= 0) & (v >= 0) & (u < W) & (v < H) & front
    return np.clip(u, 0, W - 1), np.clip(v, 0, H - 1), inside


def _per_bone_mean(d: np.ndarray, bone: np.ndarray) -> np.ndarray:
    """Mean of the per-sample distances d (N, S) over each bone, then over the bones (Eq. 4.16 / n bones)."""
    ub, inv = np.unique(bone, return_inverse=True)
    counts = np.bincount(inv).astype(float)
    sums = np.zeros((d.shape[0], ub.size))
    for k in range(ub.size):  # a handful of bones per partition
        sums[:, k] = d[:, inv == k].sum(axis=1)
    return (sums / counts).mean(axis=1)


def depth_cue(
    pts: np.ndarray, samples: sk.BoneSamples, obs: Observation, cap: float = 0.3, behind: float | None = None
) -> np.ndarray:
    """Depth cue (§6.3, Eq. 4.16): points along the bones vs observed depth. (N,) metres.

    pts : (N, S, 3) sample points (joint-centre line). The surface a sample should see lies
    ``samples.suppression`` in front of it (per-joint depth suppression). A sample that
    falls off the body foreground gets the penalty ``cap`` (§4.3.4 penalty), and so does a
    depth difference beyond it. ``behind`` (beyond the thesis; None: ``cap``, the thesis'
    symmetric difference): a sample deeper than the surface in front of it is hidden by another
    part (the far arm or shoulder of a subject in profile), which the depth image cannot show,
    so it costs at most ``behind``; a sample in front of the surface is contradicted by the
    data and still costs its full difference.
    """
    u, v, inside = _pixels(pts, obs)
    D = obs.depth[v, u]
    on = inside & (D > 0)
    diff = D - (pts[..., 2] - samples.suppression[None, :])
    diff = np.where(diff < 0, np.minimum(-diff, cap if behind is None else behind), diff)
    d = np.where(on, np.minimum(diff, cap), cap)
    return _per_bone_mean(d, samples.bone)


def implicit_cue(pts: np.ndarray, samples: sk.BoneSamples, low: np.ndarray, obs: Observation) -> np.ndarray:
    """Implicit distance cue (§6.3): the torso prefers low m1, the limbs high. (N,) in [0, 1].

    low : (S,) bool, True for samples on torso bones. Off the body a sample scores 1.
    """
    u, v, inside = _pixels(pts, obs)
    gi = np.minimum(np.rint(v / obs.step).astype(np.int64), obs.m1.shape[0] - 1)
    gj = np.minimum(np.rint(u / obs.step).astype(np.int64), obs.m1.shape[1] - 1)
    m = obs.m1[gi, gj]
    on = inside & (m >= 0)
    d = np.where(low[None, :], m, 1.0 - m)
    d = np.where(on, d, 1.0)
    return _per_bone_mean(d, samples.bone)


def explicit_cue(
    P: np.ndarray,
    which: tuple[int, ...],
    obs: Observation,
    suppression: np.ndarray,
    alt: dict[int, int] | None = None,
    alt_m1_max: float = 0.85,
) -> np.ndarray | None:
    """Explicit distance cue (§6.3): Σ ‖predicted − detected‖ over the detected endpoints in ``which``.

    P : (N, 19, 3) model points. which : indices into ENDPOINTS. suppression : (19,) metres;
    the detector sees the surface, so the prediction is moved toward the camera by it.
    alt : optional {endpoint index: model point index} (beyond the thesis): that endpoint's
    detection may instead be this other model point — a hand detection may be the elbow,
    which the detector takes for a hand when it sticks out (hands on hips, §6.5.2). A
    particle may explain the detection so only where the detector could not have seen its
    own endpoint: where the particle's endpoint projects, m1 is below ``alt_m1_max`` (the
    Tier-1 endpoint threshold, §6.1.2 — e.g. a hand resting on the hip); its distance is
    then the smaller of the two.
    Returns (N,) metres, or None when none of ``which`` was detected (the cue is then absent).
    """
    rows = [k for k in which if np.all(np.isfinite(obs.endpoints[k]))]
    if not rows:
        return None
    idx = sk.ENDPOINT_INDEX[rows]
    pred = P[:, idx].copy()
    pred[..., 2] -= suppression[idx][None, :]
    d = np.linalg.norm(pred - obs.endpoints[rows][None], axis=2)
    if alt:
        for c, k in enumerate(rows):
            if k not in alt:
                continue
            j = alt[k]
            q = P[:, j].copy()
            q[:, 2] -= suppression[j]
            u, v, inside = _pixels(pred[:, c][:, None, :], obs)
            gi = np.minimum(np.rint(v[:, 0] / obs.step).astype(np.int64), obs.m1.shape[0] - 1)
            gj = np.minimum(np.rint(u[:, 0] / obs.step).astype(np.int64), obs.m1.shape[1] - 1)
            hidden = ~inside[:, 0] | (obs.m1[gi, gj] < alt_m1_max)
            da = np.linalg.norm(q - obs.endpoints[k][None], axis=1)
            d[:, c] = np.where(hidden, np.minimum(d[:, c], da), d[:, c])
    return d.sum(axis=1)


def bone_cues(
    pts: np.ndarray,
    samples: sk.BoneSamples,
    low: np.ndarray,
    obs: Observation,
    cap: float = 0.3,
    want_depth: bool = True,
    want_implicit: bool = True,
    behind: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`depth_cue` and :func:`implicit_cue` in one compiled pass (tracker.kernels). (N,), (N,)."""
    from tracker.kernels import bone_cues as _k

    _, slot = np.unique(samples.bone, return_inverse=True)
    dist = np.zeros(5) if obs.dist is None else np.asarray(obs.dist, float)[:5]
    return _k(
        np.ascontiguousarray(pts),
        np.ascontiguousarray(obs.K, float),
        np.ascontiguousarray(dist),
        obs.depth,
        obs.m1,
        int(obs.step),
        np.ascontiguousarray(samples.suppression, float),
        slot.astype(np.int64),
        int(slot.max()) + 1,
        np.ascontiguousarray(low, bool),
        float(cap),
        bool(want_depth),
        bool(want_implicit),
        float(cap if behind is None else behind),
    )


#: Capsule radius (m) of each bone in :data:`tracker.skeleton.BONES` order for the coverage
#: cue: the body's half-thickness around the bone line (torso wide, limbs thin). A fixed adult
#: approximation; the cue only asks that observed points lie inside some capsule.
BONE_RADIUS = {
    "P-RH": 0.10,
    "P-LH": 0.10,
    "P-N": 0.15,
    "N-H": 0.09,
    "N-RS": 0.08,
    "N-LS": 0.08,
    "RS-RE": 0.06,
    "RE-RW": 0.05,
    "RW-RHd": 0.06,
    "LS-LE": 0.06,
    "LE-LW": 0.05,
    "LW-LHd": 0.06,
    "RH-RK": 0.08,
    "RK-RA": 0.06,
    "RA-RFt": 0.06,
    "LH-LK": 0.08,
    "LK-LA": 0.06,
    "LA-LFt": 0.06,
}
_RADIUS = np.array([BONE_RADIUS[b] for b in sk.BONE_NAMES])
_PAR = np.array([sk.PT[b[1]] for b in sk.BONES], np.int64)
_CHI = np.array([sk.PT[b[2]] for b in sk.BONES], np.int64)


def cloud_points(depth_mm: np.ndarray, K: np.ndarray, dist: np.ndarray | None, n: int = 160) -> np.ndarray:
    """(M, 3) metres: about ``n`` foreground pixels of an (H, W) depth image (mm, 0 off the body)
    on a regular pixel grid, back-projected (the observed body for :func:`coverage_cue`)."""
    from tracker.detect import backproject

    count = int(np.count_nonzero(depth_mm))
    if count == 0:
        return np.zeros((0, 3))
    stride = max(1, int(np.sqrt(count / max(n, 1))))
    # the foreground pixels whose row and column are multiples of the stride, in row order
    sub = depth_mm[::stride, ::stride]
    vs, us = np.nonzero(sub)
    z = sub[vs, us].astype(float) / 1000.0
    v, u = vs * stride, us * stride
    return backproject(u.astype(float), v.astype(float), z, K, dist).reshape(-1, 3)


def bone_distance(P: np.ndarray, bones: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    """(M,) distance of each cloud point to its nearest capsule among ``bones`` of one pose P (19, 3)."""
    from tracker.kernels import capsule_residuals

    if bones.size == 0 or cloud.shape[0] == 0:
        return np.full(cloud.shape[0], np.inf)
    b = np.asarray(bones, np.int64)
    return capsule_residuals(
        np.ascontiguousarray(P, float)[None], _PAR[b], _CHI[b], _RADIUS[b], np.ascontiguousarray(cloud, float), np.inf
    )[0]


def bone_distance_slow(P: np.ndarray, bones: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    """NumPy reference of :func:`bone_distance` (test oracle): (M,)."""
    a, c = P[_PAR[bones]], P[_CHI[bones]]
    d = c - a
    w = cloud[:, None, :] - a[None]
    L2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
    t = np.clip(np.sum(w * d[None], axis=2) / L2[None], 0.0, 1.0)
    e = w - t[..., None] * d[None]
    return np.maximum(np.linalg.norm(e, axis=2) - _RADIUS[bones][None], 0.0).min(axis=1)


def coverage_cue(
    P: np.ndarray, bones: np.ndarray, obs: Observation, base: np.ndarray | None, cap: float = 0.15
) -> np.ndarray:
    """Coverage cue (beyond the thesis): the model must explain the observed body — the mean
    over the foreground points of their truncated distance to the nearest bone capsule.

    The thesis' depth and implicit cues look from the model to the data only, so a limb lying
    over the torso scores as well as one on the arm that is really there, and the filter drifts
    away from an extended arm (the failure on real depth, docs/tracker.md). This is the
    data-to-model half of a symmetric silhouette/ICP term (e.g. Ganapathi et al. 2012).
    P (N, 19, 3); bones (B,) bone indices the partition moves; base (M,) distances to the
    other bones of the current estimate (None: all bones are in ``bones``). (N,) metres.
    """
    from tracker.kernels import coverage as _k

    cloud = obs.cloud
    if cloud is None or cloud.shape[0] == 0:
        return np.zeros(P.shape[0])
    b = np.asarray(bones, np.int64)
    bs = np.full(cloud.shape[0], np.inf) if base is None else np.ascontiguousarray(base, float)
    return _k(
        np.ascontiguousarray(P, float), _PAR[b], _CHI[b], _RADIUS[b], np.ascontiguousarray(cloud, float), bs, float(cap)
    )


def coverage_slow(
    P: np.ndarray, bones: np.ndarray, cloud: np.ndarray, base: np.ndarray | None, cap: float
) -> np.ndarray:
    """Pure-NumPy reference of :func:`coverage_cue` (test oracle). (N,)."""
    out = np.zeros(P.shape[0])
    for n in range(P.shape[0]):
        d = bone_distance_slow(P[n], np.asarray(bones), cloud)
        if base is not None:
            d = np.minimum(d, base)
        out[n] = np.mean(np.minimum(d, cap)) if cloud.shape[0] else 0.0
    return out


def rescale(d: np.ndarray) -> np.ndarray:
    """Linear rescaling of one cue's distances over the particle set onto [0, 1] (§4.3.4)."""
    lo, hi = float(d.min()), float(d.max())
    if hi - lo < 1e-12:
        return np.zeros_like(d)
    return (d - lo) / (hi - lo)


def log_weight(dists: list[tuple[float, np.ndarray]], A: float) -> np.ndarray:
    """``log w = −ln A · Σ α_c d_c`` over (α_c, rescaled d_c) (Eq. 4.15, Eq. 4.18). (N,)."""
    total = sum(a * d for a, d in dists)
    return -np.log(A) * total
