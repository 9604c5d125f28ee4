"""Where a body path goes in the lab: turned and shifted so that the Kinect sees the whole body.

As a lab operator would, the path is put where the Kinect sees the whole body all along it — turned
as little as possible from facing the camera and shifted; a walk too long to fit toward the camera
goes diagonally or across the view. The view is the trial's own camera: its optics and
``T_world_camera`` (labsim.optics; the lab's default pose when none is given).

API
---
``body_extent(subject, W, root) -> (V, 3)`` envelope; ``place_in_view(path_xy, extent, optics=None,
T_world_camera=None) -> (turn °, shift (2,) m, share in view)``; ``view_share_warning(motion, share,
turned_deg)``.
"""

from __future__ import annotations

import math

import numpy as np

from labsim import body
from labsim.subject import Subject

#: where the pelvis may go: the room less a strip before the walls and the furniture at the back
#: corners (labsim.scene), metres in the MOCAP world frame (z up, the Kinect at y ≈ −3 m)
FLOOR_X = (-1.9, 1.9)
FLOOR_Y = (-2.2, 0.9)
FURNITURE_FRONT_Y = 0.2  # pelvis y limit where |x| > FURNITURE_X (desk left, cabinet right)
FURNITURE_X = 1.0
#: Kinect v1 depth range used for placement (m along the optical axis) and image margin (px)
DEPTH_RANGE = (0.8, 4.0)
IMAGE_MARGIN_PX = 8.0
_GRID = 0.1


def body_extent(subject: Subject, W: np.ndarray, root: np.ndarray) -> np.ndarray:
    """The body's envelope over the clip: (V, 3) vertices of a convex hull, metres.

    W (T, nodes, 3, 3), root (T, 3). x, y relative to the pelvis, z the height above the
    floor (the lowest node of each frame is a foot, which ``pose`` puts on the floor). Every
    node of every frame, grown by a 0.12 m surface margin (limb and head radii) along ±x,
    ±y, +z, lies inside the hull.
    """
    from scipy.spatial import ConvexHull

    step = max(1, len(root) // 100)
    P = body.fk_world(subject, W[::step], root[::step]).P
    o = P.copy()
    o[:, :, :2] -= root[::step, None, :2]
    o[:, :, 2] -= P[:, :, 2].min(axis=1, keepdims=True) - subject.foot_r
    o = o.reshape(-1, 3)
    g = 0.12
    pts = np.concatenate([o + d for d in ((g, 0, 0), (-g, 0, 0), (0, g, 0), (0, -g, 0), (0, 0, g), (0, 0, 0))])
    pts[:, 2] = np.maximum(pts[:, 2], 0.0)
    return pts[ConvexHull(pts).vertices]


def _view_map(extent: np.ndarray, optics=None, T_world_camera=None):
    """Boolean map over the floor grid: a pelvis at the cell keeps the whole body in view.

    extent : (V, 3) envelope from :func:`body_extent` (already turned); all its vertices
    must project inside the image (``IMAGE_MARGIN_PX``) within ``DEPTH_RANGE`` (the view is
    convex, so then the whole envelope is in view); the cell must lie on the free floor
    (``FLOOR_X``, ``FLOOR_Y``, in front of the furniture). Returns (map (ny, nx), x
    coordinates (nx,), y coordinates (ny,)).
    """
    from labsim.optics import DEFAULT_T_WORLD_CAMERA, Optics

    opt = optics or Optics()
    T = T_world_camera or DEFAULT_T_WORLD_CAMERA
    xs = np.arange(-2.5, 2.5 + 1e-9, _GRID)
    ys = np.arange(-2.5, 1.2 + 1e-9, _GRID)
    X, Y = np.meshgrid(xs, ys)
    ok = (X >= FLOOR_X[0]) & (X <= FLOOR_X[1]) & (Y >= FLOOR_Y[0]) & (Y <= FLOOR_Y[1])
    ok &= ~((np.abs(X) > FURNITURE_X) & (Y > FURNITURE_FRONT_Y))
    iy, ix = np.nonzero(ok)
    R = np.asarray(T.R, float)
    t = np.asarray(T.t, float) / 1000.0
    pw = np.empty((iy.size, len(extent), 3))
    pw[..., 0] = X[iy, ix][:, None] + extent[None, :, 0]
    pw[..., 1] = Y[iy, ix][:, None] + extent[None, :, 1]
    pw[..., 2] = extent[None, :, 2]
    pc = (pw - t) @ R  # world → camera (R columns: camera axes in world)
    uv = opt.project(pc)
    m = IMAGE_MARGIN_PX
    with np.errstate(invalid="ignore"):
        good = (
            (uv[..., 0] >= m)
            & (uv[..., 0] <= opt.width - 1 - m)
            & (uv[..., 1] >= m)
            & (uv[..., 1] <= opt.height - 1 - m)
            & (pc[..., 2] >= DEPTH_RANGE[0])
            & (pc[..., 2] <= DEPTH_RANGE[1])
        )
    ok[iy, ix] = good.all(axis=1)
    return ok, xs, ys


def place_in_view(
    path_xy: np.ndarray, extent: np.ndarray, optics=None, T_world_camera=None
) -> tuple[int, np.ndarray, float]:
    """Turn and shift a pelvis path so that the Kinect sees the whole body all along it.

    path_xy : (T, 2) pelvis path (m), facing the camera at the start. extent : (S, 3) body
    envelope from :func:`body_extent`. Turns of 0°, ±5°, … ±90° are tried in that order (the least
    turn first; a long walk toward the camera goes diagonally or across the view); for each,
    the shifts that keep every path point on the view map (:func:`_view_map`) are found by a
    binary erosion of the map with the rasterised path; the first turn with any is kept, and
    its shift nearest to centring the path at the origin (the volume centre the Kinect looks
    at) among those at least 0.1 m inside the allowed region. If no turn fits (a path longer
    than the view), the turn and shift that keep the largest share of the path's samples
    (time, not distance) in view are used.

    Returns (turn in degrees, shift (2,) m, share of path points with the whole body in view).
    """
    from scipy import ndimage

    xy = np.asarray(path_xy, float)
    best = (-1.0, 0, np.zeros(2))
    for deg in [0] + [s * d for d in range(5, 91, 5) for s in (1, -1)]:
        a = math.radians(deg)
        Rz = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        env = np.asarray(extent, float).copy()
        env[:, :2] = env[:, :2] @ Rz.T
        ok, xs, ys = _view_map(env, optics, T_world_camera)
        dist = ndimage.distance_transform_edt(ok) * _GRID
        p = xy @ Rz.T
        c = 0.5 * (p.max(axis=0) + p.min(axis=0))
        p = p - c
        # path as a structuring element on the grid (cells relative to the path centre)
        cells = np.rint(p / _GRID).astype(int)
        r = np.abs(cells).max(axis=0)
        cnt_se = np.zeros((2 * r[1] + 1, 2 * r[0] + 1), np.int64)
        np.add.at(cnt_se, (cells[:, 1] + r[1], cells[:, 0] + r[0]), 1)
        se = cnt_se > 0
        feas = ndimage.binary_erosion(ok, structure=se, border_value=0)
        if feas.any():
            good = feas & (ndimage.binary_erosion(dist >= min(0.1, dist.max()), structure=se, border_value=0))
            cand = good if good.any() else feas
            iy, ix = np.nonzero(cand)
            k = int(np.argmin(xs[ix] ** 2 + ys[iy] ** 2))
            return deg, np.array([xs[ix[k]], ys[iy[k]]]) - c, 1.0
        # share of the path in view for the best shift (correlation count)
        cnt = ndimage.correlate(ok.astype(np.int64), cnt_se, mode="constant", cval=0)
        jy, jx = np.unravel_index(int(np.argmax(cnt)), cnt.shape)
        share = cnt[jy, jx] / len(cells)
        if share > best[0]:
            best = (float(share), deg, np.array([xs[jx], ys[jy]]) - c)
    share, deg, shift = best
    return deg, shift, share


def view_share_warning(motion: str, share: float, turned_deg: float) -> str | None:
    """Warning text for a CMU path only part of which keeps the whole body in view (share < 1), else None."""
    if not share < 1.0:
        return None
    pct = min(99, int(round(100.0 * share)))
    return (
        f"CMU path {motion}: only {pct} % of the path keeps the whole body in the Kinect's view; the best "
        f"placement found (turned {turned_deg:g}°) leaves body parts outside the image or the depth range for "
        f"the rest (a path longer than the view: choose a shorter motion for full-body frames)"
    )
