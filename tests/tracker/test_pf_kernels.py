"""The particle filter's compiled per-partition kernels (tracker.kernels: systematic, diffuse,
weigh, refine_residuals) against the NumPy code they replace: equal bit for bit, on a rendered
body with its detections (tests' ray caster), so the filter's results do not depend on which
path ran."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import render  # noqa: E402

from tracker import cues, kernels, pf, refine  # noqa: E402
from tracker import detect as dt  # noqa: E402
from tracker import resample as rs  # noqa: E402
from tracker import skeleton as sk  # noqa: E402

DIMS = sk.default_dims()


@pytest.fixture(scope="module")
def scene():
    x = sk.rest_state(tz=2.6, ty=0.1)
    x[sk.DOF["rsho_z"]] = 1.1
    x[sk.DOF["lelb_x"]] = -1.0
    P = sk.forward_kinematics(x[None], DIMS)[0]
    depth = render.render(P, wall_mm=9000)
    depth[depth >= 9000] = 0  # the person only
    m1 = kernels.m_maps(depth, float(render.K[0, 0]), 4, 36, 180.0, 80.0, False)[0]
    # detections near the model's endpoints (not the detector's: this compares the weighting alone)
    ep = P[sk.ENDPOINT_INDEX] + np.random.default_rng(7).normal(0.0, 0.03, (5, 3))
    ep[4] = np.nan  # one endpoint not detected
    obs = cues.Observation(
        depth.astype(np.float32) * np.float32(0.001),
        m1,
        4,
        ep,
        render.K,
        None,
        cues.cloud_points(depth, render.K, None, 160),
    )
    return x, obs


def _particles(x, rng, n=120, s=0.15):
    X = np.repeat(x[None], n, axis=0)
    X += rng.normal(0.0, 1.0, X.shape) * s * np.r_[0.3, 0.3, 0.3, np.ones(sk.D - 3)]
    return sk.reflect(X)


def test_systematic_and_diffuse_match_numpy(rng):
    for N, M in ((400, 150), (60, 400), (7, 7)):
        W = rng.random(N) ** 4
        W /= W.sum()
        u = float(rng.random())

        class _U:  # rs.systematic's one draw, given
            def random(self):
                return u

        assert np.array_equal(kernels.systematic(W, M, u), rs.systematic(W, M, _U()))
    X = _particles(sk.rest_state(), rng) * 3.0  # far past the limits: reflection and clipping
    idx = np.array(pf.PARTITIONS[0].dofs + pf.PARTITIONS[5].dofs, np.int64)
    Z = rng.normal(0.0, 1.0, (len(X), idx.size))
    sig = np.asarray(pf.PFConfig().sigma)[idx]
    want = X.copy()
    want[:, idx] += Z * sig
    want[:, idx] = sk.reflect(want[:, idx], sk.LIMITS, idx)
    got = X.copy()
    kernels.diffuse(got, Z, idx, sig.copy(), sk.LIMITS[idx, 0].copy(), sk.LIMITS[idx, 1].copy())
    assert np.array_equal(got, want)


@pytest.mark.parametrize("coverage_final", [False, True])
def test_weigh_matches_numpy_path(scene, rng, coverage_final):
    x, obs = scene
    filt = pf.ParticleFilter(DIMS, pf.PFConfig(coverage_final=coverage_final), rng)
    filt._begin_frame(obs)
    assert np.isfinite(obs.endpoints).all(axis=1).sum() >= 3  # the explicit cue is exercised
    for k, part in enumerate(pf.PARTITIONS):
        X = _particles(x, rng)
        fast = filt._weigh(X, filt._pre[k], part.endpoints, obs)
        slow = filt._weigh_np(X, filt._samples[k], filt._low[k], part.endpoints, obs, pf._MOVED[k])
        assert np.array_equal(fast, slow), part.name
        assert np.ptp(fast) > 0
    X = _particles(x, rng)
    fast = filt._weigh(X, filt._pre_all, tuple(range(5)), obs)
    slow = filt._weigh_np(X, filt._all, filt._all_low, tuple(range(5)), obs, coverage=coverage_final)
    assert np.array_equal(fast, slow)
    # without a cloud or without detections the terms drop out alike
    bare = replace(obs, cloud=None, endpoints=np.full((5, 3), np.nan))
    filt._begin_frame(bare)
    X = _particles(x, rng)
    assert np.array_equal(
        filt._weigh(X, filt._pre[0], (0,), bare),
        filt._weigh_np(X, filt._samples[0], filt._low[0], (0,), bare, pf._MOVED[0]),
    )


def test_refine_residuals_match_numpy_path(scene, rng):
    x, obs = scene
    samples = sk.bone_samples(DIMS, tuple(range(sk.NB)))
    dt_px = refine._silhouette_distance(obs.depth)
    X = _particles(x, rng, n=26, s=0.3)
    w = rng.uniform(0.01, 0.3, refine._ACT.size)
    for o in (obs, replace(obs, dist=np.array([0.1, -0.2, 0.001, 0.002, 0.05]))):
        fast = refine._residuals(X, DIMS, samples, o, dt_px, x, w, 0.15)
        slow = refine._residuals_np(X, DIMS, samples, o, dt_px, x, w, 0.15)
        assert np.array_equal(fast, slow)


def test_filter_step_is_the_numpy_path(scene):
    """One whole filter step with the compiled weighting equals the NumPy weighting's step."""
    x, obs = scene
    out = []
    for fast in (True, False):
        filt = pf.ParticleFilter(DIMS, pf.PFConfig(), np.random.default_rng(3))
        if not fast:
            filt._weigh = lambda X, pre, eps, o: filt._weigh_np_pre(X, pre, eps, o)
        filt.initialise(x, spread=0.5)
        out.append([filt.step(obs).state for _ in range(2)])
    assert np.array_equal(np.array(out[0]), np.array(out[1]))


def _cloud_points_slow(depth_mm, K, dist, n):
    """The former cloud_points: every foreground pixel, then those on the stride grid."""
    v, u = np.nonzero(depth_mm)
    if v.size == 0:
        return np.zeros((0, 3))
    stride = max(1, int(np.sqrt(v.size / max(n, 1))))
    keep = (v % stride == 0) & (u % stride == 0)
    v, u = v[keep], u[keep]
    z = depth_mm[v, u].astype(float) / 1000.0
    return dt.backproject(u.astype(float), v.astype(float), z, K, dist).reshape(-1, 3)


def test_cloud_points_match_the_full_scan(rng):
    for n in (1, 160, 5000):
        for frac in (0.0, 0.002, 0.3):
            d = np.where(rng.random((240, 320)) < frac, rng.integers(500, 4000, (240, 320)), 0).astype(np.uint16)
            for dist in (None, np.array([0.1, -0.2, 0.001, 0.002, 0.05])):
                got = cues.cloud_points(d, render.K, dist, n)
                assert np.array_equal(got, _cloud_points_slow(d, render.K, dist, n))


def _extrema_np(P, valid, seed, jump, n_max, min_sep):
    """The former Python loop of geodesic.extrema (np.argmax over the finite distances)."""
    from tracker import geodesic as geo

    dist = np.full(valid.shape, np.inf)
    geo.relax(P, valid, dist, np.array([seed], np.int64), jump, np.inf, 1.0)
    g0 = dist.copy()
    idx, sep, gd = [], [], []
    for _ in range(n_max):
        d = np.where(np.isfinite(dist), dist, -1.0)
        n = int(np.argmax(d))
        if d.flat[n] < min_sep:
            break
        idx.append(n)
        sep.append(float(d.flat[n]))
        gd.append(float(g0.flat[n]))
        geo.relax(P, valid, dist, np.array([n], np.int64), jump, np.inf, 1.0)
    return np.array(idx, np.int64), np.array(sep), np.array(gd)


def test_geodesic_extrema_match_the_python_loop(scene):
    from tracker import geodesic as geo

    _, obs = scene
    depth = np.rint(obs.depth * 1000).astype(np.uint16)
    for step in (2, 4):
        P, valid, _ = geo.surface_grid(depth, render.K, step)
        seed, _ = geo.centre_seed(P, valid, 0.08)
        for n_max, sep in ((10, 0.25), (3, 0.25), (10, 5.0)):
            got = geo.extrema(P, valid, seed, 0.08, n_max, sep)
            want = _extrema_np(P, valid, seed, 0.08, n_max, sep)
            assert all(np.array_equal(a, b) and a.dtype == b.dtype for a, b in zip(got, want))
        assert len(geo.extrema(P, valid, seed, 0.08, 10, 0.25)[0]) >= 4  # head, hands, feet
