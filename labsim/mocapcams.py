"""Which markers the MOCAP cameras see: line-of-sight tests against the body and the chair (numba).

An 8-camera system (thesis §6.4.1: 8-camera Motion Analysis) on a ring around the
capture volume. A marker sample is reconstructed when at least ``min_cameras``
cameras have a free line of sight to it; a line is blocked when it passes through a
body capsule/ellipsoid (shrunk by ``tol`` so that the marker's own segment, on whose
skin it sits, does not block the cameras on its side) or a chair box, and when the
camera lies within ``max_angle_deg`` (80°) of the marker's outward skin normal.

API
---
``room_cameras(room) -> (8, 3)`` and ``ring_cameras(n=8, radius=4.2, height=2.5) -> (C, 3)`` camera centres (m, world).
``visibility(markers (T, K, 3) m, normals (T, K, 3), caps (T, Nc, 7), ells (T, Ne, 15), boxes (Nb, 15), cams (C, 3), min_cameras, tol)
-> (T, K) bool`` and ``n_seen (T, K) int``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


def ring_cameras(n: int = 8, radius: float = 4.2, height: float = 2.5) -> np.ndarray:
    """(n, 3) camera centres evenly on a ring, alternating slightly in height (for open volumes)."""
    a = np.arange(n) * 2 * math.pi / n + math.pi / n
    z = height + 0.25 * (np.arange(n) % 2)
    return np.stack([radius * np.cos(a), radius * np.sin(a), z], axis=1)


def room_cameras(room: dict, height: float = 2.45) -> np.ndarray:
    """(8, 3) cameras high up along the walls of labsim.scene's room (corners, side and back
    walls, one beside the Kinect), 0.15 m inside the walls."""
    xl, xr, yb = room["left_x"] + 0.15, room["right_x"] - 0.15, room["back_y"] - 0.15
    yf = -2.75
    ym = 0.5 * (yb + yf)
    xy = [(xl, yb), (0.0, yb), (xr, yb), (xr, ym), (xr, yf), (0.9, yf), (xl, yf), (xl, ym)]
    z = [height + 0.2 * (i % 2) for i in range(8)]
    return np.array([(x, y, zz) for (x, y), zz in zip(xy, z)])


@nb.njit(cache=True, inline="always")
def _seg_seg_dist2(p0, p1, q0, q1):
    """Squared distance between segments p0p1 and q0q1 (3-vectors as tuples)."""
    d1x, d1y, d1z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    d2x, d2y, d2z = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    rx, ry, rz = p0[0] - q0[0], p0[1] - q0[1], p0[2] - q0[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    den = a * e - b * b
    s = 0.0
    if den > 1e-14:
        s = min(1.0, max(0.0, (b * f - c * e) / den))
    t = (b * s + f) / e if e > 1e-14 else 0.0
    if t < 0.0:
        t = 0.0
        s = min(1.0, max(0.0, -c / a))
    elif t > 1.0:
        t = 1.0
        s = min(1.0, max(0.0, (b - c) / a))
    dx = rx + s * d1x - t * d2x
    dy = ry + s * d1y - t * d2y
    dz = rz + s * d1z - t * d2z
    return dx * dx + dy * dy + dz * dz


@nb.njit(cache=True, inline="always")
def _seg_hits_ellipsoid(p0, p1, e, shrink):
    # transform to unit-sphere space of the shrunk ellipsoid
    o = np.empty(3)
    d = np.empty(3)
    for k in range(3):
        s = e[12 + k] - shrink
        if s <= 0:
            return False
        ox = (p0[0] - e[0]) * e[3 + k] + (p0[1] - e[1]) * e[6 + k] + (p0[2] - e[2]) * e[9 + k]
        dx = (p1[0] - p0[0]) * e[3 + k] + (p1[1] - p0[1]) * e[6 + k] + (p1[2] - p0[2]) * e[9 + k]
        o[k] = ox / s
        d[k] = dx / s
    a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    b = o[0] * d[0] + o[1] * d[1] + o[2] * d[2]
    c = o[0] * o[0] + o[1] * o[1] + o[2] * o[2] - 1.0
    t = min(1.0, max(0.0, -b / a)) if a > 0 else 0.0
    return a * t * t + 2 * b * t + c < 0.0


@nb.njit(cache=True, inline="always")
def _seg_hits_box(p0, p1, e):
    tmin, tmax = 0.0, 1.0
    for k in range(3):
        o = (p0[0] - e[0]) * e[3 + k] + (p0[1] - e[1]) * e[6 + k] + (p0[2] - e[2]) * e[9 + k]
        d = (p1[0] - p0[0]) * e[3 + k] + (p1[1] - p0[1]) * e[6 + k] + (p1[2] - p0[2]) * e[9 + k]
        h = e[12 + k]
        if abs(d) < 1e-12:
            if o < -h or o > h:
                return False
            continue
        t1 = (-h - o) / d
        t2 = (h - o) / d
        if t1 > t2:
            t1, t2 = t2, t1
        tmin = max(tmin, t1)
        tmax = min(tmax, t2)
        if tmin > tmax:
            return False
    return True


@nb.njit(cache=True, parallel=False)
def _visibility(M, N, caps, ells, boxes, cams, tol, min_cos):
    T, K, _ = M.shape
    C = cams.shape[0]
    seen = np.zeros((T, K), np.int32)
    for t in range(T):
        for k in range(K):
            p1 = (M[t, k, 0], M[t, k, 1], M[t, k, 2])
            n = 0
            for c in range(C):
                p0 = (cams[c, 0], cams[c, 1], cams[c, 2])
                dx, dy, dz = p0[0] - p1[0], p0[1] - p1[1], p0[2] - p1[2]
                dl = np.sqrt(dx * dx + dy * dy + dz * dz)
                if (dx * N[t, k, 0] + dy * N[t, k, 1] + dz * N[t, k, 2]) < min_cos * dl:
                    continue  # camera behind the skin the marker sits on, or too grazing
                blocked = False
                for i in range(caps.shape[1]):
                    r = caps[t, i, 6] - tol
                    if r <= 0:
                        continue
                    q0 = (caps[t, i, 0], caps[t, i, 1], caps[t, i, 2])
                    q1 = (caps[t, i, 3], caps[t, i, 4], caps[t, i, 5])
                    if _seg_seg_dist2(p0, p1, q0, q1) < r * r:
                        blocked = True
                        break
                if not blocked:
                    for i in range(ells.shape[1]):
                        if _seg_hits_ellipsoid(p0, p1, ells[t, i], tol):
                            blocked = True
                            break
                if not blocked:
                    for i in range(boxes.shape[0]):
                        if _seg_hits_box(p0, p1, boxes[i]):
                            blocked = True
                            break
                if not blocked:
                    n += 1
            seen[t, k] = n
    return seen


def visibility(
    markers: np.ndarray,
    normals: np.ndarray,
    caps: np.ndarray,
    ells: np.ndarray,
    boxes: np.ndarray,
    cams: np.ndarray,
    min_cameras: int = 2,
    tol: float = 0.004,
    max_angle_deg: float = 80.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(T, K) bool visible and (T, K) number of cameras that see each marker (see module docstring).

    normals : (T, K, 3) unit outward skin normals at the markers; a camera more than
    ``max_angle_deg`` off the normal does not see the marker (its base and the skin hide it).
    """
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    seen = _visibility(
        f(markers),
        f(normals),
        f(caps),
        f(ells),
        f(boxes).reshape(-1, 15),
        f(cams),
        float(tol),
        float(np.cos(np.radians(max_angle_deg))),
    )
    return seen >= min_cameras, seen
