"""The static lab: room (floor, back and side walls, ceiling), furniture clutter, optional chair; materials.

World frame = MOCAP L-frame: z up, metres here (optics' transforms are in mm and are
converted by ``to_camera``). The capture volume centre is the origin; the Kinect
(labsim.optics.DEFAULT_T_WORLD_CAMERA) stands 3 m in front at y = -3 m.

Materials: an id per surface with a linear RGB albedo (0–1), an infrared reflectance
(the Kinect loses depth on IR-dark or specular surfaces: black screen, window glass,
dark hair), and a procedural texture (floor tiles, wall grain) for the colour image.
Body materials 0–4 take the subject's colours (``material_table(subject)``).

API
---
``Scene`` (frozen): world-frame ``boxes`` (Nb, 15), ``box_mat``, ``planes`` (Np, 4), ``plane_mat``.
``lab_scene(chair=None, clutter=True) -> Scene`` (``chair``: dict from motions.chair_geometry
plus ``centre`` (x, y) and ``yaw``; or ``'static'`` for the chair standing in the room as in
the real recording).
``material_table(subject) -> (albedo (M, 3) float, ir (M,) float, texture (M,) int)``.
``to_camera(T_world_camera, caps, ells, boxes, planes) -> arrays in the camera frame``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MAT_FLOOR, MAT_WALL, MAT_CEIL, MAT_WOOD, MAT_BLACK, MAT_GLASS, MAT_CHAIR, MAT_POSTER, MAT_CABINET = range(5, 14)
N_MATERIALS = 14
TEX_NONE, TEX_TILES, TEX_GRAIN = 0, 1, 2

ROOM = dict(back_y=1.25, left_x=-2.45, right_x=2.45, ceiling_z=2.75)


@dataclass(frozen=True)
class Scene:
    """World-frame static primitives (metres): boxes (Nb, 15) [c, R row-major, half], planes (Np, 4) [n, d]."""

    boxes: np.ndarray
    box_mat: np.ndarray
    planes: np.ndarray
    plane_mat: np.ndarray
    chair: dict | None = None


def _box(c, half, yaw=0.0) -> np.ndarray:
    cz, sz = math.cos(yaw), math.sin(yaw)
    R = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return np.concatenate([np.asarray(c, float), R.ravel(), np.asarray(half, float)])


def chair_boxes(ch: dict) -> list[tuple[np.ndarray, int]]:
    """Seat, backrest and four legs of a chair (list of (box, material))."""
    cx, cy = ch["centre"]
    yaw = ch.get("yaw", 0.0)
    c, s = math.cos(yaw), math.sin(yaw)

    def at(dx, dy):  # chair-local (x right of the subject, y back) → world
        return cx + c * dx - s * dy, cy + s * dx + c * dy

    top, t, w, d = ch["seat_top"], ch["seat_t"], ch["seat_w"], ch["seat_d"]
    out = [(_box((*at(0, 0), top - t / 2), (w / 2, d / 2, t / 2), yaw), MAT_CHAIR)]
    bx, by = at(0, d / 2 - 0.015)
    out.append((_box((bx, by, top + ch["back_h"] / 2), (w / 2, 0.015, ch["back_h"] / 2), yaw), MAT_CHAIR))
    lh = (top - t) / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            lx, ly = at(sx * (w / 2 - 0.03), sy * (d / 2 - 0.03))
            out.append((_box((lx, ly, lh), (0.018, 0.018, lh), yaw), MAT_CHAIR))
    return out


STATIC_CHAIR = dict(seat_top=0.46, seat_w=0.46, seat_d=0.44, back_h=0.42, seat_t=0.05, centre=(0.75, 0.35), yaw=0.35)


NEAR_CLUTTER = [  # objects near the Kinect, as in the real recording's room (used by bench/sim_realism.py)
    (_box((-0.62, -1.75, 0.90), (0.16, 0.15, 0.90)), MAT_CABINET),  # tall shelf front left, ~1.2 m away
    (_box((0.78, -1.40, 0.55), (0.22, 0.20, 0.55)), MAT_WOOD),  # cabinet front right, ~1.6 m away
    (_box((0.80, -1.45, 1.18), (0.12, 0.10, 0.08)), MAT_CABINET),  # a box on it
]


def lab_scene(chair: dict | str | None = None, clutter: bool = True, near_clutter: bool = False) -> Scene:
    """The room, clutter (desk with a black screen, cabinet, window glass, poster), an optional chair,
    and optionally objects near the camera (``near_clutter``, for the static-room comparison)."""
    R = ROOM
    planes = [
        ((0, 0, 1.0), 0.0, MAT_FLOOR),
        ((0, 1.0, 0), R["back_y"], MAT_WALL),
        ((1.0, 0, 0), R["left_x"], MAT_WALL),
        ((1.0, 0, 0), R["right_x"], MAT_WALL),
        ((0, 0, 1.0), R["ceiling_z"], MAT_CEIL),
    ]
    boxes: list[tuple[np.ndarray, int]] = []
    if clutter:
        boxes += [
            (_box((1.95, 0.92, 0.95), (0.45, 0.30, 0.95)), MAT_CABINET),  # cabinet, back right
            (_box((-1.75, 0.85, 0.735), (0.65, 0.38, 0.02)), MAT_WOOD),  # desk top
            (_box((-2.30, 0.85, 0.36), (0.03, 0.35, 0.36)), MAT_WOOD),  # desk side panels
            (_box((-1.15, 0.85, 0.36), (0.03, 0.35, 0.36)), MAT_WOOD),
            (_box((-1.75, 1.05, 1.05), (0.34, 0.03, 0.22)), MAT_BLACK),  # black screen on the desk
            (_box((-1.75, 1.10, 0.80), (0.05, 0.02, 0.05)), MAT_BLACK),  # its stand
            (_box((2.44, -0.4, 1.55), (0.015, 0.75, 0.55)), MAT_GLASS),  # window in the right wall
            (_box((0.3, 1.24, 1.55), (0.35, 0.01, 0.25)), MAT_POSTER),  # poster on the back wall
        ]
    if near_clutter:
        boxes += list(NEAR_CLUTTER)
    ch = None
    if chair == "static":
        ch = STATIC_CHAIR
    elif isinstance(chair, dict):
        ch = chair
    if ch is not None:
        boxes += chair_boxes(ch)
    bx = np.array([b for b, _ in boxes]) if boxes else np.zeros((0, 15))
    bm = np.array([m for _, m in boxes], dtype=np.int32)
    pl = np.array([[*n, d] for n, d, _ in planes], dtype=np.float64)
    pm = np.array([m for _, _, m in planes], dtype=np.int32)
    return Scene(bx, bm, pl, pm, ch)


def material_table(subject) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear albedo (M, 3), IR reflectance (M,), texture id (M,) for the subject's clothes + the lab."""

    def lin(rgb):
        return (np.asarray(rgb, float) / 255.0) ** 2.2

    alb = np.zeros((N_MATERIALS, 3))
    ir = np.ones(N_MATERIALS)
    tex = np.zeros(N_MATERIALS, dtype=np.int32)
    alb[0] = lin(subject.skin_rgb)
    alb[1] = lin(subject.hair_rgb)
    alb[2] = lin(subject.shirt_rgb)
    alb[3] = lin(subject.trousers_rgb)
    alb[4] = lin((25, 25, 28))
    ir[1] = 0.35 if sum(subject.hair_rgb) < 150 else 0.7  # dark hair absorbs the IR pattern
    ir[4] = 0.55
    alb[MAT_FLOOR], tex[MAT_FLOOR] = lin((150, 140, 125)), TEX_TILES
    alb[MAT_WALL], tex[MAT_WALL] = lin((215, 208, 190)), TEX_GRAIN
    alb[MAT_CEIL] = lin((235, 235, 235))
    alb[MAT_WOOD], tex[MAT_WOOD] = lin((140, 95, 60)), TEX_GRAIN
    alb[MAT_BLACK], ir[MAT_BLACK] = lin((12, 12, 14)), 0.05
    alb[MAT_GLASS], ir[MAT_GLASS] = lin((170, 200, 220)), 0.0
    alb[MAT_CHAIR] = lin((60, 60, 65))
    alb[MAT_POSTER] = lin((200, 60, 40))
    alb[MAT_CABINET], tex[MAT_CABINET] = lin((190, 185, 175)), TEX_GRAIN
    return alb, ir, tex


def to_camera(T_world_camera, caps=None, ells=None, boxes=None, planes=None):
    """World-frame (metres) primitives → camera frame. ``T_world_camera`` is an optics.RigidTransform in mm.

    caps (..., 7), ells (..., 15), boxes (..., 15), planes (..., 4); any may be None.
    """
    R = np.asarray(T_world_camera.R, float)
    t = np.asarray(T_world_camera.t, float) / 1000.0
    Rt = R.T

    def pts(p):
        return (p - t) @ R  # = R^T (p - t)

    out = []
    if caps is not None:
        c = np.array(caps, dtype=np.float64, copy=True)
        c[..., :3] = pts(c[..., :3])
        c[..., 3:6] = pts(c[..., 3:6])
        out.append(c)
    for e in (ells, boxes):
        if e is None:
            continue
        e = np.array(e, dtype=np.float64, copy=True)
        e[..., :3] = pts(e[..., :3])
        Rw = e[..., 3:12].reshape(*e.shape[:-1], 3, 3)
        e[..., 3:12] = (Rt @ Rw).reshape(*e.shape[:-1], 9)
        out.append(e)
    if planes is not None:
        p = np.array(planes, dtype=np.float64, copy=True)
        n = p[..., :3]
        nc = n @ R
        p[..., 3] = p[..., 3] - n @ t
        p[..., :3] = nc
        out.append(p)
    return out
