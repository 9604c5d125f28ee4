"""Local refinement of the filter's estimate against the depth (beyond the thesis).

After each filter step (thesis §6.3 weighting, weighted-mean estimate) a few damped
Gauss–Newton (Levenberg–Marquardt) iterations move the estimate so that the model explains the
observed body better: an articulated ICP over two residual blocks, both in metres —

* data → model: each foreground point's distance to its nearest bone capsule
  (``tracker.cues.coverage_cue`` per point, truncated);
* model → data: each bone sample's depth difference to the observed surface in front of it
  (depth suppression, §6.3), or, where it falls off the body, its distance to the silhouette
  (distance transform, pixels converted to metres at the sample's depth);

plus a weak prior on the change from the filter's estimate. The particle filter explores
(several hypotheses, partitions, detections); the refinement polishes the estimate that the
filter's few hundred particles can only place to a few centimetres, and stops the slow drift
of parts that do not move (the failure on real depth: an arm at rest slides over the torso).
The Jacobian is a forward difference over all tracked DOFs in one batched forward-kinematics
call. Shapes: states (28,), points (19, 3), cloud (M, 3).
"""

from __future__ import annotations

import numpy as np

from tracker import cues
from tracker import skeleton as sk

#: DOFs the refinement moves (those the filter tracks, Table 6.1).
_ACT = np.array([i for i in range(sk.D) if sk.DOF_NAMES[i] not in ("back_x", "back_y", "head_y")], np.int64)
_H = 1e-3
_TORSO_ANG = np.isin(_ACT, [sk.DOF[n] for n in ("root_rx", "root_ry", "root_rz", "back_z", "head_x", "head_z")])


def _sample_residuals_np(
    pts: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray | None,
    depth: np.ndarray,
    dt_px: np.ndarray,
    suppression: np.ndarray,
    cap: float,
    behind: float | None = None,
) -> np.ndarray:
    """NumPy reference of ``tracker.kernels.sample_residuals`` (test oracle). (N, S)."""
    from tracker.detect import project

    uv = project(pts, K, dist)
    H, W = depth.shape
    bad = ~np.all(np.isfinite(uv), axis=-1) | (pts[..., 2] <= 1e-6)
    uv = np.nan_to_num(uv)
    u = np.clip(np.rint(uv[..., 0]).astype(np.int64), 0, W - 1)
    v = np.clip(np.rint(uv[..., 1]).astype(np.int64), 0, H - 1)
    D = depth[v, u].astype(float)
    z = pts[..., 2]
    dep = np.clip(D - (z - suppression[None]), -(cap if behind is None else min(cap, behind)), cap)
    off = np.minimum(dt_px[v, u] * np.maximum(z, 0.3) / K[0, 0], 2 * cap)
    return np.where(bad, 2 * cap, np.where(D > 0, dep, off))


def _silhouette_distance(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) float32: pixels from each pixel to the nearest body pixel (0 on the body)."""
    import cv2

    off = (depth_m <= 0).astype(np.uint8)
    return cv2.distanceTransform(off, cv2.DIST_L2, 3)


#: constant inputs of tracker.kernels.refine_residuals: forward kinematics (lengths, gather, parent, child, key,
#: u, point count), capsules (parent, child, radius), bone samples (parent, child, t, suppression)
_Constants = tuple[
    tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int],
    tuple[np.ndarray, np.ndarray, np.ndarray],
    tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
]
_CACHE: dict[tuple[int, int], tuple[sk.BodyDims, sk.BoneSamples, _Constants]] = {}


def _constants(dims: sk.BodyDims, samples: sk.BoneSamples) -> _Constants:
    """Contiguous constant inputs of :func:`tracker.kernels.refine_residuals` for one body and
    one sample set (cached: the refinement calls the kernel a few dozen times a frame)."""
    key = (id(dims), id(samples))
    c = _CACHE.get(key)
    if c is not None and c[0] is dims and c[1] is samples:
        return c[2]
    if len(_CACHE) > 64:
        _CACHE.clear()
    fk = (
        np.asarray(dims.lengths, float),
        sk._NB_GATHER,
        sk._NB_PARENT,
        sk._NB_CHILD,
        sk._NB_KEY,
        sk._NB_U,
        len(sk.POINTS),
    )
    smp = (
        sk._PARENT_IDX[samples.bone].astype(np.int64),
        sk._CHILD_IDX[samples.bone].astype(np.int64),
        np.asarray(samples.t, float),
        np.ascontiguousarray(samples.suppression, float),
    )
    out: _Constants = (fk, (cues._PAR, cues._CHI, np.ascontiguousarray(cues._RADIUS, float)), smp)
    _CACHE[key] = (dims, samples, out)
    return out


def _residuals(
    X: np.ndarray,
    dims: sk.BodyDims,
    samples: sk.BoneSamples,
    obs: cues.Observation,
    dt_px: np.ndarray,
    x_prior: np.ndarray,
    w_prior: np.ndarray,
    cap: float,
    behind: float | None = None,
) -> np.ndarray:
    """(B, R) residual vectors of B states X (B, 28), compiled (:func:`tracker.kernels.refine_residuals`;
    the same as :func:`_residuals_np`). ``behind``: see :func:`refine`."""
    from tracker.kernels import refine_residuals

    fk, caps, smp = _constants(dims, samples)
    dist = np.zeros(5) if obs.dist is None else np.asarray(obs.dist, float)[:5]
    return refine_residuals(
        np.ascontiguousarray(X, float),
        *fk,
        *caps,
        np.ascontiguousarray(obs.cloud, float),
        *smp,
        np.ascontiguousarray(obs.K, float),
        np.ascontiguousarray(dist),
        obs.depth,
        dt_px,
        float(cap),
        float(cap if behind is None else behind),
        np.ascontiguousarray(x_prior, float),
        np.ascontiguousarray(w_prior, float),
        _ACT,
    )


def _residuals_np(
    X: np.ndarray,
    dims: sk.BodyDims,
    samples: sk.BoneSamples,
    obs: cues.Observation,
    dt_px: np.ndarray,
    x_prior: np.ndarray,
    w_prior: np.ndarray,
    cap: float,
    behind: float | None = None,
) -> np.ndarray:
    """NumPy reference of :func:`_residuals` (test oracle): (B, R)."""
    from tracker.kernels import capsule_residuals, sample_residuals

    P = sk.forward_kinematics(X, dims)
    cloud = obs.cloud
    if cloud is None:
        from tracker.errors import TrackerError

        raise TrackerError("refinement: the observation has no point cloud (cues.cloud_points)")
    rc = capsule_residuals(
        np.ascontiguousarray(P), cues._PAR, cues._CHI, cues._RADIUS, np.ascontiguousarray(cloud, float), cap
    ) / np.sqrt(cloud.shape[0])
    pts = sk.sample_points(P, samples)
    dist = np.zeros(5) if obs.dist is None else np.asarray(obs.dist, float)[:5]
    rs = sample_residuals(
        np.ascontiguousarray(pts),
        np.ascontiguousarray(obs.K, float),
        dist,
        obs.depth,
        dt_px,
        np.ascontiguousarray(samples.suppression, float),
        cap,
        cap if behind is None else behind,
    ) / np.sqrt(pts.shape[1])
    rp = (X[:, _ACT] - x_prior[_ACT][None]) * w_prior[None]
    return np.concatenate([rc, rs, rp], axis=1)


def refine(
    x0: np.ndarray,
    dims: sk.BodyDims,
    obs: cues.Observation,
    samples: sk.BoneSamples,
    iters: int = 3,
    cap: float = 0.15,
    w_angle: float = 0.05,
    w_trans: float = 0.3,
    dt_px: np.ndarray | None = None,
    w_torso: float | None = None,
    extra=None,
    behind: float | None = None,
) -> np.ndarray:
    """Refined state (28,) from the filter's estimate x0 (28,); see the module docstring.

    ``obs.cloud`` (M, 3) must hold the foreground points; without them x0 is returned.
    w_angle, w_trans: prior weight on the change, metres of residual per radian / per metre.
    dt_px: the silhouette distance transform of ``obs.depth`` if already computed.
    extra: a function of states (B, 28) giving more residual columns (B, k) to minimise, a prior
    (the stance feet, :mod:`tracker.stance`); not part of the returned fit cost.
    behind: a bone sample deeper than the observed surface (hidden behind another part) pulls
    no further than this (m; None: ``cap``, symmetric) — the depth cue's ``behind``
    (:func:`tracker.cues.depth_cue`).
    """
    return refine_cost(x0, dims, obs, samples, iters, cap, w_angle, w_trans, dt_px, w_torso, extra, behind)[0]


def fit_cost(
    x: np.ndarray,
    dims: sk.BodyDims,
    obs: cues.Observation,
    samples: sk.BoneSamples,
    cap: float = 0.15,
    dt_px: np.ndarray | None = None,
    behind: float | None = None,
) -> float:
    """How badly pose x (28,) explains the frame: the data part of the refinement's squared
    residual (data → model and model → data, no prior; inf without a cloud; ``behind``: :func:`refine`)."""
    if obs.cloud is None or obs.cloud.shape[0] < 10:
        return float("inf")
    dt_px = _silhouette_distance(obs.depth) if dt_px is None else dt_px
    r = _residuals(np.asarray(x, float)[None], dims, samples, obs, dt_px, x, np.zeros(_ACT.size), cap, behind)[0]
    return float(r @ r)


def refine_cost(
    x0: np.ndarray,
    dims: sk.BodyDims,
    obs: cues.Observation,
    samples: sk.BoneSamples,
    iters: int = 3,
    cap: float = 0.15,
    w_angle: float = 0.05,
    w_trans: float = 0.3,
    dt_px: np.ndarray | None = None,
    w_torso: float | None = None,
    extra=None,
    behind: float | None = None,
) -> tuple[np.ndarray, float]:
    """:func:`refine` and the refined state's :func:`fit_cost`. ``w_torso``: the prior weight of
    the torso's and head's angles (default ``w_angle``): a stiffer torso lets an arm the
    filter left behind pull the arm, not twist the trunk after it."""
    w_torso = w_angle if w_torso is None else w_torso
    if obs.cloud is None or obs.cloud.shape[0] < 10 or iters <= 0:
        return x0, fit_cost(x0, dims, obs, samples, cap, dt_px, behind)
    dt_px = _silhouette_distance(obs.depth) if dt_px is None else dt_px
    w = np.where(_ACT < 3, w_trans, np.where(_TORSO_ANG, w_torso, w_angle)).astype(float)
    x = sk.reflect(np.asarray(x0, float)[None])[0]
    mu = 1e-3
    n = _ACT.size
    E = np.zeros((n + 1, sk.D))
    E[np.arange(1, n + 1), _ACT] = _H

    def res(X: np.ndarray) -> np.ndarray:
        r = _residuals(X, dims, samples, obs, dt_px, x0, w, cap, behind)
        return r if extra is None else np.concatenate([r, extra(X)], axis=1)

    r = res(x[None])[0]
    cost = float(r @ r)
    for _ in range(iters):
        R = res(x[None] + E)
        J = (R[1:] - R[0][None]).T / _H  # (R, n)
        g = J.T @ R[0]
        A = J.T @ J
        improved = False
        for _try in range(3):
            delta = np.linalg.solve(A + mu * (np.diag(np.diag(A)) + 1e-9 * np.eye(n)), -g)
            xn = x.copy()
            xn[_ACT] += delta
            xn = sk.reflect(xn[None])[0]
            rn = res(xn[None])[0]
            cn = float(rn @ rn)
            if cn < cost:
                x, cost, mu, improved = xn, cn, mu * 0.3, True
                break
            mu *= 10.0
        if not improved:
            break
    rx = _residuals(x[None], dims, samples, obs, dt_px, x, np.zeros(n), cap, behind)[0]
    return x, float(rx @ rx)
