"""PCA (low-rank reconstruction) gap fill: an articulated chain whose gapped marker has no rigid partner,
an independent slow path (covariance eigenvectors + per-frame np.linalg.lstsq), provenance, policy."""

from __future__ import annotations

import numpy as np
from test_gapfill import RATE, _hinge

from postproc import gapfill as G
from postproc.gapfill import METHODS, FillParams, context, fill_all, fill_gaps, fill_one, fill_rigid, pca
from postproc.status import Status


def _chain(rng: np.random.Generator, T: int = 400) -> tuple[np.ndarray, list[str]]:
    """The hinge of test_gapfill at three times its speed (thigh T1-T3, K; shank S3, S4 only) plus 0.3 mm
    noise: S3's only shank partner is S4, so it has one rigid partner at most and rigid needs two."""
    P, names = _hinge(3 * T)
    P = P[::3]  # three times faster: the window around a gap holds the poses of the gap
    keep = [names.index(n) for n in ("T1", "T2", "T3", "K", "S3", "S4")]
    P = P[:, keep] + rng.normal(0.0, 0.3, (T, len(keep), 3))
    return P, [names[j] for j in keep]


def _rmse(est: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((est - truth) ** 2, axis=1))))


def test_chain_pca_recovers_a_marker_without_rigid_partner_far_better_than_spline(rng: np.random.Generator) -> None:
    P, names = _chain(rng)
    k = names.index("S3")
    for a, n in ((280, 50), (60, 50)):
        Q = P.copy()
        Q[a : a + n, k] = np.nan
        truth = P[a : a + n, k]
        f = fill_all(Q, k, a, a + n, RATE, FillParams(pca_in_policy=True))
        assert f["rigid"] is None  # one firm donor only
        assert fill_rigid(Q, k, a, a + n, None, FillParams(), RATE) is None
        g = f["pca"]
        assert g is not None and g.method == "pca" and g.kind == "pca" and k not in g.donors
        e_pca, e_spl = _rmse(g.est, truth), _rmse(f["spline"].est, truth)
        assert e_pca < 0.25 * e_spl and e_pca < 2.0, (a, n, e_pca, e_spl)
        assert e_pca < _rmse(f["pattern"].est, truth)
        # meets the measured ends: the first / last filled sample is next to the measured neighbours
        assert np.linalg.norm(g.est[0] - Q[a - 1, k]) < np.linalg.norm(truth[0] - P[a - 1, k]) + 5.0
        assert np.linalg.norm(g.est[-1] - Q[a + n, k]) < np.linalg.norm(truth[-1] - P[a + n, k]) + 5.0
        # the policy takes pca only where the gap's poses lie within those the window's model was fitted on
        ctx = context._context(Q, k, a, a + n, None, RATE, FillParams())
        ext = pca._pca_fill(Q, k, a, a + n, ctx, FillParams())[2]
        assert (ext <= 1.0) == (a == 280)
        assert (f["auto"].method == "pca") == (ext <= 1.0), (a, f["auto"].method, ext)
        assert fill_all(Q, k, a, a + n, RATE)["auto"].method != "pca"  # off by default
        assert np.array_equal(fill_one(Q, k, a, a + n, "pca", FillParams(), RATE).est, g.est)


def _slow_window(P: np.ndarray, k: int, win: np.ndarray, cand: list[int], p: FillParams) -> np.ndarray:
    """The same reconstruction by loops: greedy marker selection, per-frame centring, components from an
    SVD of the weighted rows (not the scatter matrix's eigenvectors), scores by dot products, one
    np.linalg.lstsq per coordinate."""
    fin = lambda t, j: bool(np.isfinite(P[t, j, 0]))  # noqa: E731
    rows = [t for t in win if fin(t, k)]
    pres = [np.mean([fin(t, j) for t in rows]) for j in cand]
    used = []
    need = max(p.pca_min_frames, p.pca_min_present * len(rows))
    for i in sorted(range(len(cand)), key=lambda i: (-pres[i], i)):
        r2 = [t for t in rows if fin(t, cand[i])]
        if len(r2) >= need:
            used.append(cand[i])
            rows = r2
    M = len(used)
    cen = {t: sum(P[t, j] for j in used) / M for t in win if all(fin(t, j) for j in used)}
    obs = {t: np.concatenate([P[t, j] - cen[t] for j in used]) for t in cen}
    d = [np.median([np.linalg.norm(P[t, j] - P[t, k]) for t in rows]) for j in used]
    w = np.array([np.exp(-dj / (p.pca_weight_scale * np.median(d))) for dj in d for _ in range(3)])
    mu = sum(obs[t] for t in rows) / len(rows)
    _, sv, Vt = np.linalg.svd(np.array([(obs[t] - mu) * w for t in rows]), full_matrices=False)
    ev, V = sv**2, Vt.T
    r = 1
    while ev[:r].sum() / ev.sum() < p.pca_var:
        r += 1
    r = min(r, 3 * M, len(rows) // 4)
    score = {t: np.array([1.0] + [float(np.dot((obs[t] - mu) * w, V[:, q])) for q in range(r)]) for t in obs}
    Z = np.array([score[t] for t in rows])
    out = np.full((win.size, 3), np.nan)
    for c in range(3):
        beta = np.linalg.lstsq(Z, np.array([P[t, k, c] - cen[t][c] for t in rows]), rcond=None)[0]
        for i, t in enumerate(win):
            if t in score:
                out[i, c] = float(score[t] @ beta) + cen[t][c]
    return out


def test_pca_window_matches_a_slow_loop_oracle(rng: np.random.Generator) -> None:
    P, names = _hinge(300)
    P = P + rng.normal(0.0, 0.5, P.shape)
    k = names.index("S2")
    a, b = 120, 160
    Q = P.copy()
    Q[a:b, k] = np.nan
    Q[200:240, names.index("T1")] = np.nan  # a donor with a gap inside the window: still used
    Q[20:80, names.index("S4")] = np.nan  # ... the last one would leave < 50 % complete frames: left out
    Q[100:119, names.index("S3")] = np.nan
    for p in (FillParams(), FillParams(pca_var=0.99), FillParams(pca_weight_scale=np.inf)):
        ctx = context._context(Q, k, a, b, None, RATE, p)
        used, est, lev, train = pca._pca_window(Q, k, ctx, p)
        slow = _slow_window(Q, k, ctx.win, ctx.cand, p)
        assert np.array_equal(np.isfinite(est[:, 0]), np.isfinite(slow[:, 0]))
        ok = np.isfinite(est[:, 0])
        assert np.allclose(est[ok], slow[ok], atol=1e-6)
        assert names.index("S4") not in used and names.index("T1") in used
        # leverage: mean over the training frames = number of components (unit-variance scores)
        assert 1.0 <= np.mean(lev[train]) <= 3 * len(used)


def test_pca_declines_without_complete_frames_and_keeps_policy_limits(rng: np.random.Generator) -> None:
    P, names = _chain(rng)
    k = names.index("S3")
    Q = P.copy()
    Q[150:210, k] = np.nan
    # every other marker gone through part of the gap: nothing is present through it
    Q[180, [j for j in range(len(names)) if j != k]] = np.nan
    assert G.fill_pca(Q, k, 150, 210, FillParams(), RATE) is None
    # longer than max_gap_s: stays NaN, no forward fill
    Q = P.copy()
    Q[100:230, k] = np.nan
    out, st = fill_gaps(Q, np.where(np.isfinite(Q[:, :, 0]), Status.MEASURED, Status.MISSING).astype(np.uint8), RATE)
    assert np.isnan(out[100:230, k]).all() and (st[100:230, k] == Status.MISSING).all()


def test_fill_gaps_records_the_pca_provenance_code(rng: np.random.Generator) -> None:
    P, names = _chain(rng)
    k = names.index("S3")
    Q = P.copy()
    Q[280:330, k] = np.nan
    st0 = np.where(np.isfinite(Q[:, :, 0]), Status.MEASURED, Status.MISSING).astype(np.uint8)
    on = FillParams(pca_in_policy=True)
    out, st = fill_gaps(Q, st0, RATE, on)
    assert (st[280:330, k] == METHODS["pca"]).all()
    assert np.allclose(out[280:330, k], fill_all(Q, k, 280, 330, RATE, on)["pca"].est)
    # by default the policy does not consider pca: the same gap is filled by pattern or spline
    out0, st0b = fill_gaps(Q, st0, RATE)
    assert G.fill_policy(Q, k, 280, 330, RATE).method in ("pattern", "spline")
    assert not np.allclose(out0[280:330, k], out[280:330, k])
    assert (st[:, [j for j in range(len(names)) if j != k]] == Status.MEASURED).all()
