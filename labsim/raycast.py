"""Z-buffered ray casting of capsules, ellipsoids, boxes and planes through the real lens (numba).

One ray per *recorded* (distorted) pixel: ``rays[v, u] = (x, y)`` are the undistorted
normalised coordinates of that pixel (labsim.optics.Optics.rays), the ray is
``(x, y, 1)`` from the camera centre, so the ray parameter of a hit *is* its depth z
(the Z-axis projection the Kinect reports, thesis §6.4.1). Each primitive is only
tested on the pixels of its projected bounding box (bounding sphere → normalised
rectangle → distorted pixel rectangle), which keeps a body frame to a few ms.

API
---
``render(rays, optics, prims, depth, mat, nrm)`` fills, in place, ``depth`` (H, W) float32
(metres, +inf = nothing hit), ``mat`` (H, W) int16 material id, ``nrm`` (H, W, 3) float32
unit normals (camera frame), keeping the nearest hit (z-buffer: call it again with more
primitives to composite). ``prims`` is a ``CamPrims`` of camera-frame arrays:
capsules (Nc, 7) [a, b, r]; ellipsoids (Ne, 15) [c, R row-major, semi-axes];
boxes (Nb, 15) [c, R row-major, half-sizes]; planes (Np, 4) [n, d] (n·p = d) and
int32 material arrays for each.
``render_slow`` is an independent pure-numpy path (every primitive on every pixel) used
by the tests as an oracle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class CamPrims:
    """Camera-frame primitives (metres); see the module docstring for the layouts."""

    caps: np.ndarray
    cap_mat: np.ndarray
    ells: np.ndarray
    ell_mat: np.ndarray
    boxes: np.ndarray
    box_mat: np.ndarray
    planes: np.ndarray
    plane_mat: np.ndarray


def empty_prims() -> CamPrims:
    z = np.zeros(0, np.int32)
    return CamPrims(np.zeros((0, 7)), z, np.zeros((0, 15)), z, np.zeros((0, 15)), z, np.zeros((0, 4)), z)


@nb.njit(cache=True, inline="always")
def _distort(x, y, k1, k2, p1, p2, k3):
    r2 = x * x + y * y
    rad = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
    return x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y


@nb.njit(cache=True)
def _bbox(cx, cy, cz, R, cam, H, W):
    """Pixel bbox (u0, u1, v0, v1) of a sphere (camera frame); full image if near/behind camera."""
    if cz - R < 0.02:
        return 0, W - 1, 0, H - 1
    za, zb = cz - R, cz + R
    x0 = min((cx - R) / za, (cx - R) / zb)
    x1 = max((cx + R) / za, (cx + R) / zb)
    y0 = min((cy - R) / za, (cy - R) / zb)
    y1 = max((cy + R) / za, (cy + R) / zb)
    fx, fy, ccx, ccy, k1, k2, p1, p2, k3 = cam[0], cam[1], cam[2], cam[3], cam[4], cam[5], cam[6], cam[7], cam[8]
    umin, umax, vmin, vmax = 1e9, -1e9, 1e9, -1e9
    n = 12
    for i in range(n + 1):
        a = i / n
        for x, y in (
            (x0 + a * (x1 - x0), y0),
            (x0 + a * (x1 - x0), y1),
            (x0, y0 + a * (y1 - y0)),
            (x1, y0 + a * (y1 - y0)),
        ):
            xd, yd = _distort(x, y, k1, k2, p1, p2, k3)
            u = fx * xd + ccx
            v = fy * yd + ccy
            umin = min(umin, u)
            umax = max(umax, u)
            vmin = min(vmin, v)
            vmax = max(vmax, v)
    u0 = max(0, int(np.floor(umin)) - 2)
    u1 = min(W - 1, int(np.ceil(umax)) + 2)
    v0 = max(0, int(np.floor(vmin)) - 2)
    v1 = min(H - 1, int(np.ceil(vmax)) + 2)
    return u0, u1, v0, v1


@nb.njit(cache=True, inline="always")
def _hit_capsule(dx, dy, dz, ax, ay, az, bx, by, bz, r):
    """Nearest t > 0 along unit ray d from the origin; returns (t, nx, ny, nz) or t < 0."""
    bax, bay, baz = bx - ax, by - ay, bz - az
    oax, oay, oaz = -ax, -ay, -az
    baba = bax * bax + bay * bay + baz * baz
    bard = bax * dx + bay * dy + baz * dz
    baoa = bax * oax + bay * oay + baz * oaz
    rdoa = dx * oax + dy * oay + dz * oaz
    oaoa = oax * oax + oay * oay + oaz * oaz
    a = baba - bard * bard
    b = baba * rdoa - baoa * bard
    c = baba * oaoa - baoa * baoa - r * r * baba
    h = b * b - a * c
    if h >= 0.0 and a > 1e-12:
        t = (-b - np.sqrt(h)) / a
        y = baoa + t * bard
        if y > 0.0 and y < baba and t > 0.0:
            px, py, pz = t * dx, t * dy, t * dz
            s = y / baba
            nx = px - (ax + s * bax)
            ny = py - (ay + s * bay)
            nz = pz - (az + s * baz)
            return t, nx / r, ny / r, nz / r
    # caps
    best = -1.0
    bnx, bny, bnz = 0.0, 0.0, 0.0
    for k in range(2):
        if k == 0:
            sx, sy, sz = ax, ay, az
        else:
            sx, sy, sz = bx, by, bz
        ocx, ocy, ocz = -sx, -sy, -sz
        bb = dx * ocx + dy * ocy + dz * ocz
        cc = ocx * ocx + ocy * ocy + ocz * ocz - r * r
        hh = bb * bb - cc
        if hh > 0.0:
            t = -bb - np.sqrt(hh)
            if t > 0.0 and (best < 0.0 or t < best):
                best = t
                bnx, bny, bnz = (t * dx - sx) / r, (t * dy - sy) / r, (t * dz - sz) / r
    return best, bnx, bny, bnz


@nb.njit(cache=True, inline="always")
def _hit_ellipsoid(dx, dy, dz, e):
    """e: [c(3), R(9 row-major), s(3)]; ray d (not necessarily unit) from the origin; returns t along d."""
    cx, cy, cz = e[0], e[1], e[2]
    # local = R^T (p - c) / s
    ox = (-(cx) * e[3] - cy * e[6] - cz * e[9]) / e[12]
    oy = (-(cx) * e[4] - cy * e[7] - cz * e[10]) / e[13]
    oz = (-(cx) * e[5] - cy * e[8] - cz * e[11]) / e[14]
    lx = (dx * e[3] + dy * e[6] + dz * e[9]) / e[12]
    ly = (dx * e[4] + dy * e[7] + dz * e[10]) / e[13]
    lz = (dx * e[5] + dy * e[8] + dz * e[11]) / e[14]
    a = lx * lx + ly * ly + lz * lz
    b = ox * lx + oy * ly + oz * lz
    c = ox * ox + oy * oy + oz * oz - 1.0
    h = b * b - a * c
    if h < 0.0:
        return -1.0, 0.0, 0.0, 0.0
    t = (-b - np.sqrt(h)) / a
    if t <= 0.0:
        return -1.0, 0.0, 0.0, 0.0
    qx, qy, qz = (ox + t * lx) / e[12], (oy + t * ly) / e[13], (oz + t * lz) / e[14]
    nx = e[3] * qx + e[4] * qy + e[5] * qz
    ny = e[6] * qx + e[7] * qy + e[8] * qz
    nz = e[9] * qx + e[10] * qy + e[11] * qz
    n = np.sqrt(nx * nx + ny * ny + nz * nz)
    return t, nx / n, ny / n, nz / n


@nb.njit(cache=True, inline="always")
def _hit_box(dx, dy, dz, e):
    """e: [c(3), R(9), half(3)]; slab test; returns t along d and the face normal."""
    cx, cy, cz = e[0], e[1], e[2]
    tmin, tmax = -1e30, 1e30
    axis, sgn = 0, 1.0
    for k in range(3):
        ux, uy, uz = e[3 + k], e[6 + k], e[9 + k]  # column k
        o = -(cx * ux + cy * uy + cz * uz)
        d = dx * ux + dy * uy + dz * uz
        hk = e[12 + k]
        if abs(d) < 1e-12:
            if o < -hk or o > hk:
                return -1.0, 0.0, 0.0, 0.0
            continue
        t1 = (-hk - o) / d
        t2 = (hk - o) / d
        s = -1.0
        if t1 > t2:
            t1, t2 = t2, t1
            s = 1.0
        if t1 > tmin:
            tmin = t1
            axis, sgn = k, s
        if t2 < tmax:
            tmax = t2
        if tmin > tmax:
            return -1.0, 0.0, 0.0, 0.0
    if tmin <= 0.0:
        return -1.0, 0.0, 0.0, 0.0
    return tmin, sgn * e[3 + axis], sgn * e[6 + axis], sgn * e[9 + axis]


@nb.njit(cache=True)
def _render(rays, cam, caps, cap_mat, ells, ell_mat, boxes, box_mat, planes, plane_mat, depth, mat, nrm):
    H, W = depth.shape
    for i in range(caps.shape[0]):
        c = caps[i]
        mx, my, mz = 0.5 * (c[0] + c[3]), 0.5 * (c[1] + c[4]), 0.5 * (c[2] + c[5])
        hl = 0.5 * np.sqrt((c[3] - c[0]) ** 2 + (c[4] - c[1]) ** 2 + (c[5] - c[2]) ** 2)
        u0, u1, v0, v1 = _bbox(mx, my, mz, hl + c[6], cam, H, W)
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                x, y = rays[v, u, 0], rays[v, u, 1]
                L = np.sqrt(x * x + y * y + 1.0)
                t, nx, ny, nz = _hit_capsule(x / L, y / L, 1.0 / L, c[0], c[1], c[2], c[3], c[4], c[5], c[6])
                if t > 0.0:
                    z = t / L
                    if z < depth[v, u]:
                        depth[v, u] = z
                        mat[v, u] = cap_mat[i]
                        nrm[v, u, 0], nrm[v, u, 1], nrm[v, u, 2] = nx, ny, nz
    for i in range(ells.shape[0]):
        e = ells[i]
        R = max(e[12], max(e[13], e[14]))
        u0, u1, v0, v1 = _bbox(e[0], e[1], e[2], R, cam, H, W)
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                t, nx, ny, nz = _hit_ellipsoid(rays[v, u, 0], rays[v, u, 1], 1.0, e)
                if t > 0.0 and t < depth[v, u]:
                    depth[v, u] = t
                    mat[v, u] = ell_mat[i]
                    nrm[v, u, 0], nrm[v, u, 1], nrm[v, u, 2] = nx, ny, nz
    for i in range(boxes.shape[0]):
        e = boxes[i]
        R = np.sqrt(e[12] ** 2 + e[13] ** 2 + e[14] ** 2)
        u0, u1, v0, v1 = _bbox(e[0], e[1], e[2], R, cam, H, W)
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                t, nx, ny, nz = _hit_box(rays[v, u, 0], rays[v, u, 1], 1.0, e)
                if t > 0.0 and t < depth[v, u]:
                    depth[v, u] = t
                    mat[v, u] = box_mat[i]
                    nrm[v, u, 0], nrm[v, u, 1], nrm[v, u, 2] = nx, ny, nz
    for i in range(planes.shape[0]):
        n0, n1, n2, d0 = planes[i, 0], planes[i, 1], planes[i, 2], planes[i, 3]
        for v in range(H):
            for u in range(W):
                den = n0 * rays[v, u, 0] + n1 * rays[v, u, 1] + n2
                if abs(den) > 1e-12:
                    t = d0 / den
                    if t > 0.0 and t < depth[v, u]:
                        depth[v, u] = t
                        mat[v, u] = plane_mat[i]
                        s = -1.0 if den > 0 else 1.0
                        nrm[v, u, 0], nrm[v, u, 1], nrm[v, u, 2] = s * n0, s * n1, s * n2


def cam_params(optics) -> np.ndarray:
    """(9,) [fx, fy, cx, cy, k1, k2, p1, p2, k3] for the kernels."""
    return np.array([optics.fx, optics.fy, optics.cx, optics.cy, *optics.dist], dtype=np.float64)


def render(rays: np.ndarray, optics, prims: CamPrims, depth: np.ndarray, mat: np.ndarray, nrm: np.ndarray) -> None:
    """Z-buffer ``prims`` into depth/mat/nrm in place (see module docstring)."""
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    i = lambda a: np.ascontiguousarray(a, dtype=np.int32)  # noqa: E731
    _render(
        rays,
        cam_params(optics),
        f(prims.caps).reshape(-1, 7),
        i(prims.cap_mat),
        f(prims.ells).reshape(-1, 15),
        i(prims.ell_mat),
        f(prims.boxes).reshape(-1, 15),
        i(prims.box_mat),
        f(prims.planes).reshape(-1, 4),
        i(prims.plane_mat),
        depth,
        mat,
        nrm,
    )


def render_slow(rays: np.ndarray, prims: CamPrims) -> np.ndarray:
    """Independent oracle: (H, W) depth of capsules and ellipsoids by brute-force numpy (no bboxes).

    Capsule: nearest of (infinite cylinder hit within the segment, two sphere hits);
    ellipsoid: quadratic in the unit-sphere space.
    """
    H, W, _ = rays.shape
    d = np.concatenate([rays, np.ones((H, W, 1))], axis=-1).reshape(-1, 3)
    best = np.full(d.shape[0], np.inf)

    def sphere(c, r):
        b = d @ c
        cc = c @ c - r * r
        a = (d * d).sum(1)
        h = b * b - a * cc
        t = np.where(h >= 0, (b - np.sqrt(np.maximum(h, 0))) / a, np.inf)
        return np.where(t > 0, t, np.inf)

    for c in prims.caps:
        a, b, r = c[:3], c[3:6], c[6]
        ax = (b - a) / np.linalg.norm(b - a)
        # |(t d - a) - ((t d - a)·ax) ax|^2 = r^2
        dp = d - (d @ ax)[:, None] * ax
        ap = -a - (-a @ ax) * ax
        A = (dp * dp).sum(1)
        B = 2 * (dp @ ap)
        C = ap @ ap - r * r
        h = B * B - 4 * A * C
        t = np.where(h >= 0, (-B - np.sqrt(np.maximum(h, 0))) / (2 * A), np.inf)
        s = (np.where(np.isfinite(t), t, 0.0)[:, None] * d - a) @ ax
        t = np.where((s > 0) & (s < np.linalg.norm(b - a)) & (t > 0), t, np.inf)
        best = np.minimum(best, np.minimum(t, np.minimum(sphere(a, r), sphere(b, r))))
    for e in prims.ells:
        c, R, s = e[:3], e[3:12].reshape(3, 3), e[12:15]
        o = (R.T @ (-c)) / s
        ld = (d @ R) / s
        A = (ld * ld).sum(1)
        B = ld @ o
        C = o @ o - 1
        h = B * B - A * C
        t = np.where(h >= 0, (-B - np.sqrt(np.maximum(h, 0))) / A, np.inf)
        best = np.minimum(best, np.where(t > 0, t, np.inf))
    return best.reshape(H, W)
