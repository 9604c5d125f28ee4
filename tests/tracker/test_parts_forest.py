"""Body-part forest (tracker/parts_forest.py) and its hands in the detector.

Oracles: an independent NumPy evaluation of the stored trees (classify_slow); hand-computed
weighted means for the hand proposals; the virtual lab's own hand primitives on held-out renders
(subject S5, never trained on); the Kinect SDK skeleton of a real recording (UTD-MHAD a1_s1);
fault injection on the model file; the training script itself, small, end to end.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "scripts"))
import render  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import parts_forest as pfo  # noqa: E402
from tracker import skeleton as sk  # noqa: E402
from tracker.errors import TrackerError  # noqa: E402

SUP = np.c_[np.zeros((5, 2)), np.asarray(sk.default_dims().suppression)[sk.ENDPOINT_INDEX]]


def _half_presegmented(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = render.render(P)
    d = np.where(d < 3950, d, 0).astype(np.uint16)
    K2 = render.K.copy()
    K2[:2] /= 2.0
    return np.ascontiguousarray(d[::2, ::2]), K2


def test_classify_matches_numpy_path():
    """numba tree walk with on-the-fly features == all features first, trees vectorised (NumPy)."""
    X = sk.rest_state(tz=2.8, ty=0.1)
    X[sk.DOF["rsho_z"]] = 1.2
    d, K = _half_presegmented(sk.forward_kinematics(X[None], sk.default_dims())[0])
    mask, dfg = dt.foreground(d, None)
    vv, uu = np.nonzero(mask)
    sel = np.arange(0, vv.size, 3)
    f = pfo.default_forest()
    fast = pfo.classify(dfg, uu[sel], vv[sel], K, f)
    slow = pfo.classify_slow(dfg, uu[sel], vv[sel], K, f)
    np.testing.assert_allclose(fast, slow, atol=1e-5)
    np.testing.assert_allclose(fast.sum(axis=1), 1.0, atol=0.02)  # distributions (uint8 leaves)


def test_forest_file_round_trip(tmp_path):
    f = pfo.default_forest()
    f.save(tmp_path / "f.npz")
    g = pfo.Forest.load(tmp_path / "f.npz")
    for name in ("offsets", "feature", "left", "right", "roots"):
        np.testing.assert_array_equal(getattr(f, name), getattr(g, name))
    np.testing.assert_allclose(f.threshold, g.threshold, atol=0.5)  # float16 of integer mm thresholds (≤1500)
    np.testing.assert_allclose(f.prob, g.prob, atol=1 / 255)
    assert g.classes == pfo.CLASSES
    assert pfo.MODEL_PATH.stat().st_size < 5e6


def test_damaged_model_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "parts_forest.npz"
    bad.write_bytes(pfo.MODEL_PATH.read_bytes()[:1000])  # truncated
    with pytest.raises(TrackerError, match=r"parts_forest\.npz.*cannot be read.*train_parts_forest"):
        pfo.Forest.load(bad)
    np.savez(bad, offsets=np.zeros((1, 4)))  # a different file
    with pytest.raises(TrackerError, match="cannot be read"):
        pfo.Forest.load(bad)
    with pytest.raises(TrackerError, match="hand_source 'fist'"):
        dt.detect(np.zeros((240, 320), np.uint16), render.K, None, cfg=dt.DetectConfig(hand_source="fist"))


def test_hand_proposals_are_weighted_cluster_means():
    rng = np.random.default_rng(0)
    a = rng.normal([0.3, 0.2, 2.8], 0.01, (30, 3))
    b = rng.normal([-0.3, 0.1, 2.9], 0.01, (10, 3))
    noise = rng.normal([0.0, -0.5, 2.8], 0.01, (20, 3))
    P = np.vstack([a, b, noise])
    p = np.r_[rng.uniform(0.5, 1.0, 30), rng.uniform(0.5, 1.0, 10), np.full(20, 0.2)]
    area = np.full(60, 1.0)  # cm² per pixel
    pos, conf, cnt = pfo.hand_proposals(P, p, area, p_min=0.4, precision_m=0.10, min_cm2=2.0)
    assert len(pos) == 2 and list(cnt) == [30, 10]  # below p_min: no hand pixels
    np.testing.assert_allclose(pos[0], (a * p[:30, None]).sum(0) / p[:30].sum())
    np.testing.assert_allclose(conf, [p[:30].sum(), p[30:40].sum()])
    pos, conf, _ = pfo.hand_proposals(P, p, area, 0.4, 0.10, min_cm2=p[30:40].sum() + 0.01)
    assert len(pos) == 1  # the small cluster is below the minimum area


@pytest.fixture(scope="module")
def lab_s5():
    import train_parts_forest as tpf

    return tpf, tpf.Renderer("S5", seed=99)  # S5: held out of the shipped forest's training


@pytest.mark.parametrize(
    "arms",
    [
        dict(r_sh_abd=3.0, l_sh_abd=3.0, r_el=5.0, l_el=5.0),  # hanging, touching the thighs
        dict(r_sh_flex=90.0, l_sh_flex=20.0, l_sh_abd=5.0, r_el=10.0, l_el=30.0),  # one reaching forward
        dict(r_sh_abd=95.0, l_sh_abd=8.0, r_el=5.0),  # one raised sideways
    ],
)
def test_virtual_lab_hands_held_out_subject(lab_s5, arms):
    """Labelled held-out renders: the detector's two hands lie within 15 cm of the true hands."""
    from labsim.motions import CH, INIT

    tpf, r = lab_s5
    ch = np.zeros(len(CH))
    for k, v in {**INIT, **arms}.items():
        ch[CH[k]] = v
    depth, lab, H = r.frame(ch, np.array([0.05, 0.1, 0.0]), 0.0, np.random.default_rng(3))
    det = dt.detect(depth, r.K, r.bg, cfg=dt.DetectConfig(hand_source="both"))
    E = det.endpoints[1:3] + SUP[1:3]
    assert np.all(np.isfinite(E)), E
    D = np.linalg.norm(E[:, None] - H[None], axis=2)
    assert D[0, 0] < 0.15 and D[1, 1] < 0.15, D  # right hand = subject's right (identities too)
    mask, dfg = dt.foreground(depth, r.bg)
    vv, uu = np.nonzero(mask[::2, ::2])
    lbl = np.argmax(pfo.classify(dfg, uu * 2, vv * 2, r.K, pfo.default_forest()), axis=1)
    assert np.mean(lbl == lab[vv * 2, uu * 2]) > 0.75  # per-pixel accuracy on the held-out subject


def test_real_kinect_hands_at_the_side(shared_file):
    """UTD-MHAD a1_s1 (real Kinect v1; the resting left hand hangs at the thigh): hands by the 20 cm rule."""
    depth_file = shared_file("utd_mhad/a1_s1_t1_depth.mat")
    shared_file("utd_mhad/a1_s1_t1_skeleton.mat")
    import utd_load

    depth, cam = utd_load.load(depth_file.parent, 1, 1)
    ref = utd_load.reference_parts(cam)
    vis = utd_load.in_view(ref)
    prev = np.full((5, 3), np.nan)
    hit, ok = [], []
    for t in range(len(depth)):
        r = dt.detect(depth[t], utd_load.K, None, prev, cfg=dt.DetectConfig(hand_source="both"))
        prev = np.where(np.isfinite(r.endpoints), r.endpoints, prev)
        E = r.endpoints + SUP
        for j in (1, 2):
            if vis[t, j]:
                hit.append(
                    min(np.linalg.norm(E[i] - ref[t, j]) if np.all(np.isfinite(E[i])) else 9 for i in (1, 2)) <= 0.2
                )
            if np.all(np.isfinite(E[j])):
                ok.append(min(np.linalg.norm(E[j] - ref[t, i]) for i in (1, 2)) <= 0.2)
    # the target: hands recall ≥ 0.8 at precision ≥ 0.9
    assert np.mean(hit) >= 0.8 and np.mean(ok) >= 0.9, (np.mean(hit), np.mean(ok))


def test_training_script_end_to_end(tmp_path):
    """scripts/train_parts_forest.py, tiny: renders, trains, writes a forest the tracker loads."""
    out = tmp_path / "f.npz"
    cmd = [sys.executable, str(ROOT / "scripts" / "train_parts_forest.py"), "--out", str(out)]
    cmd += [
        "--frames",
        "1",
        "--trees",
        "1",
        "--depth",
        "6",
        "--features",
        "40",
        "--train",
        "S2",
        "--val",
        "",
        "--motions",
        "M01,M05",
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    f = pfo.Forest.load(out)
    assert f.offsets.shape == (40, 4) and len(f.roots) == 1
    d, K = _half_presegmented(sk.forward_kinematics(sk.rest_state(tz=2.8, ty=0.1)[None], sk.default_dims())[0])
    mask, dfg = dt.foreground(d, None)
    vv, uu = np.nonzero(mask)
    assert pfo.classify(dfg, uu, vv, K, f).shape == (vv.size, len(pfo.CLASSES))


def test_both_keeps_shape_hands_when_the_forest_finds_none():
    """hand_source="both": with no forest hand and no other candidate the shape hands are kept (was a crash)."""
    C = np.array([[0.3, 0.1, 2.8], [-0.3, 0.1, 2.8]])
    px = np.array([[200.0, 130.0], [120.0, 130.0]])
    cls = np.array([1, 1])
    empty = np.zeros((240, 320), np.uint16)  # no body pixels: no forest hands
    out = pfo.merge_forest_hands(empty, render.K, 2, dt.DetectConfig(hand_source="both"), None, C, px, cls)
    np.testing.assert_array_equal(out[0], C)
    np.testing.assert_array_equal(out[2], [1, 1])
    out = pfo.merge_forest_hands(empty, render.K, 2, dt.DetectConfig(hand_source="forest"), None, C, px, cls)
    assert len(out[0]) == 0  # "forest": the shape hands are dropped
