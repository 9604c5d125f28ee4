"""Terminal-point test of Tier-2 points (elbows are not hands, §6.5.2) on the tests' own capsule renders.

Oracles: a plain-Python flood fill written from the kernel's definition (independent slow path)
and the rendered skeleton's own joints (the renderer's truth).
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import render  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import kernels  # noqa: E402
from tracker import skeleton as sk  # noqa: E402


def branch_counts_slow(depth, fx, u, v, radius_mm, step_mm, min_exit_mm, link):
    """Reference of ``kernels.branch_counts``: sets and deques, written from its docstring."""
    H, W = depth.shape
    out = []
    for x0, y0 in zip(u, v):
        if not (0 <= x0 < W and 0 <= y0 < H) or depth[y0, x0] == 0:
            out.append(-1)
            continue
        z0 = float(depth[y0, x0])
        mmpp = z0 / fx

        def inside(x, y):
            lateral = ((x - x0) * mmpp) ** 2 + ((y - y0) * mmpp) ** 2 <= radius_mm**2
            return lateral and float(depth[y, x]) - z0 <= radius_mm

        reached, exits, q = {(x0, y0)}, set(), deque([(x0, y0)])
        while q:
            x, y = q.popleft()
            for oy in (-1, 0, 1):
                for ox in (-1, 0, 1):
                    xn, yn = x + ox, y + oy
                    if (ox, oy) == (0, 0) or not (0 <= xn < W and 0 <= yn < H):
                        continue
                    dn = float(depth[yn, xn])
                    if dn <= 0 or abs(dn - float(depth[y, x])) > step_mm:
                        continue
                    if not inside(xn, yn):
                        exits.add((x, y))
                    elif (xn, yn) not in reached:
                        reached.add((xn, yn))
                        q.append((xn, yn))
        n, left = 0, set(exits)
        while left:
            grp, q = [left.pop()], deque()
            q.append(grp[0])
            while q:
                x, y = q.popleft()
                for e in [e for e in left if abs(e[0] - x) <= link and abs(e[1] - y) <= link]:
                    left.discard(e)
                    grp.append(e)
                    q.append(e)
            n += len(grp) * mmpp >= min_exit_mm
        out.append(n)
    return np.array(out)


def _pose(**angles) -> np.ndarray:
    X = sk.rest_state(tz=2.6, ty=0.1)
    for k, a in angles.items():
        X[sk.DOF[k]] = a
    return sk.forward_kinematics(X[None], sk.default_dims())[0]


#: hands on the hips: upper arm abducted and turned in, elbow bent in the frontal plane, the hand
#: at the side of the pelvis, inside the body's outline (M7, M9, M17)
AKIMBO = dict(rsho_z=0.9, rsho_y=-1.57, relb_x=-1.8, lsho_z=-0.9, lsho_y=1.57, lelb_x=-1.8)
#: boxing guard: upper arms forward, elbows bent, fists in front of the chest (M4, M18)
GUARD = dict(rsho_x=-0.5, rsho_z=0.25, relb_x=-2.4, lsho_x=-0.5, lsho_z=-0.25, lelb_x=-2.4)


@pytest.fixture(scope="module")
def frames():
    out = {}
    for name, kw in (("rest", {}), ("akimbo", AKIMBO), ("guard", GUARD)):
        P = _pose(**kw)
        _, dfg = dt.foreground(render.render(P), render.background())
        out[name] = (P, dfg)
    return out


def _px(P, names):
    uv = np.round(dt.project(P[[sk.PT[n] for n in names]], render.K)).astype(np.int64)
    return uv[:, 0].copy(), uv[:, 1].copy()


def test_branch_kernel_matches_slow_flood_fill(frames):
    cfg = dt.DetectConfig()
    for P, dfg in frames.values():
        u, v = _px(P, ["H", "RHd", "LHd", "RFt", "LFt", "RE", "LE", "RK", "N"])
        u = np.append(u, 5)  # off the body
        v = np.append(v, 5)
        args = (
            float(cfg.branch_radius_mm),
            float(cfg.branch_step_mm),
            float(cfg.branch_min_exit_mm),
            int(cfg.branch_link_px),
        )
        fast, widest = kernels.branch_counts(dfg, 525.0, u, v, *args)
        slow = branch_counts_slow(dfg, 525.0, u, v, *args)
        np.testing.assert_array_equal(fast, slow)
        assert fast[-1] == -1 and np.all(widest[:-1] > 30)


def test_endpoints_have_one_branch_elbows_two(frames):
    cfg = dt.DetectConfig()
    args = (
        float(cfg.branch_radius_mm),
        float(cfg.branch_step_mm),
        float(cfg.branch_min_exit_mm),
        int(cfg.branch_link_px),
    )
    P, dfg = frames["rest"]
    n, _ = kernels.branch_counts(dfg, 525.0, *_px(P, ["H", "RHd", "LHd", "RFt", "LFt"]), *args)
    np.testing.assert_array_equal(n, [1, 1, 1, 1, 1])
    P, dfg = frames["akimbo"]
    n, _ = kernels.branch_counts(dfg, 525.0, *_px(P, ["RE", "LE"]), *args)
    np.testing.assert_array_equal(n, [2, 2])  # upper arm and forearm leave the elbow
    P, dfg = frames["guard"]
    n, _ = kernels.branch_counts(dfg, 525.0, *_px(P, ["RHd", "LHd"]), *args)
    np.testing.assert_array_equal(n, [1, 1])  # the fist is not connected to the chest behind it


def _nearest_point(P, q):
    return sk.POINTS[int(np.argmin(np.linalg.norm(P - q, axis=1)))]


def test_hands_on_hips_elbows_are_not_reported_as_hands(frames):
    P, _ = frames["akimbo"]
    depth = render.render(P)
    hands = P[[sk.PT["RHd"], sk.PT["LHd"]]]
    elbows = P[[sk.PT["RE"], sk.PT["LE"]]]
    prev = P[sk.ENDPOINT_INDEX].copy()
    prev[1:3] = hands + 0.3 * (elbows - hands)  # last seen on their way down to the hips
    # the terminal-point test belongs to the Tier-1/Tier-2 path of §6.1 (method "lsc", the thesis'
    # pixel grid); the default geodesic detector is tested on the same pose in test_detect_geodesic
    lsc = dt.DetectConfig(method="lsc", cell_mm=0.0)
    old = dt.detect(depth, render.K, render.background(), prev, cfg=replace(lsc, branch_radius_mm=0.0))
    # without the terminal-point test the elbows are taken for the hands (the failure of §6.5.2)
    assert [_nearest_point(P, q) for q in old.endpoints[1:3]] == ["RE", "LE"]
    r = dt.detect(depth, render.K, render.background(), prev, cfg=lsc)
    assert np.all(np.isnan(r.endpoints[1:3]))  # the hands are inside the outline: not found
    for k in (0, 3, 4):  # head and feet still are
        assert np.linalg.norm(r.endpoints[k] - P[sk.ENDPOINT_INDEX[k]]) < 0.10
    assert not {_nearest_point(P, c) for c in r.candidates} & {"RE", "LE", "RS", "LS", "RW", "LW"}


def test_guard_fists_in_front_of_the_chest_stay_hands(frames):
    """The fists are 10–15 cm in front of the chest: the test must not join them to it.

    (A tightly folded guard elbow keeps one branch — upper arm and forearm leave it side by
    side — so the test does not remove it; temporal association keeps the fists.)
    """
    P, _ = frames["guard"]
    depth = render.render(P)
    hands = P[[sk.PT["RHd"], sk.PT["LHd"]]]
    prev = P[sk.ENDPOINT_INDEX].copy()
    prev[1:3] += np.array([0.05, 0.05, 0.0])
    r = dt.detect(depth, render.K, render.background(), prev)
    err = np.linalg.norm(r.endpoints[1:3] - hands, axis=1)
    assert np.all(err < 0.10), err
