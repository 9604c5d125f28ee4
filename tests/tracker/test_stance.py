"""The stance-foot prior (tracker/stance.py): the floor from a background, feet anchored where the
depth shows them standing, released where it shows them gone, the prior's weights and residuals,
and its wiring through the filter and the runner — on depth rendered by the tests' own ray caster
(render.py) from known poses (truth oracle)."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import render  # noqa: E402

from capture.records import Frame  # noqa: E402
from tracker import cues, inputs, refine, runner, stance  # noqa: E402
from tracker import pf as pfm  # noqa: E402
from tracker import skeleton as sk  # noqa: E402

DIMS = sk.default_dims()
K = render.K
DT = 1 / 30


def _floor_image(height: float, tilt_deg: float, wall_m: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """A background (H, W) mm: a floor ``height`` m below a camera pitched down by ``tilt_deg``,
    a wall ``wall_m`` m ahead; and the floor's true up normal in the camera frame."""
    a = np.deg2rad(tilt_deg)
    # world: y down, the floor y = height; camera pitched down by a about x
    R = np.array([[1, 0, 0], [0, np.cos(a), np.sin(a)], [0, -np.sin(a), np.cos(a)]])  # camera -> world
    v, u = np.mgrid[0 : render.H, 0 : render.W]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(u.shape)], axis=-1) @ R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(rays[..., 1] > 1e-6, height / rays[..., 1], np.inf)
        t_wall = np.where(rays[..., 2] > 1e-6, wall_m / rays[..., 2], np.inf)
    t = np.minimum(t_floor, t_wall)
    z_cam = t  # rays have camera z = 1, so the distance along the ray in camera z is t
    depth = np.where(np.isfinite(z_cam), np.rint(z_cam * 1000), 0).astype(np.uint16)
    up_world = np.array([0.0, -1.0, 0.0])
    return depth, R.T @ up_world


@pytest.mark.parametrize("tilt", [0.0, 12.0])
def test_floor_normal_from_a_background(tilt):
    depth, up = _floor_image(0.9, tilt)
    n = stance.floor_up(depth, K)
    assert n is not None
    assert np.degrees(np.arccos(np.clip(n @ up, -1, 1))) < 1.0


def test_no_floor_where_none_is_seen():
    assert stance.floor_up(None, K) is None
    assert stance.floor_up(np.zeros((480, 640), np.uint16), K) is None  # pre-segmented: no background
    assert stance.floor_up(render.background(), K) is None  # a wall only


def _body(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Model points (19, 3) and the body-only depth (metres, 0 elsewhere) of state x."""
    P = sk.forward_kinematics(x[None], DIMS)[0]
    d = render.render(P, wall_mm=9000)
    d[d >= 9000] = 0
    return P, d.astype(np.float32) / 1000.0


def _swing(t: int) -> np.ndarray:
    """Standing facing the camera; from frame 4 the right leg swings forward, 0.15 rad a frame."""
    x = sk.rest_state(tz=2.6, ty=0.1)
    x[sk.DOF["rhip_x"]] = -0.15 * max(0, t - 4)
    return x


def test_standing_feet_are_anchored_and_a_lifted_one_released():
    st = stance.Stance(up=np.array([0.0, -1.0, 0.0]))
    for t in range(4):  # both feet still
        P, d = _body(_swing(t))
        st.update(P, t * DT, d, K)
    assert np.isfinite(st.anchors).all()  # both anchored after window_s (0.1 s)
    np.testing.assert_allclose(st.anchors, P[stance.ANKLES], atol=1e-9)
    for t in range(4, 8):  # the right foot swings away, the left stays
        P, d = _body(_swing(t))
        st.update(P, t * DT, d, K)
    assert not np.isfinite(st.anchors[0]).any()  # released
    assert np.isfinite(st.anchors[1]).all()  # the standing foot keeps its anchor


def test_a_foot_hidden_by_a_nearer_leg_keeps_its_anchor():
    st = stance.Stance(up=np.array([0.0, -1.0, 0.0]))
    for t in range(4):
        P, d = _body(_swing(0))
        st.update(P, t * DT, d, K)
    assert np.isfinite(st.anchors).all()
    (u0, u1, v0, v1), ref = st._snap[1]
    hidden = d.copy()
    hidden[v0:v1, u0:u1] = np.where(ref > 0, ref - 0.3, 2.0)  # something passes in front of the left foot
    assert not st.left(1, hidden)
    gone = d.copy()
    gone[v0:v1, u0:u1] = 0.0  # the left foot's place is empty now
    assert st.left(1, gone)
    st.update(P, 4 * DT, gone, K)
    assert not np.isfinite(st.anchors[1]).any() and np.isfinite(st.anchors[0]).all()


def test_a_swinging_foot_is_not_anchored_and_a_raised_one_neither():
    st = stance.Stance(up=np.array([0.0, -1.0, 0.0]))
    for t in range(4, 10):  # the right leg swings from the first frame seen
        P, d = _body(_swing(t))
        st.update(P, t * DT, d, K)
    assert not np.isfinite(st.anchors[0]).any() and np.isfinite(st.anchors[1]).all()
    st = stance.Stance(up=np.array([0.0, -1.0, 0.0]))
    x = sk.rest_state(tz=2.6, ty=0.1)
    st.update(sk.forward_kinematics(x[None], DIMS)[0], 0.0, _body(x)[1], K)  # the floor level: standing
    x[sk.DOF["rhip_x"]] = -1.0  # then the right knee raised and held still, the foot ~25 cm up
    x[sk.DOF["rknee_x"]] = 1.0
    for t in range(1, 6):
        P, d = _body(x)
        st.update(P, t * DT, d, K)
    assert not np.isfinite(st.anchors[0]).any() and np.isfinite(st.anchors[1]).all()


def test_prior_weights_and_residuals():
    st = stance.Stance(cap=0.08)
    x = sk.rest_state(tz=2.6)
    P = sk.forward_kinematics(x[None], DIMS)[0]
    X = np.repeat(x[None], 3, axis=0)
    X[1, 0] += 0.04  # the whole body 4 cm to the side: both ankles 4 cm from their anchors
    X[2, 0] += 0.5  # 50 cm: saturated
    assert not st.active and np.all(st.log_weight(X, DIMS, 1.0, 100.0) == 0.0)
    st.anchors = P[stance.ANKLES].copy()
    lw = st.log_weight(X, DIMS, 1.0, 100.0)
    np.testing.assert_allclose(lw, -np.log(100.0) * np.array([0.0, 2 * 0.5**2, 2 * 1.0]), atol=1e-9)
    r = st.residuals(X, DIMS, 2.0)
    np.testing.assert_allclose(r[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(r[1], [0.08, 0, 0, 0.08, 0, 0], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(r[2, :3]), 2.0 * 0.08, atol=1e-9)  # capped
    st.keep_near(sk.forward_kinematics(X[2:3], DIMS)[0])  # a pose whose feet left: anchors dropped
    assert not st.active


def test_refinement_minimises_the_prior_beside_the_depth():
    x_true = sk.rest_state(tz=2.6, ty=0.1)
    P, d = _body(x_true)
    cloud = cues.cloud_points((d * 1000).astype(np.uint16), K, None, 160)
    obs = cues.Observation(d, np.zeros((120, 160), np.float32), 4, np.full((5, 3), np.nan), K, None, cloud)
    samples = sk.bone_samples(DIMS, tuple(range(sk.NB)))
    x0 = x_true.copy()
    x0[sk.DOF["rhip_x"]] = -0.35  # the estimate's right leg forward
    st = stance.Stance()
    st.anchors = np.array([P[sk.PT["RA"]], [np.nan] * 3])  # the right foot stood where the depth shows it
    plain = refine.refine(x0, DIMS, obs, samples, iters=3)
    held = refine.refine(x0, DIMS, obs, samples, iters=3, extra=lambda X: st.residuals(X, DIMS, 3.0))
    ankle = lambda x: sk.forward_kinematics(x[None], DIMS)[0, sk.PT["RA"]]  # noqa: E731
    e_plain = np.linalg.norm(ankle(plain) - P[sk.PT["RA"]])
    e_held = np.linalg.norm(ankle(held) - P[sk.PT["RA"]])
    assert e_held < 0.5 * e_plain, (e_held, e_plain)


def test_thesis_configuration_has_no_stance_prior():
    assert pfm.PFConfig().thesis().stance == 0.0
    assert pfm.ParticleFilter(DIMS, pfm.PFConfig(), np.random.default_rng(0)).stance is None
    f = pfm.ParticleFilter(DIMS, replace(pfm.PFConfig(), stance=1.0), np.random.default_rng(0))
    assert isinstance(f.stance, stance.Stance)


def test_tracking_with_the_prior_holds_the_standing_foot():
    """Through the runner (floor from the background, stamps in seconds): one leg swings forward
    and back while the other stands; the standing foot is anchored and stays put."""
    T = 20
    X = np.array([sk.rest_state(tz=2.6, ty=0.1)] * T)
    X[:, sk.DOF["rhip_x"]] = -0.6 * np.sin(np.linspace(0, np.pi, T)) * (np.arange(T) >= 4)
    X[:, sk.DOF["rknee_x"]] = 0.05 + 0.5 * np.sin(np.linspace(0, np.pi, T)) * (np.arange(T) >= 4)
    P = sk.forward_kinematics(X, DIMS)
    bg, _ = _floor_image(1.06, 0.0, wall_m=4.0)  # level: the feet (bottom at y = 1.05 m) stand on it
    frames = []
    for t in range(T):
        body = render.render(P[t], wall_mm=9000, noise_mm=2.0, rng=np.random.default_rng(t))
        img = np.where(body < 9000, body, bg).astype(np.uint16)
        frames.append(Frame("depth", t, t * 33_333_333, t * 33_333_333, "16UC1", img))
    gt = {t: P[t, sk.EVAL_INDEX] for t in range(T)}
    inp = inputs.Inputs(Path("."), K, np.zeros(5), DIMS, bg, gt, T, "test", "test")
    cfg = replace(pfm.PFConfig(particles=(120, 40, 40, 20, 20, 40, 40, 20, 20)), stance=1.0)
    seen = []
    orig = stance.Stance.update

    def spy(self, P_, t_s, depth_m, K_):  # records what the runner hands over (no behaviour change)
        orig(self, P_, t_s, depth_m, K_)
        seen.append((t_s, self.anchors.copy(), None if self.up is None else self.up.copy()))

    stance.Stance.update = spy
    try:
        res = runner.track(inp, frames, runner.TrackOptions(pf=cfg, seed=1))
    finally:
        stance.Stance.update = orig
    assert len(seen) == T and seen[1][0] - seen[0][0] == pytest.approx(DT, abs=1e-6)
    assert seen[0][2] is not None and seen[0][2][1] < -0.9  # up from the floor of the background
    la = sk.EVAL_JOINTS.index("LA")
    assert all(np.isfinite(a[1]).all() for _, a, _ in seen[6:])  # the standing left foot anchored
    err = np.linalg.norm(res.joints[:, la] - P[:, sk.PT["LA"]], axis=1)
    assert err.max() < 0.05, err


def test_stance_flag_reaches_the_filter(tmp_path, capsys):
    import json

    import sessions

    from kinlab.__main__ import main

    s = sessions.make(tmp_path / "S1_M01_T1", T=4)
    main(["track", str(s), "--particles", "60", "--no-video", "--json"])
    assert json.loads((s / "report/metrics.json").read_text())["config"]["stance"] == 0.0  # off by default
    main(["track", str(s), "--particles", "60", "--no-video", "--json", "--stance", "--force"])
    assert json.loads((s / "report/metrics.json").read_text())["config"]["stance"] == 1.0
    capsys.readouterr()
