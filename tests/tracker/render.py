"""A small depth renderer for the tracker's own tests: the skeleton's bones as capsules, ray cast.

Not the virtual lab (the tracker and its unit tests stay independent of labsim): each bone is
a capsule, the head an ellipsoid-ish sphere; every pixel's ray is intersected exactly with
the spheres swept along each bone (1 cm apart), nearest hit wins (z-buffer), a wall behind.
Depth images are (480, 640) uint16 millimetres like the Kinect's.
"""

from __future__ import annotations

import numpy as np

from tracker import skeleton as sk

W, H = 640, 480
K = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])
RADII = {
    "P-RH": 0.11,
    "P-LH": 0.11,
    "P-N": 0.165,
    "N-H": 0.05,
    "N-RS": 0.07,
    "N-LS": 0.07,
    "RS-RE": 0.05,
    "RE-RW": 0.04,
    "RW-RHd": 0.045,
    "LS-LE": 0.05,
    "LE-LW": 0.04,
    "LW-LHd": 0.045,
    "RH-RK": 0.07,
    "RK-RA": 0.05,
    "RA-RFt": 0.045,
    "LH-LK": 0.07,
    "LK-LA": 0.05,
    "LA-LFt": 0.045,
}
HEAD_R = 0.10


def _spheres(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, r = [], []
    for _b, (name, a, ch, _, _) in enumerate(sk.BONES):
        pa, pc = P[sk.PT[a]], P[sk.PT[ch]]
        n = max(2, int(np.linalg.norm(pc - pa) / 0.01) + 1)
        t = np.linspace(0, 1, n)[:, None]
        if name == "P-N":  # the trunk: its round caps must not swallow the neck and the hips
            t = np.linspace(0.3, 0.72, n)[:, None]
        c.append(pa + (pc - pa) * t)
        r.append(np.full(n, RADII[name]))
    c.append(P[sk.PT["H"]][None])
    r.append(np.array([HEAD_R]))
    return np.concatenate(c), np.concatenate(r)


def render(P: np.ndarray, wall_mm: int = 4000, noise_mm: float = 0.0, rng=None) -> np.ndarray:
    """Depth image of model points P (19, 3) metres in front of a wall at ``wall_mm``. (480, 640) uint16."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    zbuf = np.full((H, W), wall_mm / 1000.0)
    C, R = _spheres(P)
    for (X, Y, Z), r in zip(C, R):
        u0, u1 = int(np.floor(fx * (X - r) / Z + cx)) - 1, int(np.ceil(fx * (X + r) / Z + cx)) + 1
        v0, v1 = int(np.floor(fy * (Y - r) / Z + cy)) - 1, int(np.ceil(fy * (Y + r) / Z + cy)) + 1
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, W - 1), min(v1, H - 1)
        if u1 < u0 or v1 < v0:
            continue
        uu, vv = np.meshgrid(np.arange(u0, u1 + 1), np.arange(v0, v1 + 1))
        d = np.stack([(uu - cx) / fx, (vv - cy) / fy, np.ones_like(uu, dtype=float)], -1)  # ray, z = 1
        # |s·d - c|² = r²  →  s² |d|² - 2 s d·c + |c|² - r² = 0
        a = (d * d).sum(-1)
        b = d @ np.array([X, Y, Z])
        disc = b * b - a * (X * X + Y * Y + Z * Z - r * r)
        hit = disc >= 0
        s = (b - np.sqrt(np.where(hit, disc, 0))) / a  # depth (z) of the nearer hit since d_z = 1
        sub = zbuf[v0 : v1 + 1, u0 : u1 + 1]
        np.copyto(sub, np.minimum(sub, np.where(hit & (s > 0), s, np.inf)))
    if noise_mm:
        zbuf = zbuf + (rng or np.random.default_rng(0)).normal(0, noise_mm / 1000.0, zbuf.shape)
    return np.round(zbuf * 1000).astype(np.uint16)


def background(wall_mm: int = 4000) -> np.ndarray:
    return np.full((H, W), wall_mm, np.uint16)
