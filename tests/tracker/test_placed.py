"""Re-check hypotheses placed where the depth puts the body (tracker/placed.py): a standing body
rendered in depth, an estimate left 22 cm below it on bent legs (the filter lagging behind a
person who rose from a chair) is recovered with the placed hypotheses and not with the
re-check's hypotheses at the estimate's own root; a right estimate of a body that is not upright
(arms overhead, bent forward: the silhouette's hip row is elsewhere) is kept."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import render as rd  # noqa: E402

from tracker import cues, placed  # noqa: E402
from tracker import pf as pfm  # noqa: E402
from tracker import skeleton as sk  # noqa: E402


def _dims() -> sk.BodyDims:
    rad = {b[2]: rd.RADII[b[0]] for b in sk.BONES}
    return sk.BodyDims(sk.default_dims().lengths, tuple(rad.get(p, 0.1) for p in sk.POINTS))


def _frame(x_true: np.ndarray, dims: sk.BodyDims):
    P = sk.forward_kinematics(x_true[None], dims)[0]
    depth = rd.render(P, wall_mm=9000)
    depth[depth >= 9000] = 0  # the person only (segmented depth)
    obs = cues.Observation(
        depth.astype(np.float32) / 1000.0,
        np.zeros((120, 160), np.float32),
        4,
        np.full((5, 3), np.nan),
        rd.K,
        np.zeros(5),
        cues.cloud_points(depth, rd.K, None, 200),
    )
    return P, depth, obs


def _err(x: np.ndarray, P_true: np.ndarray, dims: sk.BodyDims) -> float:
    P = sk.forward_kinematics(np.asarray(x)[None], dims)[0]
    return float(np.linalg.norm(P[sk.EVAL_INDEX] - P_true[sk.EVAL_INDEX], axis=1).mean())


def _old_hypotheses(x: np.ndarray) -> list[np.ndarray]:
    """The re-check's hypotheses at the estimate's own root (tracker/runner.py)."""
    up = x.copy()
    up[3:12] = 0.0
    return [sk.swap_sides(x), up, sk.rest_state(tz=float(x[2]), ty=float(x[1]), tx=float(x[0]))]


def _lagging(x_true: np.ndarray) -> np.ndarray:
    x = x_true.copy()
    x[1] += 0.22  # 22 cm low (camera y points down)
    for side in ("r", "l"):
        x[sk.DOF[f"{side}hip_x"]] = -0.8
        x[sk.DOF[f"{side}knee_x"]] = 1.4
    return x


def test_pelvis_target_of_an_upright_body_is_its_pelvis():
    dims = _dims()
    x_true = sk.rest_state(tz=2.6, ty=0.05, tx=-0.1)
    P, depth, _ = _frame(x_true, dims)
    p = placed.pelvis_target(depth > 0, depth, dims, rd.K, None)
    assert p is not None
    assert np.linalg.norm(p - P[sk.PT["P"]]) < 0.06, (p, P[sk.PT["P"]])
    assert placed.pelvis_target(np.zeros_like(depth, bool), depth, dims, rd.K, None) is None


def test_placed_hypotheses_recover_an_estimate_left_below_a_standing_body(rng):
    dims = _dims()
    x_true = sk.rest_state(tz=2.6)
    P_true, depth, obs = _frame(x_true, dims)
    filt = pfm.ParticleFilter(dims, pfm.PFConfig(), rng)
    x = _lagging(x_true)
    assert _err(x, P_true, dims) > 0.15
    filt.initialise(x)
    old = filt.recheck(obs, _old_hypotheses(x))
    assert old is None or _err(old, P_true, dims) > 0.08  # the re-check alone does not recover it
    filt.initialise(x)
    hyps = placed.hypotheses(x, x_true, depth > 0, depth, dims, rd.K, None)
    assert len(hyps) == 4
    got = filt.recheck(obs, hyps)
    assert got is not None
    assert _err(got, P_true, dims) < 0.04


def test_a_right_estimate_gets_no_placed_hypotheses():
    dims = _dims()
    x_true = sk.rest_state(tz=2.6)
    _, depth, _ = _frame(x_true, dims)
    assert placed.hypotheses(x_true, None, depth > 0, depth, dims, rd.K, None) == []
    assert placed.hypotheses(np.full(sk.D, np.nan), None, depth > 0, depth, dims, rd.K, None) == []


@pytest.mark.parametrize(
    "pose",
    [{"rsho_z": 2.8, "lsho_z": -2.8}, {"root_rx": 0.8}],
    ids=["arms_overhead", "bent_forward"],
)
def test_a_right_estimate_of_a_body_that_is_not_upright_is_kept(pose, rng):
    """Arms overhead or the trunk bent forward: the silhouette's hip row is not the pelvis, so the
    placed hypotheses are made far from it, and they lose the re-check's comparison."""
    dims = _dims()
    x_true = sk.rest_state(tz=2.6, ty=0.05)
    for k, v in pose.items():
        x_true[sk.DOF[k]] = v
    P_true, depth, obs = _frame(x_true, dims)
    from tracker import refine

    x = refine.refine(x_true, dims, obs, sk.bone_samples(dims, tuple(range(sk.NB))), iters=6)  # the filter's estimate
    assert _err(x, P_true, dims) < 0.03
    hyps = placed.hypotheses(x, None, depth > 0, depth, dims, rd.K, None)
    assert hyps
    filt = pfm.ParticleFilter(dims, pfm.PFConfig(), rng)
    filt.initialise(x)
    assert filt.recheck(obs, hyps) is None


@pytest.mark.parametrize("flag", [True, False])
def test_the_option_is_a_filter_setting(flag):
    assert pfm.PFConfig(recheck_placed=flag).recheck_placed is flag
