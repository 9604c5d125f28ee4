"""The depth-consistency refinement's estimator (postproc/refine.py) on constructed residuals.

Oracles: an independent O(F²) path for the pairwise cost; synthetic residual cubes with a known
offset; and the two checks that keep a biased search from being applied with a small σ (the
halves of the trial, and the depth values alone against all states), each fed a cube built to
trip it. A virtual-lab trial of a fast motion (the case the checks exist for) is in
test_refine_virtual_fast.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from postproc.refine import MIN_HALF_FRAMES, NO_DEPTH, _pair_cost_columns, offset_grid, refine_from_residuals, v_tips


def _slow_pair(X: np.ndarray, c: float) -> np.ndarray:
    F, C = X.shape
    out = np.full((F, C), np.nan)
    for j in range(C):
        ok = np.isfinite(X[:, j])
        for i in np.nonzero(ok)[0]:
            o = ok.copy()
            o[i] = False
            if o.sum() == 0:
                continue
            out[i, j] = np.mean(np.minimum((X[o, j].astype(float) - float(X[i, j])) ** 2, c * c))
    return out


def test_pair_cost_equals_slow_path(rng: np.random.Generator) -> None:
    X = rng.normal(0, 12, (37, 23)).astype(np.float32)
    X[rng.random(X.shape) < 0.2] = np.nan
    X[rng.random(X.shape) < 0.15] = NO_DEPTH  # the hole state: equal to itself, far from everything else
    X[:, 3] = np.nan  # a column never seen
    X[:-1, 4] = np.nan  # a column seen once
    X[:, 5] = 7.0  # ties
    P, dens = _pair_cost_columns(X, 15.0)
    np.testing.assert_allclose(
        P, _slow_pair(X, 15.0), rtol=1e-7, atol=1e-3, equal_nan=True
    )  # NO_DEPTH² = 1e12 in the prefix sums
    # dens: the largest share of a column within c of one of its samples
    j = 5
    assert dens[j] == 1.0 and dens[3] == 0.0


def test_v_tip_recovers_the_centre(rng: np.random.Generator) -> None:
    g = np.arange(-200.0, 200.0 + 1e-9, 1.0) * 1e6
    for centre in rng.uniform(-120, 120, 6):
        x = np.abs(g / 1e6 - centre)
        # a V with a rounded bottom (±5 ms) that saturates at ±80 ms, plus noise
        y = 60 + 0.4 * np.minimum(np.sqrt(x**2 + 25.0), 80.0) + rng.normal(0, 0.3, g.size)
        assert abs(v_tips(g, y)[0] / 1e6 - centre) < 0.3
    assert np.isnan(v_tips(g, -np.abs(g / 1e6))[0])  # a Λ is no minimum
    assert np.isnan(v_tips(g, np.full(g.size, 5.0))[0])  # nor is a flat cost


def _cube(
    rng: np.random.Generator,
    F: int,
    true_ms: np.ndarray,
    hole_markers: int,
    depth_markers: int,
    hole_true_ms: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Residual cube (F, G, K) of markers moving at random speeds: a *depth* marker's residual is its bias
    plus ``v_z·(δ − δ*)`` plus noise; a *hole* marker sits on a pixel without depth while within
    ``2 + |v|·|δ − δ*| < 6`` mm of its true place, on varying background depth beyond. ``true_ms`` (F,)
    is the true offset per frame; the hole markers' own may differ (``hole_true_ms``: a biased cue)."""
    g = np.arange(-200.0, 200.0 + 1e-9, 1.0)
    K = hole_markers + depth_markers
    r = np.empty((F, g.size, K), np.float32)
    for k in range(K):
        v = rng.uniform(0.3, 2.5, F) * rng.choice([-1, 1], F)  # mm/ms, one speed per frame
        d = g[None, :] - (true_ms[:, None] if k >= hole_markers or hole_true_ms is None else hole_true_ms)
        if k < hole_markers:
            miss = np.abs(v[:, None] * d) > 6.0
            r[:, :, k] = np.where(miss, rng.uniform(200, 900, (F, g.size)), NO_DEPTH)
        else:
            r[:, :, k] = 8.0 + v[:, None] * d + rng.normal(0, 3.0, (F, g.size))
    return r, g * 1e6


def _refine_cube(r: np.ndarray, grid: np.ndarray, rng: np.random.Generator):
    """The estimator on a given residual cube (refine_offset = ``residuals`` — tested through the real
    calibration in test_postproc_clock.py and the virtual-lab tests — then this)."""
    np.testing.assert_array_equal(grid, offset_grid(0.2))  # the cubes are built on refine_offset's own grid
    return refine_from_residuals(r, grid, rng, search_s=0.2, n_boot=60)


def test_consistent_cube_is_found_with_small_sigma(rng: np.random.Generator) -> None:
    F = 120
    r, grid = _cube(rng, F, np.full(F, -13.0), 4, 8)
    ref = _refine_cube(r, grid, rng)
    assert abs(ref.offset_ns / 1e6 - 13.0) < 0.5, ref.offset_ns  # offset = minus the best δ
    assert ref.sigma_boot_ns < 0.5e6 and not ref.at_edge
    from postproc.refine import MODEL_SIGMA_MS

    assert MODEL_SIGMA_MS * 1e6 <= ref.sigma_ns < MODEL_SIGMA_MS * 1e6 + 0.5e6  # the checks agree: σ ≈ the model floor
    assert ref.n_markers == 12


def test_halves_that_disagree_give_a_large_sigma(rng: np.random.Generator) -> None:
    """The first half of the trial says +4 ms, the second −4 ms: whatever the search returns, σ must
    cover it (it is far from both halves' own offsets)."""
    F = 120
    true = np.where(np.arange(F) < F // 2, -4.0, 4.0)
    r, grid = _cube(rng, F, true, 4, 8)
    ref = _refine_cube(r, grid, rng)
    h = np.array(ref.halves_offset_ns) / 1e6
    assert abs(h[0] - 4.0) < 1.0 and abs(h[1] + 4.0) < 1.0, h
    assert ref.sigma_ns > 3.5e6, ref.sigma_ns  # ≥ half the disagreement


def test_biased_hole_cue_gives_a_large_sigma(rng: np.random.Generator) -> None:
    """The markers on holes say δ = −20 ms, those on depth −12 ms (as a projector shadow on one side of a
    limb can bias the hole state): the search alone lands between them with a small bootstrap σ; the
    depth-only check must make σ cover the error (and keep it from being applied)."""
    F = 120
    r, grid = _cube(rng, F, np.full(F, -12.0), 8, 6, hole_true_ms=-20.0)
    ref = _refine_cube(r, grid, rng)
    err = ref.offset_ns / 1e6 - 12.0
    assert abs(ref.depth_only_offset_ns / 1e6 - 12.0) < 1.0
    assert abs(err) > 1.5  # the biased cue pulls the joint search: the case the check is for
    assert ref.sigma_boot_ns < abs(err) * 1e6  # the bootstrap alone is confidently wrong
    # σ takes half the two cues' disagreement: it covers the error within 2σ, and is too large to apply
    assert abs(err) * 1e6 <= 2.2 * ref.sigma_ns and ref.sigma_ns > 2e6, (err, ref.sigma_ns)


def test_too_few_frames_are_undetermined(rng: np.random.Generator) -> None:
    r, grid = _cube(rng, 12, np.full(12, -5.0), 2, 3)
    ref = _refine_cube(r, grid, rng)
    assert 12 < 2 * MIN_HALF_FRAMES
    # no halves to compare: σ = inf, never applied (the gate is σ ≤ 5 ms, with a warning above 2 ms:
    # postproc.groundtruth.Options refine_max_sigma_ms / refine_warn_sigma_ms)
    assert ref.sigma_ns == np.inf and ref.n_frames == 12


def test_no_bootstrap_gives_an_infinite_sigma(rng: np.random.Generator) -> None:
    """Without a bootstrap (n_boot = 0) σ_boot is NaN and σ lacks its main part: undetermined (inf), not NaN."""
    F = 60
    r, grid = _cube(rng, F, np.full(F, -13.0), 4, 8)
    ref = refine_from_residuals(r, grid, rng, n_boot=0)
    assert np.isnan(ref.sigma_boot_ns) and ref.sigma_ns == np.inf
    assert abs(ref.offset_ns / 1e6 - 13.0) < 0.5  # the estimate itself is still made


def test_refine_from_residuals_refuses_another_grid(rng: np.random.Generator) -> None:
    """v_tips counts grid points (9-point smoothing, window point counts): only the 1 ms grid is valid."""
    r, _ = _cube(rng, 30, np.full(30, -5.0), 2, 3)
    g2 = np.arange(-200.0, 200.0 + 1e-9, 2.0) * 1e6
    with pytest.raises(ValueError, match="step 1 ms"):
        refine_from_residuals(r[:, ::2], g2, rng)
    with pytest.raises(ValueError, match="do not match"):
        refine_from_residuals(r[:, :-1], offset_grid(0.2), rng)
