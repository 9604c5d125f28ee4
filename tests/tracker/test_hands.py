"""Scored hand candidates (tracker/hands.py, the detector's ``hand_source="scored"``).

Oracles: hand-built trees with hand-computed scores; a hand-worked selection; scikit-learn's own
predictions of the model the training script fits (the script checks its export against them and
the test checks the written file again); fault injection on the model file; a real recording
(UTD-MHAD a1_s1, Kinect v1) scored with a model fitted on the *other* subject's sequences only.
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

from tracker import detect as dt  # noqa: E402
from tracker import hands  # noqa: E402
from tracker import skeleton as sk  # noqa: E402
from tracker.errors import TrackerError  # noqa: E402

SUP = np.c_[np.zeros((5, 2)), np.asarray(sk.default_dims().suppression)[sk.ENDPOINT_INDEX]]
NF = len(hands.FEATURES)


def _stump_scorer(threshold_score: float = 0.5) -> hands.Scorer:
    # tree 0: x[0] <= 10 ? -1 : (x[4] <= 50 ? 0.5 : 2); tree 1: a leaf of 0.25; baseline -0.5
    return hands.Scorer(
        feature=np.array([0, -1, 4, -1, -1, -1], np.int32),
        threshold=np.array([10.0, 0, 50.0, 0, 0, 0]),
        left=np.array([1, 0, 3, 0, 0, 0], np.int32),
        right=np.array([2, 0, 4, 0, 0, 0], np.int32),
        value=np.array([0, -1.0, 0, 0.5, 2.0, 0.25]),
        roots=np.array([0, 5], np.int32),
        baseline=-0.5,
        threshold_score=threshold_score,
    )


def test_scorer_walks_the_trees():
    X = np.zeros((4, NF))
    X[:, 0] = [5, 10, 11, 30]
    X[:, 4] = [99, 99, 50, 51]
    raw = -0.5 + 0.25 + np.array([-1.0, -1.0, 0.5, 2.0])
    np.testing.assert_allclose(_stump_scorer().score(X), 1 / (1 + np.exp(-raw)))


def test_scorer_file_round_trip_and_damage(tmp_path):
    s = _stump_scorer(0.4)
    s.save(tmp_path / "s.npz")
    g = hands.Scorer.load(tmp_path / "s.npz")
    X = np.random.default_rng(0).uniform(0, 100, (20, NF))
    np.testing.assert_array_equal(s.score(X), g.score(X))
    assert g.threshold_score == 0.4
    bad = tmp_path / "hand_scorer.npz"
    bad.write_bytes((tmp_path / "s.npz").read_bytes()[:200])  # truncated
    with pytest.raises(TrackerError, match=r"hand_scorer\.npz.*cannot be read.*train_hand_scorer"):
        hands.Scorer.load(bad)
    np.savez(bad, feature=np.zeros(3))  # another file
    with pytest.raises(TrackerError, match="cannot be read"):
        hands.Scorer.load(bad)
    broken = hands.Scorer(**{**s.__dict__, "left": np.array([1, 0, 9, 0, 0, 0], np.int32)})  # child out of range
    broken.save(bad)
    with pytest.raises(TrackerError, match="inconsistent tree arrays"):
        hands.Scorer.load(bad)
    other = hands.Scorer(**{**s.__dict__, "features": ("a",) * NF})
    other.save(bad)
    with pytest.raises(TrackerError, match="features"):
        hands.Scorer.load(bad)


def test_shipped_scorer_loads():
    s = hands.load_scorer()
    assert 0.0 < s.threshold_score < 1.0 and len(s.roots) > 10
    assert "UTD-MHAD" in s.about
    assert hands.MODEL_PATH.stat().st_size < 1e6


def test_select_best_two_apart():
    pos = np.array([[0, 0, 2.0], [0.05, 0, 2.0], [0.5, 0, 2.0], [-0.5, 0, 2.0]])
    score = np.array([0.9, 0.8, 0.3, 0.7])
    np.testing.assert_array_equal(hands.select(pos, score, 0.5, 0.12), [0, 3])  # 1 is the same part as 0
    np.testing.assert_array_equal(hands.select(pos, score, 0.75, 0.12), [0])
    np.testing.assert_array_equal(hands.select(pos, score, 0.95, 0.12), np.zeros(0, np.int64))
    np.testing.assert_array_equal(hands.select(pos, score, 0.0, 0.12, n=3), [0, 3, 2])


def test_hand_source_message_names_scored():
    with pytest.raises(TrackerError, match="'scored'"):
        dt.detect(np.zeros((240, 320), np.uint16), np.eye(3), None, cfg=dt.DetectConfig(hand_source="fist"))


def test_no_body_no_candidates():
    P, X = hands.frame_candidates(
        np.zeros((240, 320), np.uint16), np.eye(3), 2, np.zeros(3), np.zeros((0, 3)), dt.DetectConfig()
    )
    assert P.shape == (0, 3) and X.shape == (0, NF)


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_held_out_subject_real_kinect(shared_file, tmp_path):
    """Fit on UTD-MHAD subject 2 (actions 1–9, the training script end to end), detect on subject 1's
    a1 (never seen): the script's export agrees with scikit-learn, and the scored hands meet the
    issue's rule on this sequence (recall ≥ 0.8 at precision ≥ 0.9, 20 cm, class rule)."""
    pytest.importorskip("sklearn")
    depth_file = shared_file("utd_mhad/a1_s1_t1_depth.mat")
    shared_file("utd_mhad/a1_s1_t1_skeleton.mat")
    for a in range(1, 10):
        shared_file(f"utd_mhad/a{a}_s2_t1_depth.mat")
        shared_file(f"utd_mhad/a{a}_s2_t1_skeleton.mat")
    out = tmp_path / "hs.npz"
    cmd = [sys.executable, str(ROOT / "scripts" / "train_hand_scorer.py"), "--data", str(depth_file.parent)]
    cmd += ["--subjects", "2", "--actions", "1-9", "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "out-of-fold hand P" in p.stdout
    s = hands.Scorer.load(out)
    assert "subjects 2 actions 1-9" in s.about
    import utd_load

    depth, cam = utd_load.load(depth_file.parent, 1, 1)
    ref = utd_load.reference_parts(cam)
    vis = utd_load.in_view(ref)
    cfg = dt.DetectConfig(hand_source="scored", hand_model=str(out))
    prev = np.full((5, 3), np.nan)
    hit, ok = [], []
    for t in range(len(depth)):
        r = dt.detect(depth[t], utd_load.K, None, prev, cfg=cfg)
        prev = np.where(np.isfinite(r.endpoints), r.endpoints, prev)
        E = r.endpoints + SUP
        for j in (1, 2):
            if vis[t, j]:
                hit.append(
                    min(np.linalg.norm(E[i] - ref[t, j]) if np.all(np.isfinite(E[i])) else 9 for i in (1, 2)) <= 0.2
                )
            if np.all(np.isfinite(E[j])):
                ok.append(min((np.linalg.norm(E[j] - ref[t, i]) for i in (1, 2) if vis[t, i]), default=9) <= 0.2)
    assert np.mean(hit) >= 0.8 and np.mean(ok) >= 0.9, (np.mean(hit), np.mean(ok))


def test_bad_training_arguments_are_clear(tmp_path):
    cmd = [sys.executable, str(ROOT / "scripts" / "train_hand_scorer.py"), "--data", str(tmp_path / "nowhere")]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "nowhere" in p.stderr and "not found" in p.stderr and "Traceback" not in p.stderr
    cmd = [sys.executable, str(ROOT / "scripts" / "train_hand_scorer.py"), "--data", str(tmp_path), "--folds", "1"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "--folds 1" in p.stderr and "Traceback" not in p.stderr


def _ep(rh, lh):
    E = np.full((5, 3), np.nan)
    E[0] = [0.0, -0.6, 2.5]  # head: never touched
    if rh is not None:
        E[1] = rh
    if lh is not None:
        E[2] = lh
    return E


def test_gate_assigns_hands_to_the_nearer_predicted_hand():
    pred = _ep([-0.3, 0.0, 2.5], [0.3, 0.0, 2.5])
    # the detector labelled them the other way round: the tracker's state decides
    g = hands.gate_to_track(_ep([0.32, 0.0, 2.5], [-0.25, 0.05, 2.5]), pred, 0.3)
    np.testing.assert_allclose(g[1], [-0.25, 0.05, 2.5])
    np.testing.assert_allclose(g[2], [0.32, 0.0, 2.5])
    np.testing.assert_array_equal(g[0], _ep(None, None)[0])
    # one hand 40 cm from both predicted hands: left out; the other kept in its nearer slot
    g = hands.gate_to_track(_ep([0.0, 0.4, 2.5], [0.28, 0.02, 2.5]), pred, 0.3)
    assert np.isnan(g[1]).all()
    np.testing.assert_allclose(g[2], [0.28, 0.02, 2.5])
    # the dead zone: a hand 2 cm from its predicted hand says nothing the tracker does not know
    g = hands.gate_to_track(_ep([-0.3, 0.02, 2.5], [0.3, 0.2, 2.5]), pred, 0.3, 0.15)
    assert np.isnan(g[1]).all()
    np.testing.assert_allclose(g[2], [0.3, 0.2, 2.5])
    # an unknown predicted hand takes nothing; gate 0 leaves the detections as they are
    pred_r = _ep([-0.3, 0.0, 2.5], None)
    g = hands.gate_to_track(_ep([0.3, 0.0, 2.5], None), pred_r, 0.3)
    assert np.isnan(g[1:3]).all()
    E = _ep([0.0, 0.4, 2.5], None)
    assert hands.gate_to_track(E, pred, 0.0) is E


def test_arm_hypotheses_reach_a_far_hand():
    dims = sk.default_dims()
    x = sk.rest_state(tz=2.5)
    P = sk.forward_kinematics(x[None], dims)[0]
    pred = P[sk.ENDPOINT_INDEX]
    rng = np.random.default_rng(0)
    # a hand near a predicted hand gives no hypothesis
    near = pred.copy()
    near[1] += [0.05, 0.0, 0.0]
    assert hands.arm_hypotheses(x, near, pred, dims, rng, 0.15) == []
    # a hand raised in front of the right shoulder: both arms reach for it in turn
    rs = P[sk.PT["RS"]]
    target = rs + np.array([0.0, -0.2, -0.4])
    E = np.full((5, 3), np.nan)
    E[1] = target
    hyps = hands.arm_hypotheses(x, E, pred, dims, rng, 0.15)
    assert len(hyps) == 2
    # the wrist one hand length from the detected hand toward the shoulder (oracle: that point by hand)
    sup = np.asarray(dims.suppression)
    c = target + np.array([0.0, 0.0, sup[sk.PT["RHd"]]])
    lb = np.linalg.norm(P[sk.PT["RHd"]] - P[sk.PT["RW"]])
    wrist = c + lb * (rs - c) / np.linalg.norm(rs - c)
    for h, w in ((hyps[0], "RW"), (hyps[1], "LW")):
        Q = sk.forward_kinematics(h[None], dims)[0]
        if w == "RW":
            assert np.linalg.norm(Q[sk.PT["RW"]] - wrist) < 0.02, np.linalg.norm(Q[sk.PT["RW"]] - wrist)
        else:  # the left arm reaches across toward the same hand (or as far as it can)
            ls = P[sk.PT["LS"]]
            assert np.linalg.norm(Q[sk.PT["LW"]] - target) < np.linalg.norm(P[sk.PT["LW"]] - target) - 0.2
            assert np.linalg.norm(Q[sk.PT["LS"]] - ls) < 1e-9
    # only the right arm's angles moved in the first hypothesis
    assert np.allclose(hyps[0][:6], x[:6])


@pytest.mark.slow
def test_tracker_with_scored_hands_on_real_depth(shared_file, tmp_path):
    """The tracker's use of scored hands (tracker/runner.py: the gate, the dead zone, the arm
    hypotheses) end to end on real Kinect v1 depth (UTD-MHAD a3 'wave', subject 1, imported with
    ``kinlab import``): it must beat holding its own first-frame pose, overall and on the moving
    joints, as the shape hands must (test_track_imported)."""
    from tracker import track_session

    mat = shared_file("utd_mhad/a3_s1_t1_depth.mat")
    shared_file("utd_mhad/a3_s1_t1_skeleton.mat")
    out = tmp_path / "utd"
    r = subprocess.run(
        [sys.executable, "-m", "kinlab", "import", "utd-mhad", str(mat), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    s = out if (out / "capture.mcap").is_file() else next(p for p in out.iterdir() if (p / "capture.mcap").is_file())
    doc = track_session.run(s, video=False, progress=False, detect_overrides={"hand_source": "scored"})
    assert doc["oae"] < doc["oae_still"] and doc["oae_moving"] < doc["oae_still_moving"], doc
    assert doc["oae"] < 0.09
