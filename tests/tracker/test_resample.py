"""Systematic resampling: offspring-count property, the round-off regression, log-sum-exp."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tracker import resample as rs


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=50), st.integers(0, 2**32 - 1))
def test_each_particle_gets_floor_or_ceil_of_N_W(ws, seed):
    w = np.array(ws) + 1e-9
    W = w / w.sum()
    N = W.size
    idx = rs.systematic(W, N, np.random.default_rng(seed))
    counts = np.bincount(idx, minlength=N)
    assert np.all(counts >= np.floor(N * W - 1e-9)) and np.all(counts <= np.ceil(N * W + 1e-9))


class _AlmostOne:
    def random(self):
        return 1.0 - 1e-16


def test_round_off_regression_uniform_just_below_one():
    W = np.array([0.1] * 10)  # cumsum ends at 0.9999999999999999
    idx = rs.systematic(W, 10, _AlmostOne())
    assert idx.max() == 9 and idx.min() == 0


def test_resample_to_another_count(rng):
    W = np.array([0.5, 0.25, 0.25])
    idx = rs.systematic(W, 8, rng)
    assert idx.shape == (8,) and np.bincount(idx, minlength=3).tolist() == [4, 2, 2]


def test_log_weights_far_below_float_range():
    lw = np.array([-1e5, -1e5 - np.log(3.0), -np.inf])
    W = rs.normalise_log(lw)
    np.testing.assert_allclose(W, [0.75, 0.25, 0.0])
    np.testing.assert_allclose(rs.normalise_log(np.full(4, -np.inf)), 0.25)
