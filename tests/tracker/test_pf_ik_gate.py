"""Beyond the thesis: hand detections that are elbows (§6.5.2) — the explicit cue's elbow
alternative, the IK proposals' elbow gate, and the swivel that explores the other side."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import render  # noqa: E402
import synth  # noqa: E402

from tracker import cues, ik, pf  # noqa: E402
from tracker import skeleton as sk  # noqa: E402

DIMS = sk.default_dims()
SUP = np.asarray(DIMS.suppression)
RH = sk.ENDPOINTS.index("RHd")


def _obs_with_hand_at(point: np.ndarray, x: np.ndarray) -> cues.Observation:
    P = sk.forward_kinematics(x[None], DIMS)[0]
    ep = np.full((5, 3), np.nan)
    ep[RH] = point
    depth = render.render(P).astype(np.float32) / 1000.0
    depth[depth > 3.9] = 0.0
    return cues.Observation(depth, np.zeros((120, 160), np.float32), 4, ep, render.K)


def test_explicit_cue_lets_the_elbow_explain_a_hand_detection():
    x = synth.arms_and_step(20)[10]
    X = np.repeat(x[None], 2, axis=0)
    X[1, sk.DOF["relb_x"]] -= 0.8  # particle 1 bends its elbow: its hand moves, its elbow does not
    P = sk.forward_kinematics(X, DIMS)
    elbow = P[0, sk.PT["RE"]] - np.array([0, 0, SUP[sk.PT["RE"]]])  # the detector saw the elbow's surface
    obs = _obs_with_hand_at(elbow, x)
    plain = cues.explicit_cue(P, (RH,), obs, SUP)
    alt = cues.explicit_cue(P, (RH,), obs, SUP, pf._ELBOW_ALT)
    # as a hand, the detection is a forearm away from both particles; as an elbow, it is on both
    assert np.all(plain > 0.2)
    np.testing.assert_allclose(alt, 0.0, atol=1e-9)
    # a detection on the hand: the alternative changes nothing
    hand = P[0, sk.PT["RHd"]] - np.array([0, 0, SUP[sk.PT["RHd"]]])
    obs = _obs_with_hand_at(hand, x)
    np.testing.assert_allclose(
        cues.explicit_cue(P, (RH,), obs, SUP, pf._ELBOW_ALT), cues.explicit_cue(P, (RH,), obs, SUP)
    )


def _filter(cfg):
    f = pf.ParticleFilter(DIMS, cfg, np.random.default_rng(0))
    x = synth.arms_and_step(20)[10]
    f.initialise(x, spread=0.2)
    return f, x


def test_ik_proposals_skip_a_hand_detection_on_the_estimated_elbow():
    cfg = replace(pf.PFConfig(), ik_share=1.0)
    part = pf.PARTITIONS[1]  # right upper arm
    f, x = _filter(cfg)
    P = sk.forward_kinematics(x[None], DIMS)[0]
    on_elbow = P[sk.PT["RE"]] + np.array([0.03, 0.0, -SUP[sk.PT["RE"]]])
    X0 = f.X.copy()
    np.testing.assert_array_equal(f._ik_proposals(X0, part, _obs_with_hand_at(on_elbow, x)), X0)
    # without the gate the same detection becomes the wrist target of every particle
    g, _ = _filter(replace(cfg, ik_elbow_gate=0.0))
    Y = g._ik_proposals(X0, part, _obs_with_hand_at(on_elbow, x))
    assert not np.allclose(Y, X0)
    # a hand detected away from the elbow (and > ik_min_gap from the estimate's hand) is used
    far = P[sk.PT["RHd"]] + np.array([0.0, -0.25, -SUP[sk.PT["RHd"]]])
    Y = f._ik_proposals(X0, part, _obs_with_hand_at(far, x))
    W = sk.forward_kinematics(Y, DIMS)[:, sk.PT["RW"]]
    target = ik.end_target("rarm", far, Y, DIMS)
    assert np.median(np.linalg.norm(W - target, axis=1)) < 0.08


def test_uniform_swivel_explores_both_sides_of_the_limb(rng):
    x = synth.arms_and_step(20)[10]
    P = sk.forward_kinematics(x[None], DIMS)[0]
    target = P[sk.PT["RW"]] + np.array([0.0, -0.1, -0.1])
    X = np.repeat(x[None], 400, axis=0)
    near = ik.limb_ik(X, "rarm", target, DIMS, rng, swivel_sigma=0.3)
    spread = ik.limb_ik(X, "rarm", target, DIMS, rng, swivel_sigma=0.3, uniform_share=1.0)

    def swivel_spread(Y):
        Q = sk.forward_kinematics(Y, DIMS)
        S, E, Wr = Q[:, sk.PT["RS"]], Q[:, sk.PT["RE"]], Q[:, sk.PT["RW"]]
        n = (Wr - S) / np.linalg.norm(Wr - S, axis=1, keepdims=True)
        e = E - S - ((E - S) * n).sum(axis=1, keepdims=True) * n  # elbow offset off the root-wrist line
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        return np.linalg.norm(e.mean(axis=0))  # 1: all on one side; ~0: all around

    assert swivel_spread(near) > 0.8
    assert swivel_spread(spread) < swivel_spread(near) - 0.2
    # either way the wrist reaches the target where the limits allow
    for Y in (near, spread):
        W = sk.forward_kinematics(Y, DIMS)[:, sk.PT["RW"]]
        assert np.mean(np.linalg.norm(W - target, axis=1) < 0.01) > 0.5


def test_elbow_alternative_only_where_the_hand_could_not_be_seen():
    # m1 ≥ 0.85 where a particle's hand projects: the detector would have seen that hand as an
    # endpoint, so the detection cannot be its elbow instead — the thesis' cue applies
    x = synth.arms_and_step(20)[10]
    X = np.repeat(x[None], 2, axis=0)
    P = sk.forward_kinematics(X, DIMS)
    elbow = P[0, sk.PT["RE"]] - np.array([0, 0, SUP[sk.PT["RE"]]])
    o = _obs_with_hand_at(elbow, x)
    seen = cues.Observation(o.depth, np.ones_like(o.m1), o.step, o.endpoints, o.K)
    np.testing.assert_allclose(
        cues.explicit_cue(P, (RH,), seen, SUP, pf._ELBOW_ALT), cues.explicit_cue(P, (RH,), seen, SUP)
    )
    hidden = cues.Observation(o.depth, np.full_like(o.m1, 0.5), o.step, o.endpoints, o.K)
    np.testing.assert_allclose(cues.explicit_cue(P, (RH,), hidden, SUP, pf._ELBOW_ALT), 0.0, atol=1e-9)
