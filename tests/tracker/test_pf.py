"""Partitioned particle filter (§3.3.4, §6.3, Table 6.1), cues (Eq. 4.15/4.18) and limb IK."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import render  # noqa: E402
import synth  # noqa: E402

from tracker import cues, ik, pf  # noqa: E402
from tracker import detect as dt  # noqa: E402
from tracker import skeleton as sk  # noqa: E402

DIMS = sk.default_dims()


def test_partitions_are_table_6_1():
    sizes = {p.name: len(p.dofs) for p in pf.PARTITIONS}
    assert sizes == {
        "torso": 9,
        "r_upper_arm": 3,
        "l_upper_arm": 3,
        "r_forearm": 1,
        "l_forearm": 1,
        "r_thigh": 3,
        "l_thigh": 3,
        "r_calf": 1,
        "l_calf": 1,
    }
    dofs = [d for p in pf.PARTITIONS for d in p.dofs]
    assert len(dofs) == len(set(dofs)) == 25
    assert set(range(sk.D)) - set(dofs) == {sk.DOF["back_x"], sk.DOF["back_y"], sk.DOF["head_y"]}


def test_limb_ik_reaches_reachable_targets(rng):
    lim = sk.LIMITS.copy()
    lim[0:3] = [(-0.2, 0.2), (-0.2, 0.2), (2.0, 3.0)]
    lim[3:12] *= 0.3
    Xt = rng.uniform(lim[:, 0], lim[:, 1], size=(30, sk.D))
    Pt = sk.forward_kinematics(Xt, DIMS)
    for limb, end in (("rarm", "RW"), ("larm", "LW"), ("rleg", "RA"), ("lleg", "LA")):
        a = ik.LIMBS[limb]
        miss = np.zeros(len(Xt))
        for i in range(len(Xt)):
            x = Xt[i].copy()
            x[a[3] : a[3] + 3] = 0.0  # forget the limb
            x[a[4]] = a[5] * 0.3
            y = ik.limb_ik(x[None], limb, Pt[i, sk.PT[end]], DIMS, rng, swivel_sigma=0.0)
            got = sk.forward_kinematics(y, DIMS)[0, sk.PT[end]]
            # the swivel comes from the (forgotten) current limb frame; where it would need angles past
            # the limits the reflected solution misses; most random targets must be hit exactly
            miss[i] = np.linalg.norm(got - Pt[i, sk.PT[end]])
        assert np.mean(miss < 1e-3) >= 0.9, (limb, np.round(miss, 3))


def _obs(depth, P=None):
    det = dt.detect(depth, render.K, render.background(), None if P is None else P[sk.ENDPOINT_INDEX])
    return cues.Observation(det.depth.astype(np.float32) / 1000.0, det.m1, det.step, det.endpoints, render.K), det


def test_cues_prefer_the_true_pose():
    x = synth.arms_and_step(20)[10]
    P = sk.forward_kinematics(x[None], DIMS)
    obs, _ = _obs(render.render(P[0]), P[0])
    X = np.repeat(x[None], 3, axis=0)
    X[1, sk.DOF["rsho_z"]] += 0.4
    X[2, 0] += 0.1
    Q = sk.forward_kinematics(X, DIMS)
    s = sk.bone_samples(DIMS, tuple(range(sk.NB)))
    pts = sk.sample_points(Q, s)
    low = np.isin(s.bone, [0, 1, 2, 4, 5])
    d = cues.depth_cue(pts, s, obs)
    m = cues.implicit_cue(pts, s, low, obs)
    e = cues.explicit_cue(Q, (0, 1, 2, 3, 4), obs, np.asarray(DIMS.suppression))
    for c in (d, m, e):
        assert c[0] < c[1] and c[0] < c[2]
    lw = cues.log_weight([(1.0, cues.rescale(d))], 100.0)
    assert lw[0] == 0.0 and lw.max() == 0.0 and lw.min() == pytest.approx(-np.log(100.0))
    none = cues.Observation(obs.depth, obs.m1, obs.step, np.full((5, 3), np.nan), obs.K)
    assert cues.explicit_cue(Q, (0,), none, np.asarray(DIMS.suppression)) is None


@pytest.fixture(scope="module")
def trial():
    Xt = synth.arms_and_step(24)
    Pt = sk.forward_kinematics(Xt, DIMS)
    frames = [render.render(P, noise_mm=3.0, rng=np.random.default_rng(i)) for i, P in enumerate(Pt)]
    return Xt, Pt, frames


def _track(trial, cfg, seed):
    Xt, Pt, frames = trial
    f = pf.ParticleFilter(DIMS, cfg, np.random.default_rng(seed))
    f.initialise(Xt[0])
    est = []
    for d in frames:
        prev = sk.forward_kinematics(f.estimate[None], DIMS)[0]
        obs, _ = _obs(d, prev)
        est.append(f.step(obs).joints)
    est = np.array(est)
    return np.linalg.norm(est[:, sk.EVAL_INDEX] - Pt[:, sk.EVAL_INDEX], axis=2)


@pytest.mark.parametrize("variant", ["thesis", "extended"])
def test_tracks_a_synthetic_trial(trial, variant):
    cfg = (
        pf.PFConfig().thesis()
        if variant == "thesis"
        else pf.PFConfig(velocity=True, ik_share=pf.IK_SHARE, elbow_alt=True)
    )
    err = _track(trial, cfg, seed=3)
    Xt, Pt, _ = trial
    still = np.linalg.norm(Pt[:1, sk.EVAL_INDEX] - Pt[:, sk.EVAL_INDEX], axis=2)  # holding the first pose
    assert err.mean() < 0.08, err.mean(0)
    assert err.mean() < 0.6 * still.mean()
    assert np.percentile(err[:, [6, 7]], 90) < 0.2  # wrists follow the raised arms


def test_same_seed_same_track(trial):
    cfg = pf.PFConfig(particles=(60, 20, 20, 10, 10, 20, 20, 10, 10))
    trial_short = tuple(v[:5] for v in trial)
    a, b = _track(trial_short, cfg, 7), _track(trial_short, cfg, 7)
    np.testing.assert_array_equal(a, b)


def test_config_checks_name_the_parameter():
    from tracker.errors import TrackerError

    with pytest.raises(TrackerError, match="--particles needs 9"):
        pf.PFConfig(particles=(10, 10))
    with pytest.raises(TrackerError, match="ik_share"):
        pf.PFConfig(ik_share=1.5)


def test_compiled_cues_match_numpy_cues(rng):
    x = synth.arms_and_step(20)[12]
    P = sk.forward_kinematics(x[None], DIMS)
    obs, _ = _obs(render.render(P[0]), P[0])
    obs = cues.Observation(
        obs.depth, obs.m1, obs.step, obs.endpoints, obs.K, np.array([0.19, -0.5, 0.001, -0.001, 0.0])
    )
    X = np.repeat(x[None], 50, axis=0) + rng.normal(0, 0.08, (50, sk.D))
    Q = sk.forward_kinematics(X, DIMS)
    s = sk.bone_samples(DIMS, (0, 2, 6, 7, 12))
    low = np.isin(s.bone, [0, 2])
    pts = sk.sample_points(Q, s)
    dd, di = cues.bone_cues(pts, s, low, obs)
    np.testing.assert_allclose(dd, cues.depth_cue(pts, s, obs), atol=1e-6)
    np.testing.assert_allclose(di, cues.implicit_cue(pts, s, low, obs), atol=1e-6)
