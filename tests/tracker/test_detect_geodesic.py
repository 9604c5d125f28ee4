"""Geodesic endpoint detector (tracker/geodesic.py, detect.geodesic_parts) on the tests' capsule renders
and on real Kinect v1 depth (UTD-MHAD, when ../shared/data is present).

Oracles: SciPy's csgraph (Dijkstra, connected components) on the same graph, built here with plain
loops from the kernels' docstrings; plain NumPy for the part statistics; the rendered skeleton's
own joints; the Kinect SDK skeleton of the real recordings.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import render  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import geodesic as geo  # noqa: E402
from tracker import skeleton as sk  # noqa: E402

SUP = np.c_[np.zeros((5, 2)), np.asarray(sk.default_dims().suppression)[sk.ENDPOINT_INDEX]]


def _graph(P, valid, jump):
    """Sparse adjacency of the surface graph, written from ``geodesic.relax``'s docstring."""
    from scipy.sparse import coo_matrix

    Hg, Wg = valid.shape
    r, c, w = [], [], []
    for i in range(Hg):
        for j in range(Wg):
            if not valid[i, j]:
                continue
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    ii, jj = i + di, j + dj
                    if (di, dj) == (0, 0) or not (0 <= ii < Hg and 0 <= jj < Wg) or not valid[ii, jj]:
                        continue
                    if abs(P[ii, jj, 2] - P[i, j, 2]) > jump:
                        continue
                    r.append(i * Wg + j)
                    c.append(ii * Wg + jj)
                    w.append(float(np.linalg.norm(P[ii, jj] - P[i, j])))
    return coo_matrix((w, (r, c)), shape=(Hg * Wg, Hg * Wg)).tocsr()


@pytest.fixture(scope="module")
def rough_surface():
    """A 30×40 grid: two blobs at different depths, quantised steps, holes, one 15 cm ledge."""
    rng = np.random.default_rng(3)
    Hg, Wg = 30, 40
    yy, xx = np.mgrid[0:Hg, 0:Wg]
    Z = 2.8 + 0.03 * np.round(np.sin(xx / 5.0) * 2) + 0.001 * rng.integers(0, 30, (Hg, Wg))
    Z[:, 25:] -= 0.15  # a ledge: not joined across (jump 80 mm)
    valid = rng.random((Hg, Wg)) > 0.1
    valid[12:14, :] = False
    valid[12:14, 5] = True  # a bridge between the top and bottom halves
    P = np.stack([xx * 0.02, yy * 0.02, Z], axis=-1).astype(np.float64)
    return P, valid


def test_relax_matches_scipy_dijkstra(rough_surface):
    from scipy.sparse.csgraph import dijkstra

    P, valid = rough_surface
    seeds = np.flatnonzero(valid.ravel())[[0, 400]]
    ref = dijkstra(_graph(P, valid, 0.08), indices=seeds, min_only=True).reshape(valid.shape)
    dist = np.full(valid.shape, np.inf)
    geo.relax(P, valid, dist, seeds.astype(np.int64), 0.08, np.inf)
    np.testing.assert_allclose(dist[valid], ref[valid], rtol=1e-12)
    assert np.isinf(dist[valid]).any() and np.isfinite(dist[valid]).sum() > 300  # the ledge cuts, the rest joins
    # bounded: every node within the bound has its exact distance
    b = np.full(valid.shape, np.inf)
    geo.relax(P, valid, b, seeds[:1].astype(np.int64), 0.08, 0.2)
    ref1 = dijkstra(_graph(P, valid, 0.08), indices=int(seeds[0])).reshape(valid.shape)
    inside = ref1 <= 0.2
    np.testing.assert_allclose(b[inside], ref1[inside], rtol=1e-12)
    assert np.all(b[~inside & valid] > 0.2)


def test_components_match_scipy(rough_surface):
    from scipy.sparse.csgraph import connected_components

    P, valid = rough_surface
    lab, n = geo.components(P, valid, 0.08)
    G = _graph(P, valid, 0.08)
    _, ref = connected_components(G, directed=False)
    ref = ref.reshape(valid.shape)
    assert n == len(np.unique(ref[valid]))
    # the same partition: a one-to-one map between labels
    pairs = set(zip(lab[valid].tolist(), ref[valid].tolist()))
    assert len(pairs) == n and np.all(lab[~valid] == -1)


def test_part_stats_match_numpy(rough_surface):
    from scipy.sparse.csgraph import dijkstra

    P, valid = rough_surface
    Hg, Wg = valid.shape
    pix = np.stack(np.meshgrid(np.arange(Wg) * 3.0, np.arange(Hg) * 3.0), axis=-1)
    area = np.full(valid.shape, 0.0004)
    tips = np.flatnonzero(valid.ravel())[[10, 200, 700]].astype(np.int64)
    radii = np.array([0.05, 0.12])
    px, z, thin = geo.part_stats(P, valid, pix, tips, 0.08, radii, 0.1, 0.1, area)
    G = _graph(P, valid, 0.08)
    for e, t in enumerate(tips):
        d = dijkstra(G, indices=int(t)).reshape(valid.shape)
        for k, r in enumerate(radii):
            m = d <= r
            np.testing.assert_allclose(px[e, k], pix[m].mean(axis=0))
            np.testing.assert_allclose(z[e, k], np.quantile(P[m, 2], 0.1))
        np.testing.assert_allclose(thin[e], area[d <= 0.1].sum() / 0.01)


def _pose(tz: float, **angles) -> np.ndarray:
    X = sk.rest_state(tz=tz, ty=0.1)
    for k, a in angles.items():
        X[sk.DOF[k]] = a
    return sk.forward_kinematics(X[None], sk.default_dims())[0]


def _kinect_quantised(depth: np.ndarray, step_at_3m_mm: float = 40.0) -> np.ndarray:
    """Kinect v1 depth quantisation: depth ∝ 1/disparity, steps growing as z² (40 mm at 3 m)."""
    kc = 3000.0**2 / step_at_3m_mm
    z = depth.astype(float)
    q = np.where(z > 0, kc / np.maximum(np.round(kc / np.maximum(z, 1)), 1), 0)
    return np.round(q).astype(np.uint16)


def _half(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 320×240 image of the same camera (every second pixel) and its K."""
    K2 = render.K.copy()
    K2[:2] /= 2.0
    return np.ascontiguousarray(depth[::2, ::2]), K2


def _presegmented(depth: np.ndarray, wall_mm: int = 4000) -> np.ndarray:
    return np.where(depth < wall_mm - 50, depth, 0).astype(np.uint16)


@pytest.mark.parametrize("tz", [2.6, 3.3])
def test_same_metric_behaviour_at_320x240_and_640x480(tz):
    """Pre-segmented, Kinect-quantised depth, no background model: the same five parts at both sizes."""
    P = _pose(tz)
    full = _kinect_quantised(_presegmented(render.render(P)))
    out = {}
    for name, (d, K) in {"640x480": (full, render.K), "320x240": _half(full)}.items():
        r = dt.detect(d, K, None)
        mask, dfg = dt.foreground(d, None)
        step = dt.grid_step(dfg, mask, K[0, 0])
        cell_mm = step * np.median(dfg[mask]) / K[0, 0]
        assert 12 <= cell_mm <= 30, (name, step, cell_mm)  # a ~20 mm cell at either resolution
        err = np.linalg.norm(r.endpoints + SUP - P[sk.ENDPOINT_INDEX], axis=1)
        assert np.all(err < 0.12), (name, err)
        np.testing.assert_array_equal(np.sort(r.candidate_class), [0, 1, 1, 2, 2])
        out[name] = r.endpoints
    assert np.all(np.linalg.norm(out["640x480"] - out["320x240"], axis=1) < 0.06)


def test_presegmented_body_does_not_grow():
    """Only holes are shadow-filled: on pre-segmented depth the body keeps its outline."""
    depth = _presegmented(render.render(_pose(2.8)))
    depth[200:203, 300:303] = 0  # a dark spot on the torso: a hole, filled
    mask, dfg = dt.foreground(depth, None)
    raw = depth > 0
    assert abs(int(mask.sum()) - int(raw.sum())) < 0.02 * raw.sum()
    assert dfg[201, 301] > 0


def test_hands_on_hips_are_not_elbows():
    """M7/M9/M17: the hands are inside the outline; the elbows must not fill the hand slots."""
    P = _pose(2.6, rsho_z=0.9, rsho_y=-1.57, relb_x=-1.8, lsho_z=-0.9, lsho_y=1.57, lelb_x=-1.8)
    r = dt.detect(render.render(P), render.K, render.background())
    for k in (1, 2):
        if np.all(np.isfinite(r.endpoints[k])):
            d = np.linalg.norm(P - r.endpoints[k], axis=1)
            assert sk.POINTS[int(np.argmin(d))] not in ("RE", "LE", "RS", "LS"), sk.POINTS[int(np.argmin(d))]
    for k in (0, 3, 4):
        assert np.linalg.norm(r.endpoints[k] + SUP[k] - P[sk.ENDPOINT_INDEX[k]]) < 0.10


def test_raised_hands_are_hands_and_the_head_stays_the_head():
    P = _pose(2.8, rsho_z=2.6, lsho_z=-2.6)  # both arms raised above the shoulders
    r = dt.detect(render.render(P), render.K, render.background())
    err = np.linalg.norm(r.endpoints + SUP - P[sk.ENDPOINT_INDEX], axis=1)
    assert np.all(err < 0.12), err


def test_identify_classes_temporal_then_side():
    C = np.array([[0.0, -0.8, 3.0], [-0.4, -0.2, 3.0], [0.4, -0.2, 3.0], [-0.1, 0.9, 3.0], [0.1, 0.9, 3.0]])
    cls = np.array([0, 1, 1, 2, 2])
    centre = np.array([0.0, 0.0, 3.0])
    nan5 = np.full((5, 3), np.nan)
    # no history: the subject's right is the image's left (smaller x)
    np.testing.assert_array_equal(dt.identify_classes(C, cls, nan5, centre), [0, 1, 2, 3, 4])
    # history with the hands crossed: temporal association wins over the side rule
    prev = C[[0, 2, 1, 3, 4]]
    np.testing.assert_array_equal(dt.identify_classes(C, cls, prev, centre), [0, 2, 1, 3, 4])
    # one hand only, no history: by its side of the body
    src = dt.identify_classes(C[[0, 2]], cls[[0, 2]], nan5, centre)
    np.testing.assert_array_equal(src, [0, -1, 1, -1, -1])
    # reach gating: a candidate out of reach of every free slot's root stays unassigned
    roots = np.tile([0.0, -0.5, 3.0], (5, 1))
    src = dt.identify_classes(C[[2]], cls[[2]], nan5, centre, roots=roots, reach=np.full(5, 0.1))
    assert np.all(src == -1)


def test_lsc_method_is_the_thesis_path():
    """method="lsc" and cell_mm=0 reproduce Tier-1/Tier-2 + identify exactly (the pre-geodesic detector)."""
    P = _pose(2.6)
    depth, bg = render.render(P), render.background()
    cfg = dt.DetectConfig(method="lsc", cell_mm=0.0)
    r = dt.detect(depth, render.K, bg, cfg=cfg)
    mask, dfg = dt.foreground(depth, bg, cfg)
    m1, _, _, runs = dt.m_maps(dfg, render.K[0, 0], cfg)
    C, _ = dt.tier2(m1, dfg, render.K, cfg, runs)
    np.testing.assert_allclose(r.candidates, C)
    assert r.step == cfg.step and r.candidate_class is None


UTD_SEQ = ("a1", "s1")  # the first sequence of the set, not chosen by its result


def test_real_kinect_depth_head_and_feet(shared_file):
    """UTD-MHAD a1_s1 (real Kinect v1, pre-segmented 320×240): head and feet by the 20 cm rule."""
    depth_file = shared_file(f"utd_mhad/{UTD_SEQ[0]}_{UTD_SEQ[1]}_t1_depth.mat")
    shared_file(f"utd_mhad/{UTD_SEQ[0]}_{UTD_SEQ[1]}_t1_skeleton.mat")
    import utd_load

    depth, cam = utd_load.load(depth_file.parent, int(UTD_SEQ[0][1:]), int(UTD_SEQ[1][1:]))
    ref = utd_load.reference_parts(cam)
    vis = utd_load.in_view(ref)
    prev = np.full((5, 3), np.nan)
    hit = {0: [], 3: []}
    ok = {0: [], 3: []}
    for t in range(len(depth)):
        r = dt.detect(depth[t], utd_load.K, None, prev)
        prev = np.where(np.isfinite(r.endpoints), r.endpoints, prev)
        E = r.endpoints + SUP
        for k, ks in ((0, (0,)), (3, (3, 4))):
            for j in ks:
                dd = [np.linalg.norm(E[i] - ref[t, j]) for i in ks if np.all(np.isfinite(E[i]))]
                if vis[t, j]:
                    hit[k].append(bool(dd) and min(dd) <= 0.2)
            for i in ks:
                if np.all(np.isfinite(E[i])):
                    ok[k].append(min(np.linalg.norm(E[i] - ref[t, j]) for j in ks) <= 0.2)
    # the targets: head recall ≥ 0.9, feet recall ≥ 0.8, each at precision ≥ 0.9
    assert np.mean(hit[0]) >= 0.9 and np.mean(ok[0]) >= 0.9, (np.mean(hit[0]), np.mean(ok[0]))
    assert np.mean(hit[3]) >= 0.8 and np.mean(ok[3]) >= 0.9, (np.mean(hit[3]), np.mean(ok[3]))
