"""Compiled kernels (numba) of the detector's hot path: the dense m1/m2/m3 maps (§6.1.2).

The pure-Python reference of the same computation is ``tests/tracker/test_detect.py::m_maps_slow``
(the oracle of the tests).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False)
def m_maps(depth: np.ndarray, fx: float, step: int, n_dir: int, range_mm: float, jump_mm: float,
           with_m23: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Dense m1 (and m2, m3) maps on a grid sub-sampled every ``step`` pixels (§6.1.1–6.1.2).

    depth : (H, W) uint16 foreground depth, mm, 0 outside the foreground.
    For each grid pixel in the foreground, ``n_dir`` directions are searched radially from
    1 pixel up to ``range_mm`` converted to pixels at that pixel's depth (``range_mm·fx/z``);
    a direction scores 1 (V1) when a sharp depth *increase* (> ``jump_mm``, or leaving the
    foreground) is met within the range. m1 = mean(V1); m2/m3 = mean(V1 XOR V1 rotated by a
    quarter / half circle). Returns three (ceil(H/step), ceil(W/step)) float32 maps, −1 outside
    the foreground, and a uint8 map of the number of runs of 0s on the V1 ring (the "opening"
    count of §5.2.2: an endpoint body part opens to one side only).
    """
    H, W = depth.shape
    Hg = (H + step - 1) // step
    Wg = (W + step - 1) // step
    m1 = np.full((Hg, Wg), -1.0, np.float32)
    m2 = np.full((Hg, Wg), -1.0, np.float32)
    m3 = np.full((Hg, Wg), -1.0, np.float32)
    runs = np.zeros((Hg, Wg), np.uint8)
    cs = np.empty(n_dir)
    sn = np.empty(n_dir)
    for k in range(n_dir):
        a = 2.0 * np.pi * k / n_dir
        cs[k] = np.cos(a)
        sn[k] = -np.sin(a)  # clockwise in image coordinates (y down)
    v1 = np.zeros(n_dir, np.uint8)
    q4 = n_dir // 4
    q2 = n_dir // 2
    for gi in range(Hg):
        y0 = gi * step
        for gj in range(Wg):
            x0 = gj * step
            z = float(depth[y0, x0])
            if z <= 0.0:
                continue
            r = range_mm * fx / z
            nr = int(r)
            hits = 0
            for k in range(n_dir):
                v1[k] = 0
                for t in range(1, nr + 1):
                    xi = int(x0 + cs[k] * t + 0.5)
                    yi = int(y0 + sn[k] * t + 0.5)
                    if xi < 0 or yi < 0 or xi >= W or yi >= H:
                        v1[k] = 1
                        break
                    d = float(depth[yi, xi])
                    if d <= 0.0 or d - z > jump_mm:
                        v1[k] = 1
                        break
                hits += v1[k]
            m1[gi, gj] = hits / n_dir
            nrun = 0
            for k in range(n_dir):
                if v1[k] == 0 and v1[(k + n_dir - 1) % n_dir] == 1:
                    nrun += 1
            if nrun == 0 and hits == 0:
                nrun = 1
            runs[gi, gj] = nrun
            if with_m23:
                a2 = 0
                a3 = 0
                for k in range(n_dir):
                    a2 += v1[k] ^ v1[(k + q4) % n_dir]
                    a3 += v1[k] ^ v1[(k + q2) % n_dir]
                m2[gi, gj] = a2 / n_dir
                m3[gi, gj] = a3 / n_dir
    return m1, m2, m3, runs


@numba.njit(cache=True)
def forward_kinematics(X: np.ndarray, lengths: np.ndarray, gather: np.ndarray, parent: np.ndarray,
                       child: np.ndarray, key: np.ndarray, u: np.ndarray, n_points: int) -> np.ndarray:
    """Compiled forward kinematics (same maths as ``tracker.skeleton.forward_kinematics``).

    X (N, 28); gather (K, 3) state index per joint axis (−1: absent); parent, child, key (B,)
    per bone (key −1: rigid in its parent's frame); u (B, 3) unit bone directions.
    Returns (N, n_points, 3). Root bones have key −2 (they take the root frame as is).
    """
    N = X.shape[0]
    K = gather.shape[0]
    B = parent.shape[0]
    P = np.empty((N, n_points, 3))
    Rj = np.empty((K, 3, 3))
    F = np.empty((n_points, 3, 3))
    for n in range(N):
        for k in range(K):
            ax = X[n, gather[k, 0]] if gather[k, 0] >= 0 else 0.0
            ay = X[n, gather[k, 1]] if gather[k, 1] >= 0 else 0.0
            az = X[n, gather[k, 2]] if gather[k, 2] >= 0 else 0.0
            cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
            Rj[k, 0, 0] = cz * cy
            Rj[k, 0, 1] = cz * sy * sx - sz * cx
            Rj[k, 0, 2] = cz * sy * cx + sz * sx
            Rj[k, 1, 0] = sz * cy
            Rj[k, 1, 1] = sz * sy * sx + cz * cx
            Rj[k, 1, 2] = sz * sy * cx - cz * sx
            Rj[k, 2, 0] = -sy
            Rj[k, 2, 1] = cy * sx
            Rj[k, 2, 2] = cy * cx
        P[n, 0, 0] = X[n, 0]
        P[n, 0, 1] = X[n, 1]
        P[n, 0, 2] = X[n, 2]
        F[0] = Rj[0]
        for b in range(B):
            ip, ic, kk = parent[b], child[b], key[b]
            if kk < 0:
                for i in range(3):
                    for j in range(3):
                        F[ic, i, j] = F[ip, i, j]
            else:
                for i in range(3):
                    for j in range(3):
                        acc = 0.0
                        for m in range(3):
                            acc += F[ip, i, m] * Rj[kk, m, j]
                        F[ic, i, j] = acc
            for i in range(3):
                P[n, ic, i] = P[n, ip, i] + lengths[b] * (F[ic, i, 0] * u[b, 0] + F[ic, i, 1] * u[b, 1] + F[ic, i, 2] * u[b, 2])
    return P


@numba.njit(cache=True)
def bone_cues(pts: np.ndarray, K: np.ndarray, dist: np.ndarray, depth: np.ndarray, m1: np.ndarray, step: int,
              suppression: np.ndarray, bone_slot: np.ndarray, n_slots: int, low: np.ndarray, cap: float,
              want_depth: bool, want_implicit: bool) -> tuple[np.ndarray, np.ndarray]:
    """Depth cue and implicit distance cue of N particles in one pass (same maths as ``tracker.cues``).

    pts (N, S, 3) sample points; K (3, 3); dist (5,); depth (H, W) float32 metres (0 off the
    body); m1 (Hg, Wg) (−1 off the body); suppression (S,); bone_slot (S,) 0..n_slots−1;
    low (S,) bool (torso samples). Returns (depth distances (N,), implicit distances (N,)),
    each the mean over bones of the per-bone mean (Eq. 4.16 / number of bones).
    """
    N, S = pts.shape[0], pts.shape[1]
    H, W = depth.shape
    Hg, Wg = m1.shape
    k1, k2, p1, p2, k3 = dist[0], dist[1], dist[2], dist[3], dist[4]
    counts = np.zeros(n_slots)
    for s in range(S):
        counts[bone_slot[s]] += 1.0
    dd = np.zeros(N)
    di = np.zeros(N)
    sd = np.zeros(n_slots)
    si = np.zeros(n_slots)
    for n in range(N):
        sd[:] = 0.0
        si[:] = 0.0
        for s in range(S):
            X, Y, Z = pts[n, s, 0], pts[n, s, 1], pts[n, s, 2]
            inside = Z > 0
            u = -1
            v = -1
            if inside:
                x, y = X / Z, Y / Z
                r2 = x * x + y * y
                rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
                yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
                u = int(np.rint(K[0, 0] * xd + K[0, 2]))
                v = int(np.rint(K[1, 1] * yd + K[1, 2]))
                inside = 0 <= u < W and 0 <= v < H
            b = bone_slot[s]
            if want_depth:
                d = cap
                if inside:
                    D = depth[v, u]
                    if D > 0:
                        d = abs(D - (Z - suppression[s]))
                        if d > cap:
                            d = cap
                sd[b] += d
            if want_implicit:
                d = 1.0
                if inside:
                    gi = min(int(np.rint(v / step)), Hg - 1)
                    gj = min(int(np.rint(u / step)), Wg - 1)
                    m = m1[gi, gj]
                    if m >= 0:
                        d = m if low[s] else 1.0 - m
                si[b] += d
        a = 0.0
        c = 0.0
        for b in range(n_slots):
            a += sd[b] / counts[b]
            c += si[b] / counts[b]
        dd[n] = a / n_slots
        di[n] = c / n_slots
    return dd, di
