"""The gap fill's fast paths against the slow ones they replaced (issue 15 item 5): the donor groups' rotations by
Horn's quaternion in a numba loop vs the batched-SVD Kabsch/Umeyama, the spline by cached linear weights vs scipy's
CubicSpline on the samples, and a whole trial's cleaning (every gap, every method the policy tries) both ways."""

from __future__ import annotations

import numpy as np
import pytest
from postproc_synth import body_motion
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from postproc.clean import clean
from postproc.gapfill import rigidfit, spline
from postproc.markers import MarkerData
from postproc.markerset import THESIS26


def kabsch_svd(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Slow path (the former implementation): weighted Kabsch by a batched 3×3 SVD with the det correction."""
    w = np.ones(src.shape[0]) if w is None else np.asarray(w, dtype=np.float64)
    w = w / w.sum()
    cs = w @ src
    cd = np.tensordot(dst, w, axes=([1], [0]))
    H = (w[:, None] * (src - cs)).T @ (dst - cd[:, None, :])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    V = np.swapaxes(Vt, 1, 2).copy()
    V[:, :, 2] *= d[:, None]
    R = V @ np.swapaxes(U, 1, 2)
    return R, cd - R @ cs


def spline_slow(P: np.ndarray, k: int, a: int, b: int, context: int = 8) -> np.ndarray | None:
    """Slow path (the former implementation): scipy CubicSpline through the context samples, per gap."""
    T = P.shape[0]
    v = np.isfinite(P[:, k, 0])
    left = np.flatnonzero(v[max(0, a - 4 * context) : a])[-context:] + max(0, a - 4 * context)
    right = np.flatnonzero(v[b : min(T, b + 4 * context)])[:context] + b
    if left.size < 1 or right.size < 1:
        return None
    t = np.concatenate([left, right]).astype(np.float64)
    y = P[t.astype(int), k]
    tt = np.arange(a, b, dtype=np.float64)
    if t.size < 4:
        return np.stack([np.interp(tt, t, y[:, c]) for c in range(3)], axis=1)
    return CubicSpline(t, y, axis=0, bc_type="natural")(tt)


@pytest.mark.parametrize("m", [3, 4, 5])
def test_horn_rotations_equal_svd_kabsch(rng: np.random.Generator, m: int) -> None:
    src = rng.normal(0, 100, size=(m, 3))
    if m == 3:
        src[:, 2] = 0.0  # three donors are always coplanar: H of rank 2
    R_true = Rotation.random(400, random_state=int(rng.integers(1 << 30))).as_matrix()
    noise = rng.choice([0.01, 1.0, 30.0], size=(400, 1, 1))  # up to 30 mm on a 100 mm body
    dst = (
        np.einsum("nij,mj->nmi", R_true, src) + rng.normal(0, 1, (400, m, 3)) * noise + rng.normal(0, 500, (400, 1, 3))
    )
    dst[:20] = -dst[:20]  # point reflections: the best orthogonal map is improper, the best rotation is not
    w = rng.uniform(0.05, 1.0, size=m)
    R, t = rigidfit._kabsch(src, dst, w)
    Rs, ts = kabsch_svd(src, dst, w)
    assert np.abs(R - Rs).max() < 1e-9 and np.abs(t - ts).max() < 1e-6
    assert np.allclose(np.linalg.det(R), 1.0) and np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)


def test_spline_weights_equal_cubic_spline(rng: np.random.Generator) -> None:
    P = np.cumsum(rng.normal(0, 3, (1500, 1, 3)), axis=0)
    for _ in range(100):
        a = int(rng.integers(40, 1400))
        b = a + int(rng.integers(1, 60))
        Q = P.copy()
        Q[a:b, 0] = np.nan
        if rng.random() < 0.5:  # holes in the context: other knot patterns
            Q[rng.integers(a - 30, a, 3), 0] = np.nan
            Q[rng.integers(b, b + 30, 3), 0] = np.nan
        fast, slow = spline.fill_spline(Q, 0, a, b), spline_slow(Q, 0, a, b)
        assert fast is not None and slow is not None
        assert np.abs(fast - slow).max() < 1e-9 * max(1.0, np.abs(slow).max())


def test_cleaning_a_trial_fast_equals_slow(rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch) -> None:
    """A 4 s trial with gaps of 0.05-0.9 s in many markers: cleaned with the fast paths and again with the slow
    ones put back in their place; positions within 1e-8 mm and every status the same."""
    _, M = body_motion(800, 200.0, rng)
    M = M + rng.normal(0, 0.3, size=M.shape)
    for k in rng.choice(M.shape[1], 14, replace=False):
        a = int(rng.integers(20, 600))
        M[a : a + int(rng.integers(10, 180)), k] = np.nan
    d = MarkerData(M, THESIS26.markers, 200.0, 1)
    fast = clean(d, THESIS26)
    monkeypatch.setattr(rigidfit, "_kabsch", kabsch_svd)
    monkeypatch.setattr(spline, "fill_spline", spline_slow)
    slow = clean(d, THESIS26)
    assert np.array_equal(fast.status, slow.status)
    assert (
        fast.report["filled"] == slow.report["filled"] and sum(fast.report["filled"].values()) > 1000
    )  # spline, pattern
    a, b = fast.data.positions, slow.data.positions
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    assert np.nanmax(np.abs(a - b)) < 1e-8


def test_fill_gaps_on_a_hinge_fast_equals_slow(rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch) -> None:
    """Thigh and shank (test_gapfill's hinge), two gaps of 0.2-0.8 s in every marker: the policy's rigid fills
    (groups of 2-4 donors), splines and pattern fills, fast and slow."""
    from test_gapfill import _hinge

    from postproc.gapfill import fill_gaps
    from postproc.status import Status

    P, _ = _hinge(600)
    P = P + rng.normal(0, 0.2, P.shape)
    for k in range(P.shape[1]):
        for _ in range(2):
            a = int(rng.integers(20, 520))
            P[a : a + int(rng.integers(20, 80)), k] = np.nan
    st = np.where(np.isfinite(P[:, :, 0]), Status.MEASURED, Status.MISSING).astype(np.uint8)
    fast, sf = fill_gaps(P, st, 100.0)
    monkeypatch.setattr(rigidfit, "_kabsch", kabsch_svd)
    monkeypatch.setattr(spline, "fill_spline", spline_slow)
    slow, ss = fill_gaps(P, st, 100.0)
    assert np.array_equal(sf, ss) and (sf == Status.RIGID).sum() > 300 and (sf == Status.SPLINE).sum() > 0
    assert np.array_equal(np.isfinite(fast), np.isfinite(slow)) and np.nanmax(np.abs(fast - slow)) < 1e-8
