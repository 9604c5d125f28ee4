"""Gap filling: donors by measured local rigidity (a hinge trap), fewer-donor fills, independent slow
paths for the rigid fit / twist-free pair fit / donor score / local spread, policy limits."""

from __future__ import annotations

import numpy as np
import pytest
from postproc_synth import rot
from scipy.spatial.transform import Rotation

from postproc import gapfill as G
from postproc.gapfill import FillParams, context, fill_all, fill_gaps, fill_pattern, fill_rigid, policy, rigidfit, score
from postproc.segments import local_spread
from postproc.status import Status

RATE = 100.0


def _hinge(T: int = 400) -> tuple[np.ndarray, list[str]]:
    """(T, 8, 3) mm: a thigh swinging about the hip and a shank flexing 0–75° about a knee hinge (x axis).

    Thigh markers T1–T3 and K (a knee marker on the thigh, 35 mm off the hinge axis); shank markers
    S1, S2 right below the knee (close to K, their distance to K changes only a few mm) and S3, S4 lower.
    """
    t = np.arange(T) / RATE
    thigh_local = {"T1": (60, 40, -120), "T2": (-50, 70, -220), "T3": (70, -30, -310), "K": (55, 30, -385)}
    shank_local = {"S1": (45, -20, -22), "S2": (-10, 8, -35), "S3": (5, 45, -250), "S4": (35, 25, -390)}
    names = list(thigh_local) + list(shank_local)
    P = np.zeros((T, len(names), 3))
    for i in range(T):
        Rt = rot("x", 0.5 * np.sin(1.1 * t[i])) @ rot("y", 0.15 * np.sin(0.7 * t[i]))
        hip = np.array([200 * np.sin(0.4 * t[i]), 150 * t[i], 950.0])
        flex = np.deg2rad(37.5) * (1 - np.cos(2.2 * t[i]))  # 0 .. 75 deg
        Rs = Rt @ rot("x", -flex)
        knee = hip + Rt @ np.array([0, 0, -400.0])
        for j, n in enumerate(names):
            if n in thigh_local:
                P[i, j] = hip + Rt @ np.array(thigh_local[n], dtype=float)
            else:
                P[i, j] = knee + Rs @ np.array(shank_local[n], dtype=float)
    return P, names


def test_hinge_donors_by_local_rigidity_never_span_the_knee() -> None:
    P, names = _hinge()
    k = names.index("K")
    a, b = 150, 200  # 0.5 s, the knee flexes from ~20 to ~70 deg meanwhile
    Q = P.copy()
    Q[a:b, k] = np.nan
    truth = P[a:b, k]
    # the trap: the markers nearest to K are on the shank, and a naive group of the nearest three fails
    d0 = np.linalg.norm(P[a - 1] - P[a - 1, k], axis=1)
    d0[k] = np.inf
    nearest = [int(j) for j in np.argsort(d0)[:3]]
    assert {names[j] for j in nearest} & {"S1", "S2"}
    R, t = rigidfit._kabsch(Q[a - 1, nearest], Q[a:b][:, nearest])
    naive = np.einsum("nij,j->ni", R, Q[a - 1, k]) + t
    assert np.abs(naive - truth).max() > 10.0
    g = fill_rigid(Q, k, a, b, None, FillParams(), RATE)
    assert g is not None and g.method == "rigid"
    assert {names[j] for j in g.donors} <= {"T1", "T2", "T3"} and len(g.donors) >= 3
    assert np.abs(g.est - truth).max() < 1e-6


def test_two_rigid_donors_plus_a_loose_marker_fix_the_roll(rng: np.random.Generator) -> None:
    """Only two donors on the segment are visible; a marker on the next segment (looser) fixes the rotation
    about their axis. The twist-free pair alone would miss the segment's roll."""
    P, names = _hinge()
    Q = P.copy()
    a, b = 150, 200
    k = names.index("S3")
    Q[a:b, k] = np.nan
    Q[a - 40 : b + 40, names.index("S1")] = np.nan  # of the shank only S2, S4 remain through the gap
    Q += rng.normal(0, 0.2, size=Q.shape)
    g = fill_rigid(Q, k, a, b, None, FillParams(), RATE)
    assert g is not None
    assert {names[j] for j in g.donors[:2]} == {"S2", "S4"}
    err = np.sqrt(np.mean(np.sum((g.est - P[a:b, k]) ** 2, axis=1)))
    spl = G.fill_spline(Q, k, a, b)
    err_spline = np.sqrt(np.mean(np.sum((spl - P[a:b, k]) ** 2, axis=1)))
    assert err < 3.0 and err < 0.2 * err_spline


def _horn(src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slow path: weighted absolute orientation by Horn's unit quaternion (1987), one frame."""
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    S = ((src - cs) * w[:, None]).T @ (dst - cd)
    Sxx, Sxy, Sxz, Syx, Syy, Syz, Szx, Szy, Szz = S.ravel()
    N = np.array(
        [
            [Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx],
            [Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz],
            [Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy],
            [Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz],
        ]
    )
    q = np.linalg.eigh(N)[1][:, -1]  # (w, x, y, z)
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    return R, cd - R @ cs


def test_rigid_fill_equals_slow_horn_path_with_drifting_marker(rng: np.random.Generator) -> None:
    """Donors rigid, the filled marker slides on the segment (soft tissue): the fill is the linear blend of
    the marker carried from each gap edge by the donors' rigid motion, computed here frame by frame with
    Horn's quaternion method (an independent algorithm)."""
    T = 300
    local = rng.normal(0, 80, size=(4, 3))
    t = np.arange(T) / RATE
    P = np.zeros((T, 4, 3))
    for i in range(T):
        R = rot("z", 0.9 * np.sin(t[i])) @ rot("x", 0.6 * np.sin(1.3 * t[i])) @ rot("y", 0.4 * t[i])
        drift = np.array([6 * np.sin(2 * t[i]), 3 * t[i], 0])
        P[i] = (local + np.vstack([drift, np.zeros((3, 3))])) @ R.T + [300 * np.sin(0.5 * t[i]), 100 * t[i], 900]
    a, b = 120, 180
    Q = P.copy()
    Q[a:b, 0] = np.nan
    g = fill_rigid(Q, 0, a, b, [1, 2, 3], FillParams(), RATE)
    assert g is not None and sorted(g.donors) == [1, 2, 3]
    S = list(g.donors)
    w = np.ones(3)
    slow = np.zeros((b - a, 3))
    for i, f in enumerate(range(a, b)):
        R0, t0 = _horn(Q[a - 1, S], Q[f, S], w)
        R1, t1 = _horn(Q[b, S], Q[f, S], w)
        lam = (f - (a - 1)) / (b - (a - 1))
        slow[i] = (1 - lam) * (R0 @ Q[a - 1, 0] + t0) + lam * (R1 @ Q[b, 0] + t1)
    assert np.abs(g.est - slow).max() < 1e-8
    # and the drift is what separates it from the truth (sub-mm here), not the fit
    assert np.abs(g.est - P[a:b, 0]).max() < 5.0


def test_weighted_kabsch_equals_horn_and_pair_fit_equals_rotvec(rng: np.random.Generator) -> None:
    src = rng.normal(0, 100, size=(4, 3))
    dst = np.stack(
        [
            src @ Rotation.random(random_state=i).as_matrix().T + rng.normal(0, 30, 3) + rng.normal(0, 3, size=(4, 3))
            for i in range(5)
        ]
    )
    w = rng.uniform(0.05, 1.0, size=4)
    R, t = rigidfit._kabsch(src, dst, w)
    for i in range(5):
        Rh, th = _horn(src, dst[i], w)
        assert np.allclose(R[i], Rh, atol=1e-9) and np.allclose(t[i], th, atol=1e-7)
    R2, t2 = rigidfit._axis_fit(src[:2], dst[:, :2])
    for i in range(5):
        u0 = (src[1] - src[0]) / np.linalg.norm(src[1] - src[0])
        u = (dst[i, 1] - dst[i, 0]) / np.linalg.norm(dst[i, 1] - dst[i, 0])
        ax = np.cross(u0, u)
        Rs = Rotation.from_rotvec(ax / np.linalg.norm(ax) * np.arccos(np.clip(u0 @ u, -1, 1))).as_matrix()
        assert np.allclose(R2[i], Rs, atol=1e-9)
        assert np.allclose(t2[i], dst[i, :2].mean(axis=0) - Rs @ src[:2].mean(axis=0), atol=1e-7)


def test_pair_fit_declines_an_axis_turned_about_180_degrees() -> None:
    # the smallest rotation onto an axis turned ~180° has no defined rotation axis: declined (NaN)
    src = np.array([[0.0, 0, 0], [100.0, 0, 0]])
    ang = np.deg2rad([90.0, 170.0, 175.0, 180.0])  # cos: 0, -0.985, -0.996, -1
    dst = np.stack([src @ rot("z", a).T + [10.0, 20, 30] for a in ang])
    R, t = rigidfit._axis_fit(src, dst)
    for i in (0, 1):
        assert np.allclose(R[i], rot("z", ang[i]), atol=1e-9) and np.allclose(t[i], [10.0, 20, 30], atol=1e-7)
    assert np.isnan(R[2:]).all() and np.isnan(t[2:]).all()


def test_rigid_fill_of_a_pair_turning_180_degrees_in_the_gap_declines() -> None:
    # two donors and the marker, one rigid body turning about z during the gap [140, 160) by amax:
    # 150° is filled exactly by the pair; 180° leaves the pair's fit undefined at the gap's far edge,
    # so the rigid fill declines (None) and the policy falls back, never a non-rotation
    T, a, b = 300, 140, 160
    local = np.array([[0.0, 0, 0], [100.0, 0, 0], [40.0, 60, 10]])
    f = np.arange(T)
    for amax, declines in ((150.0, False), (180.0, True)):
        th = np.deg2rad(amax) * np.clip((f - a + 1) / (b - a + 1), 0, 1)
        P = np.stack([local @ rot("z", x).T + [500.0, 300, 900] for x in th])
        Q = P.copy()
        Q[a:b, 2] = np.nan
        g = fill_rigid(Q, 2, a, b, None, FillParams(), RATE)
        if declines:
            assert g is None
            out = fill_all(Q, 2, a, b, RATE)
            assert out["rigid"] is None and np.isfinite(out["auto"].est).all()
        else:
            assert g is not None and g.donors in ((0, 1), (1, 0)) and np.abs(g.est - P[a:b, 2]).max() < 1e-6


def test_span_errors_and_local_spread_equal_loops(rng: np.random.Generator) -> None:
    loc = rng.normal(0, 5, size=(60, 3))
    loc[[7, 30], 1] = np.nan
    n = 11
    fast = score._span_errors(loc, n)
    h = (n + 1) // 2
    for s in range(60 - n - 1):
        e = loc[s + h] - (loc[s] + h / (n + 1) * (loc[s + n + 1] - loc[s]))
        ref = float(np.sum(e**2))
        assert (np.isnan(fast[s]) and np.isnan(ref)) or abs(fast[s] - ref) < 1e-9
    P = rng.normal(0, 100, size=(50, 5, 3))
    P[3:9, 2] = np.nan
    frames = np.arange(5, 45)
    sp = local_spread(P, 0, np.array([1, 2, 3]), frames)
    for i, j in enumerate([1, 2, 3]):
        d = np.linalg.norm(P[frames, j] - P[frames, 0], axis=1)
        d = d[np.isfinite(d)]
        assert abs(sp[i] - (np.percentile(d, 90) - np.percentile(d, 10)) / 2.5631) < 1e-9


def test_pattern_fill_exact_on_translation_and_declines_without_donor() -> None:
    T = 100
    tt = np.arange(T, dtype=float)
    P = np.zeros((T, 3, 3))
    P[:, 0] = np.stack([tt**3 * 1e-3, tt**2 * 0.1, 5 * tt], axis=1)
    P[:, 1] = P[:, 0] + [50.0, 0, 0]
    P[:, 2] = P[:, 0] * 0.5 + [0, 300.0, 0]  # not rigid with marker 0
    Q = P.copy()
    Q[40:60, 0] = np.nan
    g = fill_pattern(Q, 0, 40, 60, None, FillParams(), RATE)
    assert g is not None and g.donors == (1,) and np.abs(g.est - P[40:60, 0]).max() < 1e-9
    assert fill_pattern(Q, 0, 40, 60, [2], FillParams(), RATE) is None  # the only candidate is not rigid
    Q[35:65, 1] = np.nan  # the rigid donor is missing during the gap: no donor fill at all
    out = fill_all(Q, 0, 40, 60, RATE)
    assert out["rigid"] is None and out["pattern"] is None and out["auto"].method == "spline"


def test_policy_max_gap_no_forward_fill_and_status(rng: np.random.Generator) -> None:
    P, names = _hinge(300)
    Q = P.copy()
    th = [names.index(n) for n in ("T1", "T2", "T3", "K")]
    Q[50:55, th[0]] = np.nan  # short: spline
    Q[100:150, th[1]] = np.nan  # 0.5 s: rigid (exact from the thigh)
    Q[0:20, th[2]] = np.nan  # leading gap: no spline; donors from one side
    Q[155:295, th[3]] = np.nan  # 1.4 s: beyond max_gap, stays NaN
    status = np.where(np.isfinite(Q[:, :, 0]), Status.MEASURED, Status.MISSING).astype(np.uint8)
    out, st = fill_gaps(Q, status, RATE, FillParams(max_gap_s=1.0))
    assert (st[50:55, th[0]] == Status.SPLINE).all()
    assert (st[100:150, th[1]] == Status.RIGID).all()
    assert np.abs(out[100:150, th[1]] - P[100:150, th[1]]).max() < 1e-6
    assert (st[0:20, th[2]] == Status.RIGID).all() and np.abs(out[0:20, th[2]] - P[0:20, th[2]]).max() < 1e-6
    assert (st[155:295, th[3]] == Status.MISSING).all() and np.isnan(out[155:295, th[3]]).all()
    assert np.array_equal(np.isfinite(Q), np.isfinite(Q) & np.isfinite(out))  # measured samples kept ...
    m = np.isfinite(Q)
    assert np.array_equal(out[m], Q[m])  # ... unchanged


def test_policy_error_growth_extrapolation() -> None:
    assert np.isclose(policy._grow(4.0, 2.0, 2.0), 8.0)  # error doubled from m/2 to m: linear growth
    assert np.isclose(policy._grow(8.0, 1.0, 2.0), 8.0 * 2**3)  # growth exponent clipped at 3
    assert policy._grow(2.0, 4.0, 2.0) == 2.0  # a falling error is not extrapolated down
    assert np.isnan(policy._grow(float("nan"), 1.0, 2.0))


def test_gap_residual_zero_for_a_rigid_group_and_large_across_the_knee() -> None:
    """The donors are visible during the gap: a group that does not move rigidly *then* is penalised."""
    P, names = _hinge()
    a, b = 150, 200
    Q = P.copy()
    Q[a:b, names.index("K")] = np.nan
    ctx = context._context(Q, names.index("K"), a, b, None, RATE, FillParams())
    w = np.ones(3)
    res = {}
    for grp in (("T1", "T2", "T3"), ("T3", "S1", "S3")):
        S = tuple(names.index(n) for n in grp)
        R, t = rigidfit._fit(Q, ctx.refs[0], S, w, ctx.win)
        res[grp] = rigidfit._gap_residual(Q, ctx.refs[0], S, w, R, t, ctx)
    assert res[("T1", "T2", "T3")] < 1e-9 and res[("T3", "S1", "S3")] > 3.0  # mm, while the knee flexes


def test_registry_one_signature_by_name_and_rigid_variants(rng: np.random.Generator) -> None:
    """Every method is looked up by name and called as f(P, k, a, b, ctx, params); 'rigid2+1' / 'rigid2' are the
    rigid fill restricted to that donor kind; an unknown name is a ValueError naming the known ones."""
    from postproc.gapfill import FILL_METHODS, fill_one, get_method

    assert set(FILL_METHODS) == {"spline", "rigid", "rigid2+1", "rigid2", "pattern", "pca"}
    P, names = _hinge()
    Q = P.copy()
    a, b = 150, 200
    k = names.index("S3")
    Q[a:b, k] = np.nan
    Q[a - 40 : b + 40, names.index("S1")] = np.nan  # shank: only S2, S4 through the gap (+ looser thigh markers)
    Q += rng.normal(0, 0.2, size=Q.shape)
    ctx = context._context(Q, k, a, b, None, RATE, FillParams())
    for name, f in FILL_METHODS.items():
        c = f(Q, k, a, b, ctx, FillParams())
        assert c is None or (c.fill.est.shape == (b - a, 3) and np.isfinite(c.fill.est).all()), name
        if c is not None and name.startswith("rigid") and name != "rigid":
            assert c.fill.kind == name and c.fill.method == "rigid"
        assert c is None or name == "spline" or c.local.shape == (ctx.win.size, 3)
    g21, g2 = fill_one(Q, k, a, b, "rigid2+1", rate_hz=RATE), fill_one(Q, k, a, b, "rigid2", rate_hz=RATE)
    assert g21 is not None and g21.kind == "rigid2+1" and {names[j] for j in g21.donors[:2]} == {"S2", "S4"}
    assert g2 is not None and g2.kind == "rigid2" and {names[j] for j in g2.donors} == {"S2", "S4"}
    best = fill_one(Q, k, a, b, "rigid", rate_hz=RATE)
    assert best is not None and best.cv_mm <= min(g21.cv_mm, g2.cv_mm) + 1e-12
    with pytest.raises(ValueError, match="unknown fill method 'nope'.*rigid2\\+1"):
        get_method("nope")
