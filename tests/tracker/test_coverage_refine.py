"""Coverage cue (data → model) and the local refinement: compiled kernels against NumPy slow
paths, and the refinement against a body rendered by the tests' own ray caster (``render.py``:
other radii than the tracker's capsules, so the model does not fit it exactly) whose pose is
known (truth oracle)."""

from __future__ import annotations

import numpy as np
import pytest
import render as rd

from tracker import cues, refine
from tracker import skeleton as sk

K = rd.K


def _poses(rng, n=30):
    X = np.repeat(sk.rest_state()[None], n, axis=0)
    X[:, 3:] += rng.normal(0, 0.3, (n, sk.D - 3))
    return sk.forward_kinematics(sk.reflect(X), sk.default_dims())


@pytest.mark.parametrize("bones", [np.arange(sk.NB), np.array([6, 7, 8]), np.array([12])])
def test_coverage_kernel_matches_slow_path(rng, bones):
    P = _poses(rng)
    cloud = P[0][rng.integers(0, 19, 150)] + rng.normal(0, 0.1, (150, 3))
    base = None if bones.size == sk.NB else rng.uniform(0, 0.3, 150)
    obs = cues.Observation(
        np.zeros((4, 4), np.float32), np.zeros((1, 1), np.float32), 4, np.full((5, 3), np.nan), K, None, cloud
    )
    fast = cues.coverage_cue(P, bones, obs, base, 0.15)
    slow = cues.coverage_slow(P, bones, cloud, base, 0.15)
    np.testing.assert_allclose(fast, slow, atol=1e-12)
    assert np.ptp(fast) > 0  # the poses differ, so must their scores


def test_bone_distance_matches_slow_path(rng):
    P = _poses(rng, 3)
    cloud = rng.normal(0, 0.5, (80, 3)) + P[0, 0]
    for bones in (np.arange(sk.NB), np.array([0, 5, 17])):
        np.testing.assert_allclose(
            cues.bone_distance(P[1], bones, cloud), cues.bone_distance_slow(P[1], bones, cloud), atol=1e-12
        )


def test_coverage_is_zero_for_points_inside_the_capsules():
    P = sk.forward_kinematics(sk.rest_state()[None], sk.default_dims())
    cloud = P[0, [sk.PT["RE"], sk.PT["LK"], sk.PT["N"]]]  # on the bone lines
    assert cues.coverage_slow(P, np.arange(sk.NB), cloud, None, 0.15)[0] == 0.0


def _observation(P_true, dims):
    depth = rd.render(P_true, wall_mm=9000)
    depth[depth >= 9000] = 0  # the person only (a segmented image)
    obs = cues.Observation(
        depth.astype(np.float32) / 1000.0,
        np.zeros((120, 160), np.float32),
        4,
        np.full((5, 3), np.nan),
        K,
        np.zeros(5),
        cues.cloud_points(depth, K, None, 200),
    )
    return depth, obs


def test_refinement_moves_a_perturbed_estimate_toward_the_true_pose(rng):
    # the surface in front of each point: about the rendered limb's radius
    rad = {b[2]: rd.RADII[b[0]] for b in sk.BONES}
    dims = sk.BodyDims(sk.default_dims().lengths, tuple(rad.get(p, 0.1) for p in sk.POINTS))
    x_true = sk.rest_state(tz=2.6)
    x_true[sk.DOF["rsho_z"]] = 1.2
    x_true[sk.DOF["relb_x"]] = -0.8
    P_true = sk.forward_kinematics(x_true[None], dims)[0]
    depth, obs = _observation(P_true, dims)
    assert (depth > 0).sum() > 2000
    samples = sk.bone_samples(dims, tuple(range(sk.NB)))
    errs_before, errs_after = [], []
    for _ in range(5):
        x0 = x_true.copy()
        act = refine._ACT  # the DOFs the filter tracks; the others stay at their true 0
        x0[act] += np.where(act < 3, 0.02, 0.07) * rng.normal(0, 1, act.size)
        x0 = sk.reflect(x0[None])[0]
        x1 = refine.refine(x0, dims, obs, samples, iters=8)

        def f(x):
            return np.mean(
                np.linalg.norm(
                    sk.forward_kinematics(x[None], dims)[0][sk.EVAL_INDEX]  # noqa: E731
                    - P_true[sk.EVAL_INDEX],
                    axis=1,
                )
            )

        errs_before.append(f(x0))
        errs_after.append(f(x1))
    assert np.mean(errs_after) < 0.6 * np.mean(errs_before), (errs_before, errs_after)


def test_refinement_without_a_cloud_returns_the_estimate():
    dims = sk.default_dims()
    x = sk.rest_state()
    obs = cues.Observation(np.zeros((10, 10), np.float32), np.zeros((3, 3), np.float32), 4, np.full((5, 3), np.nan), K)
    np.testing.assert_array_equal(refine.refine(x, dims, obs, sk.bone_samples(dims, (0, 1))), x)


def test_swap_sides_is_an_involution_and_mirrors_the_arms():
    x = sk.rest_state()
    x[sk.DOF["rsho_z"]] = 1.3  # right arm raised sideways
    y = sk.swap_sides(x)
    np.testing.assert_allclose(sk.swap_sides(y), x)
    P, Q = sk.forward_kinematics(np.stack([x, y]), sk.default_dims())
    # the raised hand is now the left one, at the mirrored place about the body's midline
    assert Q[sk.PT["LHd"], 1] == pytest.approx(P[sk.PT["RHd"], 1], abs=1e-9)
    assert Q[sk.PT["LHd"], 0] - Q[sk.PT["P"], 0] == pytest.approx(-(P[sk.PT["RHd"], 0] - P[sk.PT["P"], 0]), abs=1e-9)


def test_recheck_recovers_swapped_limbs(rng):
    from tracker import pf as pfm

    rad = {b[2]: rd.RADII[b[0]] for b in sk.BONES}
    dims = sk.BodyDims(sk.default_dims().lengths, tuple(rad.get(p, 0.1) for p in sk.POINTS))
    x_true = sk.rest_state(tz=2.6)
    x_true[sk.DOF["rsho_z"]] = 1.3
    x_true[sk.DOF["lhip_x"]] = -0.9
    P_true = sk.forward_kinematics(x_true[None], dims)[0]
    _, obs = _observation(P_true, dims)
    filt = pfm.ParticleFilter(dims, pfm.PFConfig(), rng)
    wrong = sk.swap_sides(x_true)
    filt.initialise(wrong)
    got = filt.recheck(obs, [sk.swap_sides(filt.estimate)])
    assert got is not None
    err = np.linalg.norm(sk.forward_kinematics(got[None], dims)[0][sk.EVAL_INDEX] - P_true[sk.EVAL_INDEX], axis=1)
    assert err.mean() < 0.03
    # and a right estimate is kept
    filt.initialise(x_true)
    assert filt.recheck(obs, [sk.swap_sides(x_true)]) is None


def test_sample_residual_kernel_matches_slow_path(rng):
    from tracker.kernels import sample_residuals

    dims = sk.default_dims()
    P_true = sk.forward_kinematics(sk.rest_state(tz=2.6)[None], dims)[0]
    depth, obs = _observation(P_true, dims)
    dt = refine._silhouette_distance(obs.depth)
    P = _poses(rng, 6)
    P[0, :, 2] = -1.0  # behind the camera
    samples = sk.bone_samples(dims, tuple(range(sk.NB)))
    pts = sk.sample_points(P, samples)
    for dist in (np.zeros(5), np.array([0.1, -0.05, 0.001, 0.0005, 0.0])):
        fast = sample_residuals(np.ascontiguousarray(pts), K, dist, obs.depth, dt, samples.suppression, 0.15)
        slow = refine._sample_residuals_np(pts, K, dist, obs.depth, dt, samples.suppression, 0.15)
        np.testing.assert_allclose(fast, slow, atol=1e-6)
    assert np.all(fast[0] == 0.3)


def test_sample_points_kernel_matches_numpy(rng):
    P = _poses(rng, 7)
    s = sk.bone_samples(sk.default_dims(), tuple(range(sk.NB)))
    np.testing.assert_allclose(sk.sample_points(P, s), sk.sample_points_np(P, s), atol=1e-12)
