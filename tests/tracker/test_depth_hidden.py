"""The depth cue's hidden samples (beyond the thesis' §6.3 depth cue, Eq. 4.16).

A subject walking across the camera is seen in profile: the far arm and shoulder lie behind the
near side of the body. The depth cue's ``behind`` (``tracker.cues.depth_cue``) and the refinement's
model → data residual (``tracker.kernels.sample_residuals``) charge such hidden samples at most that much.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from tracker import cues, kernels, refine
from tracker import detect as dt
from tracker import skeleton as sk
from tracker.pf import PFConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
import render  # noqa: E402

DIMS = sk.default_dims(1.75)


def _profile_obs():
    x = sk.rest_state(tz=2.6)
    x[sk.DOF["root_ry"]] = -np.pi / 2
    x[sk.DOF["rsho_x"]] = -0.4
    x[sk.DOF["lsho_x"]] = 0.3
    P = sk.forward_kinematics(x[None], DIMS)[0]
    det = dt.detect(render.render(P), render.K, render.background(), P[sk.ENDPOINT_INDEX])
    return x, cues.Observation(det.depth.astype(np.float32) / 1000.0, det.m1, det.step, det.endpoints, render.K)


def test_hidden_samples_cost_at_most_behind():
    """The true pose in profile: its far-side samples lie behind the near side's surface. The thesis'
    symmetric depth difference charges them as misfits; with ``behind`` the true pose fits to within it,
    and a pose turned toward the camera still costs more."""
    x, obs = _profile_obs()
    X = np.repeat(x[None], 2, axis=0)
    X[1, sk.DOF["root_ry"]] += 0.5
    s = sk.bone_samples(DIMS, tuple(range(sk.NB)))
    pts = sk.sample_points(sk.forward_kinematics(X, DIMS), s)
    sym = cues.depth_cue(pts, s, obs)
    hid = cues.depth_cue(pts, s, obs, behind=0.05)
    assert sym[0] > 0.08 and hid[0] < 0.05
    assert hid[1] > hid[0] + 0.03
    np.testing.assert_array_equal(cues.depth_cue(pts, s, obs, behind=0.3), sym)  # behind = cap: the thesis' cue
    # the body moved 20 cm toward the camera: the near side's samples now lie in front of the surface
    # and cost their whole difference
    front = pts.copy()
    front[..., 2] -= 0.2
    assert cues.depth_cue(front[:1], s, obs, behind=0.05)[0] > hid[0] + 0.06


def test_compiled_cues_and_residuals_match_numpy_with_behind(rng):
    x, obs = _profile_obs()
    X = np.repeat(x[None], 30, axis=0) + rng.normal(0, 0.08, (30, sk.D))
    s = sk.bone_samples(DIMS, (0, 2, 6, 9, 12, 15))
    low = np.isin(s.bone, [0, 2])
    pts = sk.sample_points(sk.forward_kinematics(X, DIMS), s)
    for behind in (0.02, 0.05, None):
        dd, _ = cues.bone_cues(pts, s, low, obs, behind=behind)
        np.testing.assert_allclose(dd, cues.depth_cue(pts, s, obs, behind=behind), atol=1e-6)
        dt_px = refine._silhouette_distance(obs.depth)
        sup = np.ascontiguousarray(s.suppression, float)
        fast = kernels.sample_residuals(
            np.ascontiguousarray(pts),
            render.K,
            np.zeros(5),
            obs.depth,
            dt_px,
            sup,
            0.15,
            0.15 if behind is None else behind,
        )
        slow = refine._sample_residuals_np(pts, render.K, None, obs.depth, dt_px, sup, 0.15, behind)
        np.testing.assert_allclose(fast, slow, atol=1e-9)
        if behind is not None:
            assert fast.min() >= -behind - 1e-12


def test_thesis_configuration_keeps_the_symmetric_depth_cue():
    assert PFConfig().thesis().depth_behind == float("inf")
    with pytest.raises(Exception, match="depth_behind"):
        PFConfig(depth_behind=-0.1)


@pytest.mark.parametrize("share", [0.0, 1.0])
def test_root_velocity_moves_the_torso_particles_by_the_last_translation(share):
    """``root_velocity`` (opt-in first-order dynamics of the root translation): with no noise every
    particle is the same, so the estimate is the predicted state — moved by ``share`` × the last
    root translation, the angles left as they were (zero-order)."""
    from dataclasses import replace

    from tracker import pf as pfm

    x, obs = _profile_obs()
    cfg = replace(pfm.PFConfig(), sigma=tuple(np.zeros(sk.D)), refine_iters=0, root_velocity=share)
    filt = pfm.ParticleFilter(DIMS, cfg, np.random.default_rng(0))
    filt.initialise(x)
    v = np.zeros(sk.D)
    v[0], v[2], v[sk.DOF["rsho_x"]] = 0.03, -0.02, 0.2
    filt.velocity = v
    est = filt.step(obs).state
    want = x.copy()
    want[0:3] += share * v[0:3]
    np.testing.assert_allclose(est, want, atol=1e-9)
