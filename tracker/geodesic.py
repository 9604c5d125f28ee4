"""Geodesic extremities of the body surface (beyond the thesis; the detector's endpoint finder).

The body surface is a graph on a grid of the foreground depth image whose cell is a fixed
metric size at the body's depth (``cell_mm``, so 320×240 and 640×480 images give the same
graph of the same body): one node per sampled pixel, 8-neighbour edges between nodes whose
depths differ by at most ``jump_mm`` (a surface, not an occlusion edge: a fist held well in
front of the chest is not joined to the chest), weighted by the 3D distance of the two
back-projected points. Geodesic distance on this graph follows the body: from the body's
centre the head, hands and feet are its local maxima (the accumulative geodesic extrema of
Plagemann et al., ICRA 2010: the farthest node from the centre, then the farthest from the
centre and the extrema found so far, …), which do not depend on a disc reaching the
shoulders or on the feet being cut flat at the floor.

Kernels (numba): :func:`relax` (multi-source Dijkstra into an existing distance field, with an
optional bound), :func:`components` (connected components with the same edge rule). Their
slow oracles are in ``tests/tracker/test_detect_geodesic.py`` (SciPy's csgraph Dijkstra on the
same graph).
"""

from __future__ import annotations

import numba
import numpy as np

_DI = np.array([-1, -1, -1, 0, 0, 1, 1, 1], np.int64)
_DJ = np.array([-1, 0, 1, -1, 1, -1, 0, 1], np.int64)


@numba.njit(cache=True)
def relax(
    P: np.ndarray, valid: np.ndarray, dist: np.ndarray, seeds: np.ndarray, jump: float, limit: float, wz: float = 1.0
) -> int:
    """Dijkstra from ``seeds`` into ``dist`` (in place): dist[n] = min(dist[n], geodesic to a seed).

    P : (Hg, Wg, 3) float64 node positions, metres. valid : (Hg, Wg) bool nodes on the body.
    dist : (Hg, Wg) float64, +inf where unknown; each seed (flat index into Hg·Wg) is set to 0.
    An edge joins 8-neighbours that are both valid and whose z differ by ≤ ``jump`` (metres);
    its weight is the 3D distance. Nodes farther than ``limit`` are not expanded (inf: no bound).
    Returns the number of nodes settled.
    """
    Hg, Wg = valid.shape
    cap = 8 * Hg * Wg + seeds.shape[0] + 1
    hd = np.empty(cap)
    hn = np.empty(cap, np.int64)
    size = 0
    for s in seeds:
        i, j = s // Wg, s % Wg
        if not valid[i, j]:
            continue
        dist[i, j] = 0.0
        # push (0, s)
        k = size
        size += 1
        hd[k] = 0.0
        hn[k] = s
        while k > 0:
            p = (k - 1) // 2
            if hd[p] <= hd[k]:
                break
            hd[p], hd[k] = hd[k], hd[p]
            hn[p], hn[k] = hn[k], hn[p]
            k = p
    settled = 0
    while size > 0:
        d = hd[0]
        n = hn[0]
        size -= 1
        hd[0] = hd[size]
        hn[0] = hn[size]
        k = 0
        while True:
            a = 2 * k + 1
            if a >= size:
                break
            b = a + 1
            c = b if (b < size and hd[b] < hd[a]) else a
            if hd[k] <= hd[c]:
                break
            hd[c], hd[k] = hd[k], hd[c]
            hn[c], hn[k] = hn[k], hn[c]
            k = c
        i, j = n // Wg, n % Wg
        if d > dist[i, j] or d > limit:
            continue
        settled += 1
        for e in range(8):
            ii = i + _DI[e]
            jj = j + _DJ[e]
            if ii < 0 or jj < 0 or ii >= Hg or jj >= Wg or not valid[ii, jj]:
                continue
            dz = P[ii, jj, 2] - P[i, j, 2]
            if dz > jump or -dz > jump:
                continue
            dx = P[ii, jj, 0] - P[i, j, 0]
            dy = P[ii, jj, 1] - P[i, j, 1]
            nd = d + np.sqrt(dx * dx + dy * dy + wz * wz * dz * dz)
            if nd < dist[ii, jj]:
                dist[ii, jj] = nd
                k = size
                size += 1
                hd[k] = nd
                hn[k] = ii * Wg + jj
                while k > 0:
                    p = (k - 1) // 2
                    if hd[p] <= hd[k]:
                        break
                    hd[p], hd[k] = hd[k], hd[p]
                    hn[p], hn[k] = hn[k], hn[p]
                    k = p
    return settled


@numba.njit(cache=True)
def components(P: np.ndarray, valid: np.ndarray, jump: float) -> tuple[np.ndarray, int]:
    """Connected components of the surface graph (edge rule of :func:`relax`).

    Returns ((Hg, Wg) int32 labels, −1 off the body, 0..n−1 on it; n).
    """
    Hg, Wg = valid.shape
    lab = np.full((Hg, Wg), -1, np.int32)
    q = np.empty(Hg * Wg, np.int64)
    n = 0
    for i0 in range(Hg):
        for j0 in range(Wg):
            if not valid[i0, j0] or lab[i0, j0] >= 0:
                continue
            lab[i0, j0] = n
            q[0] = i0 * Wg + j0
            head = 0
            tail = 1
            while head < tail:
                i, j = q[head] // Wg, q[head] % Wg
                head += 1
                for e in range(8):
                    ii = i + _DI[e]
                    jj = j + _DJ[e]
                    if ii < 0 or jj < 0 or ii >= Hg or jj >= Wg or not valid[ii, jj] or lab[ii, jj] >= 0:
                        continue
                    dz = P[ii, jj, 2] - P[i, j, 2]
                    if dz > jump or -dz > jump:
                        continue
                    lab[ii, jj] = n
                    q[tail] = ii * Wg + jj
                    tail += 1
            n += 1
    return lab, n


def surface_grid(
    depth_fg: np.ndarray,
    K: np.ndarray,
    step: int,
    gi0: int = 0,
    gi1: int | None = None,
    gj0: int = 0,
    gj1: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes of the surface graph: every ``step``-th pixel of the foreground depth (mm, 0 off).

    Grid rows/columns are those of ``m_maps`` (pixel = index × step), optionally only rows
    gi0:gi1 and columns gj0:gj1 (the body's bounding box). Returns (P (Hg, Wg, 3) float64
    metres — pinhole back-projection, no distortion: the graph only needs local distances —,
    valid (Hg, Wg) bool, pixel (Hg, Wg, 2) int (u, v) of each node).
    """
    Z = (
        depth_fg[
            gi0 * step : None if gi1 is None else gi1 * step : step,
            gj0 * step : None if gj1 is None else gj1 * step : step,
        ].astype(np.float64)
        / 1000.0
    )
    Hg, Wg = Z.shape
    v = ((gi0 + np.arange(Hg)) * step)[:, None].astype(np.float64)
    u = ((gj0 + np.arange(Wg)) * step)[None, :].astype(np.float64)
    P = np.empty((Hg, Wg, 3))
    P[..., 0] = (u - K[0, 2]) / K[0, 0] * Z
    P[..., 1] = (v - K[1, 2]) / K[1, 1] * Z
    P[..., 2] = Z
    px = np.empty((Hg, Wg, 2), np.int64)
    px[..., 0] = np.broadcast_to(u.astype(np.int64), (Hg, Wg))
    px[..., 1] = np.broadcast_to(v.astype(np.int64), (Hg, Wg))
    return P, Z > 0, px


def centre_seed(P: np.ndarray, valid: np.ndarray, jump: float) -> tuple[int, np.ndarray]:
    """The graph's source: the node of the largest component nearest (in the image) to its centroid.

    The largest component is the body (an island — a hand far in front of the chest — is not
    where the body's centre lies). Returns (flat node index, (Hg, Wg) bool mask of that component).
    """
    lab, n = components(P, valid, jump)
    if n == 0:
        return -1, np.zeros_like(valid)
    big = int(np.argmax(np.bincount(lab[lab >= 0].ravel())))
    comp = lab == big
    ii, jj = np.nonzero(comp)
    ci, cj = ii.mean(), jj.mean()
    k = int(np.argmin((ii - ci) ** 2 + (jj - cj) ** 2))
    return int(ii[k] * valid.shape[1] + jj[k]), comp


def extrema(
    P: np.ndarray, valid: np.ndarray, seed: int, jump: float, n_max: int, min_sep: float, wz: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Accumulative geodesic extrema from ``seed`` (Plagemann et al. 2010).

    Repeatedly takes the node farthest (geodesically) from the seed and the extrema found so
    far, while that distance (its *separation*) is at least ``min_sep`` metres, at most
    ``n_max`` times. Returns (flat node indices (E,), separations (E,), geodesic distance from the
    seed (E,)) in the order found, plus nothing else; distances in metres.
    """
    idx, sep, geo, n = _extrema(P, valid, int(seed), float(jump), int(n_max), float(min_sep), float(wz))
    return idx[:n].copy(), sep[:n].copy(), geo[:n].copy()


@numba.njit(cache=True)
def _extrema(
    P: np.ndarray, valid: np.ndarray, seed: int, jump: float, n_max: int, min_sep: float, wz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The loop of :func:`extrema`, compiled: (n_max,) indices, separations, distances from the
    seed, and how many were found. The farthest node is the first maximum (np.argmax's rule)
    of the finite distances (unreached nodes count as −1)."""
    dist = np.full(valid.shape, np.inf)
    src = np.empty(1, np.int64)
    src[0] = seed
    relax(P, valid, dist, src, jump, np.inf, wz)
    g0 = dist.copy().ravel()
    flat = dist.reshape(dist.size)  # a view: relax updates dist in place
    idx = np.empty(n_max, np.int64)
    sep = np.empty(n_max)
    geo = np.empty(n_max)
    found = 0
    for _ in range(n_max):
        best = -np.inf
        n = 0
        for i in range(flat.shape[0]):
            v = flat[i] if np.isfinite(flat[i]) else -1.0
            if v > best:
                best = v
                n = i
        if best < min_sep:
            break
        idx[found] = n
        sep[found] = best
        geo[found] = g0[n]
        found += 1
        src[0] = n
        relax(P, valid, dist, src, jump, np.inf, wz)
    return idx, sep, geo, found


def ball(P: np.ndarray, valid: np.ndarray, tip: int, jump: float, radius: float, wz: float = 1.0) -> np.ndarray:
    """(Hg, Wg) geodesic distance from node ``tip``, +inf beyond ``radius`` (bounded Dijkstra)."""
    dist = np.full(valid.shape, np.inf)
    relax(P, valid, dist, np.array([tip], np.int64), jump, radius, wz)
    dist[dist > radius] = np.inf
    return dist


@numba.njit(cache=True)
def _quantile_sorted(a: np.ndarray, q: float) -> float:
    """numpy's default (linear) quantile of an ascending array."""
    n = a.shape[0]
    pos = q * (n - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, n - 1)
    return a[lo] + (pos - lo) * (a[hi] - a[lo])


@numba.njit(cache=True)
def part_stats(
    P: np.ndarray,
    valid: np.ndarray,
    pix: np.ndarray,
    tips: np.ndarray,
    jump: float,
    radii: np.ndarray,
    thin_radius: float,
    quantile: float,
    cell_area: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The surface around each tip: mean pixel and depth quantile within each radius, thinness.

    P, valid as :func:`relax`; pix (Hg, Wg, 2) node pixels; tips (E,) flat node indices;
    radii (R,) geodesic radii (metres); cell_area (Hg, Wg) m² of surface per node (its footprint).
    For each tip a bounded Dijkstra (:func:`relax`, limit = the largest radius or thin_radius).
    Returns (px (E, R, 2) mean (u, v) of the nodes within each radius, z (E, R) the ``quantile``
    of their depths (numpy's linear rule), thin (E,) area within ``thin_radius`` / thin_radius²).
    """
    Hg, Wg = valid.shape
    E = tips.shape[0]
    Rn = radii.shape[0]
    lim = thin_radius
    for r in radii:
        lim = max(lim, r)
    px = np.zeros((E, Rn, 2))
    z = np.zeros((E, Rn))
    thin = np.zeros(E)
    dist = np.full((Hg, Wg), np.inf)
    seed = np.empty(1, np.int64)
    buf = np.empty(Hg * Wg)
    for e in range(E):
        dist[:, :] = np.inf
        seed[0] = tips[e]
        relax(P, valid, dist, seed, jump, lim, 1.0)
        a = 0.0
        for i in range(Hg):
            for j in range(Wg):
                if dist[i, j] <= thin_radius:
                    a += cell_area[i, j]
        thin[e] = a / (thin_radius * thin_radius)
        for k in range(Rn):
            n = 0
            su = 0.0
            sv = 0.0
            for i in range(Hg):
                for j in range(Wg):
                    if dist[i, j] <= radii[k]:
                        su += pix[i, j, 0]
                        sv += pix[i, j, 1]
                        buf[n] = P[i, j, 2]
                        n += 1
            px[e, k, 0] = su / n
            px[e, k, 1] = sv / n
            z[e, k] = _quantile_sorted(np.sort(buf[:n]), quantile)
    return px, z, thin
