"""A face-like texture on the virtual subject's head in the colour image (eyes, brows, nose, mouth).

The head is the first body ellipsoid (``labsim.body.primitives``: skin, frame node ``headj``, local
x to the subject's right, y backwards, z up; semi-axes ``head_x, head_y, head_z``). A colour pixel
whose nearest surface is skin and whose 3-D point lies on that ellipsoid's front (local y < 0) gets
a multiplicative RGB factor from :func:`face_factor`, so the colour image shows a face that a face
detector or a person can find — and that a de-identified release must blur (docs/publishing.md).
Depth is untouched.

API
---
``face_factor(L (n, 3)) -> (n, 3) float32``: RGB factor at head-local points normalised by the
semi-axes (on the unit sphere).
``face_hook(head_ell (15,), rays (H, W, 3)) -> hook(rad, z, mat, nrm)``: a ``KinectRig.frame``
colour hook painting the face into the linear radiance in place.
"""

from __future__ import annotations

import numpy as np

MAT_SKIN = 0  # labsim.body.MAT_SKIN (kept literal: body.py is not imported for one constant)

# features in normalised head coordinates (x right of the subject, z up): (centre x, centre z, radius x,
# radius z, RGB factor); later entries paint over earlier ones
_FEATURES = (
    (-0.40, 0.18, 0.20, 0.11, (1.45, 1.45, 1.45)),  # eye whites
    (0.40, 0.18, 0.20, 0.11, (1.45, 1.45, 1.45)),
    (-0.40, 0.18, 0.09, 0.09, (0.10, 0.08, 0.07)),  # irises / pupils
    (0.40, 0.18, 0.09, 0.09, (0.10, 0.08, 0.07)),
    (-0.42, 0.40, 0.24, 0.05, (0.25, 0.20, 0.18)),  # brows
    (0.42, 0.40, 0.24, 0.05, (0.25, 0.20, 0.18)),
    (0.0, -0.12, 0.10, 0.22, (0.80, 0.75, 0.72)),  # nose shadow
    (-0.07, -0.30, 0.05, 0.04, (0.30, 0.25, 0.25)),  # nostrils
    (0.07, -0.30, 0.05, 0.04, (0.30, 0.25, 0.25)),
    (0.0, -0.52, 0.30, 0.07, (0.70, 0.25, 0.25)),  # mouth
)


def face_factor(L: np.ndarray) -> np.ndarray:
    """(n, 3) RGB factors for head-local normalised points L (n, 3); 1 off the face (back, top, sides)."""
    L = np.asarray(L, np.float64).reshape(-1, 3)
    out = np.ones((L.shape[0], 3), np.float32)
    front = L[:, 1] < -0.2
    x, z = L[:, 0], L[:, 2]
    for cx, cz, rx, rz, rgb in _FEATURES:
        inside = front & (((x - cx) / rx) ** 2 + ((z - cz) / rz) ** 2 <= 1.0)
        out[inside] = rgb
    return out


def face_hook(head_ell: np.ndarray, rays: np.ndarray):
    """A colour hook (``KinectRig.frame(..., colour_hook=)``) painting the face of the head ellipsoid
    ``head_ell`` (15,) [centre m, R local→camera row-major, semi-axes m] (camera frame)."""
    e = np.asarray(head_ell, np.float64)
    c, R, s = e[:3], e[3:12].reshape(3, 3), e[12:15]

    def hook(rad: np.ndarray, z: np.ndarray, mat: np.ndarray, nrm: np.ndarray) -> None:
        vv, uu = np.nonzero((mat == MAT_SKIN) & np.isfinite(z))
        if vv.size == 0:
            return
        zz = z[vv, uu].astype(np.float64)
        P = np.stack([rays[vv, uu, 0] * zz, rays[vv, uu, 1] * zz, zz], -1)
        L = ((P - c) @ R) / s  # camera → head-local (R maps local to camera), normalised
        on = np.abs(np.linalg.norm(L, axis=1) - 1.0) < 0.12  # on the head, not the neck or the hands
        if on.any():
            rad[vv[on], uu[on]] *= face_factor(L[on])

    return hook
