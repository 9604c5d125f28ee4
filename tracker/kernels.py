"""Compiled kernels (numba) of the detector's hot path: the dense m1/m2/m3 maps (§6.1.2).

The pure-Python reference of the same computation is ``tests/tracker/test_detect.py::m_maps_slow``
(the oracle of the tests).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False)
def m_maps(
    depth: np.ndarray, fx: float, step: int, n_dir: int, range_mm: float, jump_mm: float, with_m23: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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


@numba.njit(cache=True, fastmath=False)
def lsc_rings(
    depth: np.ndarray, fx: float, u: np.ndarray, v: np.ndarray, n_dir: int, range_mm: float, jump_mm: float
) -> np.ndarray:
    """LSC features of reference points (§5.2.1): distance to the nearest edge along each direction.

    depth : (H, W) uint16 foreground depth, mm, 0 outside. u, v : (M,) int pixel coordinates of
    the reference points (Tier-2 points, §5.2.2 "the LSC feature is calculated at a finer level,
    with more radially sampled directions and a larger search range"). Along each of ``n_dir``
    directions (same order and stepping as :func:`m_maps`) the ray walks 1 px at a time up to
    ``range_mm`` converted to pixels at the reference depth; an edge is a sharp depth *increase*
    (> ``jump_mm``, §6.1.1) against the reference depth or leaving the foreground / image.
    Returns (M, n_dir) float32 distances in mm at the reference depth (``t·z/fx``), ``range_mm``
    where no edge was met, −1 rows for references off the foreground.
    """
    H, W = depth.shape
    M = u.shape[0]
    out = np.full((M, n_dir), -1.0, np.float32)
    cs = np.empty(n_dir)
    sn = np.empty(n_dir)
    for k in range(n_dir):
        a = 2.0 * np.pi * k / n_dir
        cs[k] = np.cos(a)
        sn[k] = -np.sin(a)
    for m in range(M):
        x0 = u[m]
        y0 = v[m]
        if x0 < 0 or y0 < 0 or x0 >= W or y0 >= H:
            continue
        z = float(depth[y0, x0])
        if z <= 0.0:
            continue
        nr = int(range_mm * fx / z)
        for k in range(n_dir):
            hit = nr + 1
            for t in range(1, nr + 1):
                xi = int(x0 + cs[k] * t + 0.5)
                yi = int(y0 + sn[k] * t + 0.5)
                if xi < 0 or yi < 0 or xi >= W or yi >= H:
                    hit = t
                    break
                d = float(depth[yi, xi])
                if d <= 0.0 or d - z > jump_mm:
                    hit = t
                    break
            out[m, k] = range_mm if hit > nr else hit * z / fx
    return out


@numba.njit(cache=True)
def branch_counts(
    depth: np.ndarray,
    fx: float,
    u: np.ndarray,
    v: np.ndarray,
    radius_mm: float,
    step_mm: float,
    min_exit_mm: float,
    link: int,
) -> tuple[np.ndarray, np.ndarray]:
    """How many body branches leave each reference point at ``radius_mm`` (an endpoint has one).

    depth : (H, W) uint16 foreground depth, mm, 0 outside. u, v : (M,) int reference pixels.
    For each reference p: flood fill (8-connected) from p over the body surface inside the
    region within ``radius_mm`` of p laterally (pixel offsets converted to mm at p's depth,
    ``Δu·z/fx``) and at most ``radius_mm`` deeper than p (nearer is not limited: an endpoint may
    point at the camera, its limb leaves it sideways or away), stepping only between neighbours
    whose depths differ by
    ≤ ``step_mm`` (a surface, not an occlusion edge: a fist held in front of the chest is not
    connected to the chest). The exits are the reached pixels with a connected neighbour
    outside the region; their groups (pixels up to ``link`` px apart joined: the depth noise frays
    the ball's rim) of at least ``min_exit_mm`` worth of pixels (a limb's width, not a
    toe tip poking out) are the branches through
    which the body leaves the region: 1 at a hand, head or foot (its forearm, neck, shin), 2 at an
    elbow or a knee (upper arm and forearm) or in the middle of a limb, 0 for an isolated blob.
    Returns ((M,) int32 branch counts, −1 for a reference off the foreground;
    (M,) float32 length of the widest branch's rim, mm (pixels × mm per pixel): one limb's
    width at a hand or foot, much more where the reference touches the torso).
    """
    H, W = depth.shape
    M = u.shape[0]
    counts = np.full(M, -1, np.int32)
    widest = np.zeros(M, np.float32)
    for m in range(M):
        x0 = u[m]
        y0 = v[m]
        if x0 < 0 or y0 < 0 or x0 >= W or y0 >= H or depth[y0, x0] == 0:
            continue
        z0 = float(depth[y0, x0])
        mmpp = z0 / fx  # mm per pixel at the reference depth
        ri = int(radius_mm / mmpp) + 2
        side = 2 * ri + 1
        # 0 unseen, 1 reached (inside the ball), 2 exit (reached, with a connected neighbour outside)
        state = np.zeros((side, side), np.uint8)
        qx = np.empty(side * side, np.int32)
        qy = np.empty(side * side, np.int32)
        qx[0] = x0
        qy[0] = y0
        state[ri, ri] = 1
        head = 0
        tail = 1
        r2 = radius_mm * radius_mm
        while head < tail:
            x = qx[head]
            y = qy[head]
            head += 1
            dz = float(depth[y, x])
            for oy in range(-1, 2):
                for ox in range(-1, 2):
                    if ox == 0 and oy == 0:
                        continue
                    xn = x + ox
                    yn = y + oy
                    if xn < 0 or yn < 0 or xn >= W or yn >= H:
                        continue
                    dn = float(depth[yn, xn])
                    if dn <= 0.0 or abs(dn - dz) > step_mm:
                        continue
                    lx = xn - x0
                    ly = yn - y0
                    ex = lx * mmpp
                    ey = ly * mmpp
                    if ex * ex + ey * ey > r2 or dn - z0 > radius_mm or lx < -ri or ly < -ri or lx > ri or ly > ri:
                        state[y - y0 + ri, x - x0 + ri] = 2
                        continue
                    if state[ly + ri, lx + ri] == 0:
                        state[ly + ri, lx + ri] = 1
                        qx[tail] = xn
                        qy[tail] = yn
                        tail += 1
        # groups of exit pixels (8-connected)
        n = 0
        for sy in range(side):
            for sx in range(side):
                if state[sy, sx] != 2:
                    continue
                state[sy, sx] = 3
                qx[0] = sx
                qy[0] = sy
                head = 0
                tail = 1
                while head < tail:
                    x = qx[head]
                    y = qy[head]
                    head += 1
                    for oy in range(-link, link + 1):
                        for ox in range(-link, link + 1):
                            xn = x + ox
                            yn = y + oy
                            if 0 <= xn < side and 0 <= yn < side and state[yn, xn] == 2:
                                state[yn, xn] = 3
                                qx[tail] = xn
                                qy[tail] = yn
                                tail += 1
                if tail * mmpp >= min_exit_mm:
                    n += 1
                    if tail * mmpp > widest[m]:
                        widest[m] = tail * mmpp
        counts[m] = n
    return counts, widest


@numba.njit(cache=True)
def forward_kinematics(
    X: np.ndarray,
    lengths: np.ndarray,
    gather: np.ndarray,
    parent: np.ndarray,
    child: np.ndarray,
    key: np.ndarray,
    u: np.ndarray,
    n_points: int,
) -> np.ndarray:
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
            # cos(±0) = 1 and sin(±0) = ±0 exactly: absent and unused axes (an elbow's y and z,
            # the back's x and y) need no trigonometry
            cx, sx = (1.0, ax) if ax == 0.0 else (np.cos(ax), np.sin(ax))
            cy, sy = (1.0, ay) if ay == 0.0 else (np.cos(ay), np.sin(ay))
            cz, sz = (1.0, az) if az == 0.0 else (np.cos(az), np.sin(az))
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
                P[n, ic, i] = P[n, ip, i] + lengths[b] * (
                    F[ic, i, 0] * u[b, 0] + F[ic, i, 1] * u[b, 1] + F[ic, i, 2] * u[b, 2]
                )
    return P


@numba.njit(cache=True)
def bone_cues(
    pts: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    depth: np.ndarray,
    m1: np.ndarray,
    step: int,
    suppression: np.ndarray,
    bone_slot: np.ndarray,
    n_slots: int,
    low: np.ndarray,
    cap: float,
    want_depth: bool,
    want_implicit: bool,
    behind: float = 1e9,
) -> tuple[np.ndarray, np.ndarray]:
    """Depth cue and implicit distance cue of N particles in one pass (same maths as ``tracker.cues``).

    pts (N, S, 3) sample points; K (3, 3); dist (5,); depth (H, W) float32 metres (0 off the
    body); m1 (Hg, Wg) (−1 off the body); suppression (S,); bone_slot (S,) 0..n_slots−1;
    low (S,) bool (torso samples). A sample deeper than the observed surface (hidden behind it)
    costs at most ``behind`` (``tracker.cues.depth_cue``). Returns (depth distances (N,),
    implicit distances (N,)), each the mean over bones of the per-bone mean (Eq. 4.16 / number of bones).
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
                        d = D - (Z - suppression[s])
                        if d < 0.0:
                            d = min(-d, behind)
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


@numba.njit(cache=True)
def capsule_distances(
    P: np.ndarray,
    parent: np.ndarray,
    child: np.ndarray,
    radius: np.ndarray,
    cloud: np.ndarray,
    base: np.ndarray,
    cap: float,
) -> np.ndarray:
    """(N, M) distance of each cloud point to its nearest capsule among the B given bones of each
    of N poses, ``max(‖q − segment‖ − r, 0)``, no more than ``base[m]`` (the point's distance to
    bones not given) and truncated at ``cap``.

    P (N, 19, 3) model points (m); parent, child (B,) point indices; radius (B,) capsule radius
    (m); cloud (M, 3) points (m); base (M,). A bone whose bounding sphere lies farther than the
    best distance so far does not change that point's best (the same result as testing it).
    Bones outer, points inner, without branches: the compiler vectorises the loop over the points.
    """
    N = P.shape[0]
    B = parent.shape[0]
    M = cloud.shape[0]
    out = np.empty((N, M))
    qx = np.ascontiguousarray(cloud[:, 0])
    qy = np.ascontiguousarray(cloud[:, 1])
    qz = np.ascontiguousarray(cloud[:, 2])
    best = np.empty(M)
    for n in range(N):
        for m in range(M):
            best[m] = min(base[m], cap)
        for b in range(B):
            ax, ay, az = P[n, parent[b], 0], P[n, parent[b], 1], P[n, parent[b], 2]
            bx, by, bz = P[n, child[b], 0], P[n, child[b], 1], P[n, child[b], 2]
            c0 = 0.5 * (ax + bx)
            c1 = 0.5 * (ay + by)
            c2 = 0.5 * (az + bz)
            dx, dy, dz = bx - ax, by - ay, bz - az
            L2 = dx * dx + dy * dy + dz * dz
            ext = 0.5 * np.sqrt(L2) + radius[b]
            seg = L2 > 1e-12
            r = radius[b]
            for m in range(M):
                cx = qx[m] - c0
                cy = qy[m] - c1
                cz = qz[m] - c2
                lim = best[m] + ext
                far = cx * cx + cy * cy + cz * cz >= lim * lim
                wx = qx[m] - ax
                wy = qy[m] - ay
                wz = qz[m] - az
                t = (wx * dx + wy * dy + wz * dz) / L2 if seg else 0.0
                t = min(max(t, 0.0), 1.0)
                ex = wx - t * dx
                ey = wy - t * dy
                ez = wz - t * dz
                d = max(np.sqrt(ex * ex + ey * ey + ez * ez) - r, 0.0)
                bm = best[m]
                best[m] = bm if far else min(bm, d)
        for m in range(M):
            out[n, m] = best[m]
    return out


@numba.njit(cache=True)
def coverage(
    P: np.ndarray,
    parent: np.ndarray,
    child: np.ndarray,
    radius: np.ndarray,
    cloud: np.ndarray,
    base: np.ndarray,
    cap: float,
) -> np.ndarray:
    """Data-to-model distance of N particles, (N,): the mean over the cloud of
    :func:`capsule_distances` — how well each pose explains the observed body. ``base`` (M,):
    each point's distance to the bones not tested (+inf when all are). The pure-NumPy
    reference is ``tracker.cues.coverage_slow`` (test oracle)."""
    N, M = P.shape[0], cloud.shape[0]
    out = np.zeros(N)
    if M == 0:
        return out
    d = capsule_distances(P, parent, child, radius, cloud, base, cap)
    for n in range(N):
        out[n] = d[n].sum() / M
    return out


@numba.njit(cache=True)
def capsule_residuals(
    P: np.ndarray, parent: np.ndarray, child: np.ndarray, radius: np.ndarray, cloud: np.ndarray, cap: float
) -> np.ndarray:
    """:func:`capsule_distances` over the given bones alone (no base): (N, M)."""
    return capsule_distances(P, parent, child, radius, cloud, np.full(cloud.shape[0], np.inf), cap)


@numba.njit(cache=True)
def sample_residuals(
    pts: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    depth: np.ndarray,
    dt_px: np.ndarray,
    suppression: np.ndarray,
    cap: float,
    behind: float = 1e9,
) -> np.ndarray:
    """Model → data residuals of bone samples (tracker.refine): (N, S) metres.

    pts (N, S, 3) sample points; K (3, 3); dist (5,) plumb-bob; depth (H, W) float32 metres (0
    off the body); dt_px (H, W) float32 pixels to the nearest body pixel; suppression (S,).
    On the body: observed depth − (sample depth − suppression), clipped to [−min(cap, behind), cap]
    (a sample hidden behind the surface pulls no further than ``behind``); off it (or
    behind the camera / outside the image): the silhouette distance in metres at the sample's
    depth (at least 0.3 m), at most 2·cap. The NumPy reference is ``tracker.refine._sample_residuals_np``.
    """
    N, S = pts.shape[0], pts.shape[1]
    H, W = depth.shape
    k1, k2, p1, p2, k3 = dist[0], dist[1], dist[2], dist[3], dist[4]
    out = np.empty((N, S))
    for n in range(N):
        for s in range(S):
            X, Y, Z = pts[n, s, 0], pts[n, s, 1], pts[n, s, 2]
            if Z <= 1e-6:
                out[n, s] = 2 * cap
                continue
            x, y = X / Z, Y / Z
            r2 = x * x + y * y
            rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            u = int(np.rint(K[0, 0] * xd + K[0, 2]))
            v = int(np.rint(K[1, 1] * yd + K[1, 2]))
            if u < 0:
                u = 0
            elif u >= W:
                u = W - 1
            if v < 0:
                v = 0
            elif v >= H:
                v = H - 1
            D = depth[v, u]
            if D > 0:
                d = D - (Z - suppression[s])
                lo = -min(cap, behind)
                if d > cap:
                    d = cap
                elif d < lo:
                    d = lo
            else:
                d = dt_px[v, u] * max(Z, 0.3) / K[0, 0]
                if d > 2 * cap:
                    d = 2 * cap
            out[n, s] = d
    return out


@numba.njit(cache=True)
def sample_points(P: np.ndarray, parent: np.ndarray, child: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points along bones: P (N, 19, 3), parent/child (S,) point indices, t (S,) → (N, S, 3)
    (same as ``tracker.skeleton.sample_points_np``)."""
    N, S = P.shape[0], parent.shape[0]
    out = np.empty((N, S, 3))
    for n in range(N):
        for s in range(S):
            a, c, f = parent[s], child[s], t[s]
            for i in range(3):
                out[n, s, i] = P[n, a, i] + (P[n, c, i] - P[n, a, i]) * f
    return out


# --- the particle filter's per-partition work in one compiled call (tracker.pf) -------------------
# Each kernel below does, in one call, what the NumPy code it names does in many small array
# operations, with the same floating-point operations in the same order (the results are equal
# bit for bit; tests/tracker/test_pf_kernels.py compares them with their NumPy references).


@numba.njit(cache=True)
def reflect_into(X: np.ndarray, idx: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """In place, ``X[:, idx] = tracker.skeleton.reflect(X[:, idx], LIMITS, idx)``: X (N, D);
    idx (k,) columns; lo, hi (k,) their limits."""
    for n in range(X.shape[0]):
        for j in range(idx.shape[0]):
            c = idx[j]
            x = X[n, c]
            if x > hi[j]:
                x = 2 * hi[j] - x
            if x < lo[j]:
                x = 2 * lo[j] - x
            X[n, c] = min(max(x, lo[j]), hi[j])


@numba.njit(cache=True)
def systematic(W: np.ndarray, M: int, u: float) -> np.ndarray:
    """``tracker.resample.systematic`` with its one uniform draw ``u`` given: (M,) ancestors."""
    N = W.shape[0]
    c = np.cumsum(W)
    p = np.empty(M)
    for m in range(M):
        p[m] = (u + m) / M
    a = np.searchsorted(c, p)
    for m in range(M):
        if a[m] > N - 1:
            a[m] = N - 1
    return a


@numba.njit(cache=True)
def diffuse(X: np.ndarray, Z: np.ndarray, idx: np.ndarray, sig: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Zero-order dynamics in place (tracker.pf): ``X[:, idx] += Z * sig`` then reflected at the
    limits lo, hi (k,); Z (N, k) standard normal draws, sig (k,)."""
    for n in range(X.shape[0]):
        for j in range(idx.shape[0]):
            X[n, idx[j]] = X[n, idx[j]] + Z[n, j] * sig[j]
    reflect_into(X, idx, lo, hi)


@numba.njit(cache=True)
def _add_rescaled(total: np.ndarray, d: np.ndarray, alpha: float) -> None:
    """total += alpha · ``tracker.cues.rescale(d)``."""
    lo = d.min()
    hi = d.max()
    if hi - lo < 1e-12:
        for n in range(d.shape[0]):
            total[n] = total[n] + alpha * 0.0
        return
    for n in range(d.shape[0]):
        total[n] = total[n] + alpha * ((d[n] - lo) / (hi - lo))


@numba.njit(cache=True)
def weigh(
    X: np.ndarray,
    lengths: np.ndarray,
    gather: np.ndarray,
    parent: np.ndarray,
    child: np.ndarray,
    key: np.ndarray,
    u: np.ndarray,
    n_points: int,
    s_par: np.ndarray,
    s_chi: np.ndarray,
    s_t: np.ndarray,
    s_sup: np.ndarray,
    s_slot: np.ndarray,
    n_slots: int,
    s_low: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    depth: np.ndarray,
    m1: np.ndarray,
    step: int,
    depth_cap: float,
    depth_behind: float,
    alpha_depth: float,
    alpha_implicit: float,
    cloud: np.ndarray,
    alpha_coverage: float,
    mv_par: np.ndarray,
    mv_chi: np.ndarray,
    mv_rad: np.ndarray,
    ot_par: np.ndarray,
    ot_chi: np.ndarray,
    ot_rad: np.ndarray,
    lo_all: np.ndarray,
    hi_all: np.ndarray,
    cov_cap: float,
    ep_pt: np.ndarray,
    ep_sup: np.ndarray,
    ep_obs: np.ndarray,
    alpha_explicit: float,
    neg_ln_a: float,
) -> np.ndarray:
    """Log-weights (N,) of N particle states X (N, 28): ``tracker.pf.ParticleFilter._weigh_np``
    (forward kinematics, bone samples, coverage, depth, implicit and explicit cues, each rescaled
    over the particles, ``log w = −ln A · Σ α_c d_c``) in one call.

    FK arguments as :func:`forward_kinematics`; s_* (S,) the bone samples (parent/child point,
    fraction, suppression, bone slot, torso flag); depth_behind: :func:`bone_cues` ``behind``; cloud (M, 3) (M = 0 or alpha_coverage 0: no
    coverage term); mv_* the capsules the partition moves, ot_* the others (taken from the
    particles' mean pose reflected at lo_all, hi_all (28,); none: all bones are tested); ep_pt
    (E,) model point of each detected endpoint, ep_sup (E,) its suppression, ep_obs (E, 3) the
    detection (E = 0 or alpha_explicit 0: no explicit term).
    """
    N = X.shape[0]
    P = forward_kinematics(X, lengths, gather, parent, child, key, u, n_points)
    total = np.zeros(N)
    terms = 0
    M = cloud.shape[0]
    if alpha_coverage > 0 and M > 0:
        base = np.full(M, np.inf)
        pts_c = cloud
        if ot_par.shape[0] > 0:
            xm = np.zeros((1, X.shape[1]))
            for n in range(N):
                for j in range(X.shape[1]):
                    xm[0, j] += X[n, j]
            for j in range(X.shape[1]):
                xm[0, j] = xm[0, j] / N
            reflect_into(xm, np.arange(X.shape[1]), lo_all, hi_all)
            Pm = forward_kinematics(xm, lengths, gather, parent, child, key, u, n_points)
            b_all = capsule_distances(Pm, ot_par, ot_chi, ot_rad, cloud, np.full(M, np.inf), np.inf)[0]
            nk = 0
            for m in range(M):
                if b_all[m] > 0:
                    nk += 1
            pts_c = np.empty((nk, 3))
            base = np.empty(nk)
            k = 0
            for m in range(M):
                if b_all[m] > 0:
                    pts_c[k, 0] = cloud[m, 0]
                    pts_c[k, 1] = cloud[m, 1]
                    pts_c[k, 2] = cloud[m, 2]
                    base[k] = b_all[m]
                    k += 1
        dc = coverage(P, mv_par, mv_chi, mv_rad, pts_c, base, cov_cap)
        _add_rescaled(total, dc, alpha_coverage)
        terms += 1
    want_d = alpha_depth > 0
    want_i = alpha_implicit > 0
    if want_d or want_i:
        pts = sample_points(P, s_par, s_chi, s_t)
        dd, di = bone_cues(
            pts, K, dist, depth, m1, step, s_sup, s_slot, n_slots, s_low, depth_cap, want_d, want_i, depth_behind
        )
        if want_d:
            _add_rescaled(total, dd, alpha_depth)
            terms += 1
        if want_i:
            _add_rescaled(total, di, alpha_implicit)
            terms += 1
    E = ep_pt.shape[0]
    if alpha_explicit > 0 and E > 0:
        de = np.empty(N)
        for n in range(N):
            s = 0.0
            for e in range(E):
                j = ep_pt[e]
                dx = P[n, j, 0] - ep_obs[e, 0]
                dy = P[n, j, 1] - ep_obs[e, 1]
                dz = (P[n, j, 2] - ep_sup[e]) - ep_obs[e, 2]
                s += np.sqrt((dx * dx + dy * dy) + dz * dz)
            de[n] = s
        _add_rescaled(total, de, alpha_explicit)
        terms += 1
    if terms == 0:
        return np.zeros(N)
    for n in range(N):
        total[n] = neg_ln_a * total[n]
    return total


@numba.njit(cache=True)
def refine_residuals(
    X: np.ndarray,
    lengths: np.ndarray,
    gather: np.ndarray,
    parent: np.ndarray,
    child: np.ndarray,
    key: np.ndarray,
    u: np.ndarray,
    n_points: int,
    c_par: np.ndarray,
    c_chi: np.ndarray,
    c_rad: np.ndarray,
    cloud: np.ndarray,
    s_par: np.ndarray,
    s_chi: np.ndarray,
    s_t: np.ndarray,
    s_sup: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    depth: np.ndarray,
    dt_px: np.ndarray,
    cap: float,
    behind: float,
    x_prior: np.ndarray,
    w_prior: np.ndarray,
    act: np.ndarray,
) -> np.ndarray:
    """(B, M + S + A) residual vectors of B states X (B, 28) in one call: ``tracker.refine._residuals_np``
    (capsule distances of the M cloud points / √M, bone-sample residuals / √S, prior
    ``(X[:, act] − x_prior[act]) · w_prior``)."""
    B = X.shape[0]
    M = cloud.shape[0]
    P = forward_kinematics(X, lengths, gather, parent, child, key, u, n_points)
    rc = capsule_distances(P, c_par, c_chi, c_rad, cloud, np.full(M, np.inf), cap)
    pts = sample_points(P, s_par, s_chi, s_t)
    S = pts.shape[1]
    rs = sample_residuals(pts, K, dist, depth, dt_px, s_sup, cap, behind)
    A = act.shape[0]
    out = np.empty((B, M + S + A))
    qm = np.sqrt(M)
    qs = np.sqrt(S)
    for b in range(B):
        for m in range(M):
            out[b, m] = rc[b, m] / qm
        for s in range(S):
            out[b, M + s] = rs[b, s] / qs
        for a in range(A):
            out[b, M + S + a] = (X[b, act[a]] - x_prior[act[a]]) * w_prior[a]
    return out
