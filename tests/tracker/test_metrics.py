"""§4.2.4 metrics: AE, JAE, OAE by hand-computed values; NaN ground truth excluded and counted."""

from __future__ import annotations

import numpy as np
import pytest

from tracker import metrics


def test_definitions_on_a_hand_made_case():
    T, J = 3, 14
    gt = np.zeros((T, J, 3))
    est = np.zeros((T, J, 3))
    est[:, :, 0] = 0.02  # 2 cm everywhere
    est[1, 5, 0] = 0.30  # one 30 cm miss
    s = metrics.score(est, gt)
    assert s.ae[0] == pytest.approx(0.02) and s.ae[1] == pytest.approx((13 * 0.02 + 0.30) / 14)
    assert s.jae[5] == pytest.approx((0.02 * 2 + 0.30) / 3) and s.jae[0] == pytest.approx(0.02)
    assert s.oae == pytest.approx((41 * 0.02 + 0.30) / 42)
    assert s.within_10cm == pytest.approx(41 / 42)
    assert s.n_scored == 42 and s.n_gt_missing == 0


def test_nan_ground_truth_is_excluded_and_counted():
    gt = np.zeros((4, 14, 3))
    est = np.full((4, 14, 3), 0.05)
    gt[2, 3] = np.nan
    gt[0] = np.nan  # a whole frame without ground truth
    est[3, 0] = np.nan  # a joint not estimated
    s = metrics.score(est, gt)
    assert s.n_gt_missing == 15 and s.n_untracked == 1
    assert s.n_scored == 56 - 16
    assert np.isnan(s.ae[0]) and np.isfinite(s.oae)
    assert s.oae == pytest.approx(np.sqrt(3) * 0.05)


def test_scores_round_trip():
    s = metrics.score(np.zeros((2, 14, 3)), np.full((2, 14, 3), 0.01))
    assert metrics.Scores.from_dict(s.to_dict()) == s


def test_plots_are_written(tmp_path):
    rng = np.random.default_rng(0)
    s = metrics.score(rng.normal(0, 0.05, (30, 14, 3)), np.zeros((30, 14, 3)))
    a = metrics.plot_jae(s, tmp_path / "jae.png")
    b = metrics.plot_ae(s, tmp_path / "ae.png", marks=np.arange(30) > 25)
    assert a.stat().st_size > 5000 and b.stat().st_size > 5000
