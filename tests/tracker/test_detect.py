"""Depth preprocessing and body-part detection (§5.2.4, §6.1) on the tests' own capsule renders."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import render  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import skeleton as sk  # noqa: E402


def m_maps_slow(depth, fx, step, n_dir, range_mm, jump_mm):
    """Reference of the m1 kernel: plain Python loops, written from §6.1.1–6.1.2 directly."""
    H, W = depth.shape
    Hg, Wg = math.ceil(H / step), math.ceil(W / step)
    m1 = np.full((Hg, Wg), -1.0)
    m2 = np.full((Hg, Wg), -1.0)
    m3 = np.full((Hg, Wg), -1.0)
    runs = np.zeros((Hg, Wg), int)
    for gi in range(Hg):
        for gj in range(Wg):
            y0, x0 = gi * step, gj * step
            z = float(depth[y0, x0])
            if z <= 0:
                continue
            v = []
            for k in range(n_dir):
                a = 2 * math.pi * k / n_dir
                hit = 0
                for t in range(1, int(range_mm * fx / z) + 1):
                    xi, yi = int(x0 + math.cos(a) * t + 0.5), int(y0 - math.sin(a) * t + 0.5)
                    if not (0 <= xi < W and 0 <= yi < H) or depth[yi, xi] <= 0 or depth[yi, xi] - z > jump_mm:
                        hit = 1
                        break
                v.append(hit)
            m1[gi, gj] = sum(v) / n_dir
            m2[gi, gj] = sum(v[k] ^ v[(k + n_dir // 4) % n_dir] for k in range(n_dir)) / n_dir
            m3[gi, gj] = sum(v[k] ^ v[(k + n_dir // 2) % n_dir] for k in range(n_dir)) / n_dir
            r = sum(1 for k in range(n_dir) if v[k] == 0 and v[k - 1] == 1)
            runs[gi, gj] = 1 if (r == 0 and sum(v) == 0) else r
    return m1, m2, m3, runs


@pytest.fixture(scope="module")
def rest_frame():
    dims = sk.default_dims()
    P = sk.forward_kinematics(sk.rest_state(tz=2.6, ty=0.1)[None], dims)[0]
    return P, render.render(P)


def test_m_maps_kernel_matches_slow_loop(rest_frame):
    _, depth = rest_frame
    mask, dfg = dt.foreground(depth, render.background())
    crop = np.ascontiguousarray(dfg[100:260, 200:440])  # head, shoulders, arms
    cfg = dt.DetectConfig(step=5, with_m23=True)
    fast = dt.m_maps(crop, 525.0, cfg)
    slow = m_maps_slow(crop, 525.0, 5, 36, 180.0, 80.0)
    for f, s in zip(fast, slow):
        np.testing.assert_allclose(f, s, atol=1e-6)
    assert (fast[0] >= 0).sum() > 200  # the crop really holds body pixels


def test_m1_is_high_at_endpoints_low_on_torso(rest_frame):
    P, depth = rest_frame
    r = dt.detect(depth, render.K, render.background())
    uv = dt.project(P, render.K)

    def m1_at(name, reduce=None):
        u, v = uv[sk.PT[name]]
        i, j = int(round(v / r.step)), int(round(u / r.step))
        return r.m1[i, j] if reduce is None else reduce(r.m1[i - 2 : i + 3, j - 2 : j + 3])

    assert m1_at("H", np.max) >= 0.85 and m1_at("RHd", np.max) >= 0.85
    u, v = 0.5 * (uv[sk.PT["P"]] + uv[sk.PT["N"]])
    assert 0 <= r.m1[int(round(v / r.step)), int(round(u / r.step))] < 0.5  # torso wider than 180 mm
    assert m1_at("RE") >= 0.5  # the limbs are in between or above


@pytest.mark.parametrize("hands", ["scored", "shape"])  # the detector's default; the tracker's (TrackOptions)
def test_detects_and_identifies_the_five_endpoints(rest_frame, hands):
    P, depth = rest_frame
    r = dt.detect(depth, render.K, render.background(), cfg=dt.DetectConfig(hand_source=hands))
    assert not r.empty
    # the detector reports surface points; the joints lie behind them by the body model's depth
    # suppression (the head's centre is ~10 cm behind the face), as the benchmarks score them
    E = r.endpoints + np.c_[np.zeros((5, 2)), np.asarray(sk.default_dims().suppression)[sk.ENDPOINT_INDEX]]
    err = np.linalg.norm(E - P[sk.ENDPOINT_INDEX], axis=1)
    assert np.all(err < 0.10), err  # within 10 cm (the 20 cm rule of §5.3.2 with margin)


@pytest.mark.parametrize("hands", ["scored", "shape"])
def test_temporal_identity_follows_previous_positions(rest_frame, hands):
    P, depth = rest_frame
    cfg = dt.DetectConfig(hand_source=hands)
    r = dt.detect(depth, render.K, render.background(), cfg=cfg)
    # previous positions with the hands swapped: association must follow them
    prev = P[sk.ENDPOINT_INDEX][[0, 2, 1, 3, 4]]
    src = dt.identify(r.candidates, prev, dt.initial_layout(), cfg)
    np.testing.assert_array_equal(src[[1, 2]], r.endpoint_src[[2, 1]])


def test_heuristic_rejects_a_layout_unlike_the_initial_pose():
    cands = np.array([[0, -0.6, 2.5], [0.1, -0.55, 2.5], [-0.1, -0.5, 2.5], [0.05, -0.45, 2.5], [0, -0.4, 2.5]])
    src = dt.identify(cands, np.full((5, 3), np.nan), dt.initial_layout(), dt.DetectConfig())
    assert np.all(src == -1)


def test_empty_frame_and_tiny_blob_are_marked_empty():
    bg = render.background()
    r = dt.detect(bg.copy(), render.K, bg)
    assert r.empty and np.all(np.isnan(r.endpoints))
    d = bg.copy()
    d[10:15, 10:15] = 1500  # 25 pixels: noise, not a body
    assert dt.detect(d, render.K, bg).empty


def test_foreground_by_gate_without_background(rest_frame):
    _, depth = rest_frame
    m_bg, _ = dt.foreground(depth, render.background())
    m_gate, _ = dt.foreground(depth, None, dt.DetectConfig(gate_mm=(400, 3500)))
    assert (m_bg ^ m_gate).sum() < 0.01 * m_bg.sum()


def test_background_model_ignores_invalid_samples(rng):
    frames = np.full((5, 4, 4), 3000, np.uint16)
    frames[1:3, 0, 0] = 0
    frames[:, 1, 1] = 0
    bg = dt.background_model(frames)
    assert bg[0, 0] == 3000 and bg[1, 1] == 0


def test_cluster_stops_at_precision():
    pts = np.array([[0, 0, 0], [0.02, 0, 0], [0.5, 0, 0], [0.52, 0, 0], [2, 0, 0.0]])
    cl = dt.cluster(pts, 0.1, min_points=2)
    assert sorted(map(tuple, cl)) == [(0, 1), (2, 3)]


def test_project_backproject_round_trip_with_distortion(rng):
    K = render.K
    dist = np.array([0.192, -0.521, 0.0012, -0.0008, 0.0])
    P = np.column_stack([rng.uniform(-0.8, 0.8, 50), rng.uniform(-0.6, 0.6, 50), rng.uniform(1.5, 4.0, 50)])
    uv = dt.project(P, K, dist)
    import cv2

    ref, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, dist)  # OpenCV as the independent path
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-6)
    Q = dt.backproject(uv[:, 0], uv[:, 1], P[:, 2], K, dist)
    np.testing.assert_allclose(Q, P, atol=1e-4)
