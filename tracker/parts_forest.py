"""Per-pixel body-part classifier (beyond the thesis; Shotton et al. 2011, CVPR, "Real-time human
pose recognition in parts from single depth images").

A randomised decision forest labels each foreground pixel with a body part from depth-difference
features: f(x) = D(x + a / z(x)) − D(x + b / z(x)), where a, b are offsets in metres (at the
pixel's own depth z, so a feature probes the same body distance at 320×240 and 640×480 and at
any distance) and D is the foreground depth in mm, ``BG_MM`` off the body or outside the image.
The forest is trained on the virtual lab's renders only (``scripts/train_parts_forest.py``,
seeded; never on recorded data) and stored as plain arrays (``parts_forest.npz`` beside this
module); it is evaluated here in numba, with :func:`classify_slow` as an independent NumPy path.

Hands (:func:`hand_proposals`): the hand-labelled pixels' 3D points, weighted by P(hand) × the
pixel's metric area, clustered (average linkage, :func:`tracker.detect.cluster`); a cluster's
confidence is its weighted area in cm² and its position the weighted mean of its points.

Units: depth mm; offsets, positions metres (camera frame); areas cm².
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from tracker.npzmodel import check_names, load_npz

CLASSES = ("head", "torso", "upper_arm", "forearm", "hand", "leg", "foot", "other")
HAND = CLASSES.index("hand")
BG_MM = 10000.0  # D off the body (Shotton's "large positive constant")
CLIP_MM = 1500.0  # feature values are clipped to ±this
MODEL_PATH = Path(__file__).with_name("parts_forest.npz")


@dataclass(frozen=True)
class Forest:
    """A trained forest as arrays (all trees concatenated; node ids are global).

    offsets : (F, 4) float32 feature offsets (ax, ay, bx, by), metres (image x right, y down).
    feature : (N,) int32 feature index of a split node, −1 at a leaf. threshold : (N,) float32.
    left, right : (N,) int32 child node ids. prob : (N, C) float32 class distribution at leaves.
    roots : (T,) int32 root node id of each tree. classes : class names (C,).
    """

    offsets: np.ndarray
    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    prob: np.ndarray
    roots: np.ndarray
    classes: tuple[str, ...] = CLASSES

    def save(self, path: Path) -> None:
        np.savez_compressed(
            path,
            offsets=self.offsets.astype(np.float32),
            feature=self.feature.astype(np.int16),
            threshold=self.threshold.astype(np.float16),
            left=self.left.astype(np.int32),
            right=self.right.astype(np.int32),
            prob=np.round(self.prob * 255).astype(np.uint8),
            roots=self.roots.astype(np.int32),
            classes=np.array(self.classes),
        )

    @staticmethod
    def load(path: Path) -> Forest:
        f = load_npz(
            path,
            "body-part forest",
            "scripts/train_parts_forest.py",
            lambda z: Forest(
                z["offsets"].astype(np.float32),
                z["feature"].astype(np.int32),
                z["threshold"].astype(np.float32),
                z["left"].astype(np.int32),
                z["right"].astype(np.int32),
                z["prob"].astype(np.float32) / 255.0,
                z["roots"].astype(np.int32),
                tuple(str(c) for c in z["classes"]),
            ),
        )
        check_names(path, "body-part forest", "classes", f.classes, CLASSES)
        return f


@functools.lru_cache(maxsize=2)
def default_forest(path: str = str(MODEL_PATH)) -> Forest:
    """The forest shipped beside this module (cached)."""
    return Forest.load(Path(path))


@nb.njit(cache=True, inline="always")
def _probe(D, H, W, u, v, z_m, ox, oy, fx, fy):
    pu = int(np.floor(u + ox * fx / z_m + 0.5))
    pv = int(np.floor(v + oy * fy / z_m + 0.5))
    if pu < 0 or pv < 0 or pu >= W or pv >= H:
        return BG_MM
    d = D[pv, pu]
    return BG_MM if d == 0 else float(d)


@nb.njit(cache=True, inline="always")
def _feature(D, H, W, u, v, z_m, off, k, fx, fy):
    f = _probe(D, H, W, u, v, z_m, off[k, 0], off[k, 1], fx, fy) - _probe(
        D, H, W, u, v, z_m, off[k, 2], off[k, 3], fx, fy
    )
    return min(max(f, -CLIP_MM), CLIP_MM)


@nb.njit(cache=True)
def features(D: np.ndarray, us: np.ndarray, vs: np.ndarray, offsets: np.ndarray, fx: float, fy: float) -> np.ndarray:
    """(n, F) float32 feature values at pixels (us, vs) (n,) of foreground depth D (H, W) uint16 mm."""
    H, W = D.shape
    n, F = us.size, offsets.shape[0]
    out = np.empty((n, F), np.float32)
    for i in range(n):
        z = D[vs[i], us[i]] / 1000.0
        for k in range(F):
            out[i, k] = _feature(D, H, W, us[i], vs[i], z, offsets, k, fx, fy)
    return out


@nb.njit(cache=True)
def _classify(D, us, vs, offsets, feature, threshold, left, right, prob, roots, fx, fy):
    H, W = D.shape
    n, C, T = us.size, prob.shape[1], roots.size
    out = np.zeros((n, C), np.float32)
    for i in range(n):
        z = D[vs[i], us[i]] / 1000.0
        for t in range(T):
            node = roots[t]
            while feature[node] >= 0:
                f = _feature(D, H, W, us[i], vs[i], z, offsets, feature[node], fx, fy)
                node = left[node] if f <= threshold[node] else right[node]
            for c in range(C):
                out[i, c] += prob[node, c] / T
    return out


def classify(depth_fg: np.ndarray, us: np.ndarray, vs: np.ndarray, K: np.ndarray, forest: Forest) -> np.ndarray:
    """(n, C) class probabilities of the pixels (us, vs) (n,) int of foreground depth (H, W) uint16 mm
    (0 off the body; every queried pixel must be on the body)."""
    return _classify(
        np.ascontiguousarray(depth_fg, dtype=np.uint16),
        np.ascontiguousarray(us, dtype=np.int64),
        np.ascontiguousarray(vs, dtype=np.int64),
        forest.offsets,
        forest.feature,
        forest.threshold,
        forest.left,
        forest.right,
        forest.prob,
        forest.roots,
        float(K[0, 0]),
        float(K[1, 1]),
    )


def classify_slow(depth_fg: np.ndarray, us: np.ndarray, vs: np.ndarray, K: np.ndarray, forest: Forest) -> np.ndarray:
    """Independent NumPy path of :func:`classify` (tests): all features first, then each tree vectorised."""
    D = np.asarray(depth_fg, np.float64)
    H, W = D.shape
    us, vs = np.asarray(us, np.int64), np.asarray(vs, np.int64)
    z = D[vs, us] / 1000.0

    def probe(ox, oy):
        pu = np.floor(us[:, None] + ox[None] * K[0, 0] / z[:, None] + 0.5).astype(np.int64)
        pv = np.floor(vs[:, None] + oy[None] * K[1, 1] / z[:, None] + 0.5).astype(np.int64)
        inside = (pu >= 0) & (pv >= 0) & (pu < W) & (pv < H)
        d = np.where(inside, D[np.clip(pv, 0, H - 1), np.clip(pu, 0, W - 1)], 0.0)
        return np.where(d == 0, BG_MM, d)

    o = forest.offsets.astype(np.float64)
    Fv = np.clip(probe(o[:, 0], o[:, 1]) - probe(o[:, 2], o[:, 3]), -CLIP_MM, CLIP_MM).astype(np.float32)
    out = np.zeros((us.size, forest.prob.shape[1]))
    rows = np.arange(us.size)
    for r in forest.roots:
        node = np.full(us.size, r)
        while True:
            f = forest.feature[node]
            split = f >= 0
            if not split.any():
                break
            val = Fv[rows, np.maximum(f, 0)]
            nxt = np.where(val <= forest.threshold[node], forest.left[node], forest.right[node])
            node = np.where(split, nxt, node)
        out += forest.prob[node]
    return (out / len(forest.roots)).astype(np.float32)


def hand_proposals(
    P: np.ndarray,
    p_hand: np.ndarray,
    area_cm2: np.ndarray,
    p_min: float,
    precision_m: float,
    min_cm2: float,
    mode_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hand positions from labelled pixels.

    P : (n, 3) the pixels' 3D points, metres; p_hand : (n,) P(hand); area_cm2 : (n,) each pixel's
    (grid cell's) metric area. Pixels with P(hand) ≥ ``p_min`` are clustered (average linkage,
    stops at ``precision_m``); a cluster's confidence is Σ P(hand)·area (cm²), kept when ≥
    ``min_cm2``. A cluster's position is its weighted mean or, with ``mode_m`` > 0, its densest
    point (:func:`_mode`: mean shift with a flat kernel of that radius; a cluster may reach from
    the hand up the forearm). Returns ((M, 3) positions, (M,) confidences, (M,) member count), best first.
    """
    from tracker.detect import cluster

    sel = np.flatnonzero(p_hand >= p_min)
    if sel.size == 0:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
    w = p_hand[sel] * area_cm2[sel]
    pos, conf, cnt = [], [], []
    for c in cluster(P[sel], precision_m, 1):
        wc, Pc = w[c], P[sel][c]
        if wc.sum() >= min_cm2:
            pos.append(_mode(Pc, wc, mode_m) if mode_m > 0 else (Pc * wc[:, None]).sum(axis=0) / wc.sum())
            conf.append(wc.sum())
            cnt.append(c.size)
    if not pos:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
    order = np.argsort(-np.asarray(conf))
    return np.asarray(pos)[order], np.asarray(conf)[order], np.asarray(cnt)[order]


def _mode(P: np.ndarray, w: np.ndarray, r: float, iters: int = 5) -> np.ndarray:
    """Densest point of weighted points P (n, 3), w (n,): from the point with the most weight within
    r, mean shift with a flat kernel of radius r."""
    D = np.linalg.norm(P[:, None] - P[None], axis=2) <= r
    x = P[int(np.argmax(D @ w))]
    for _ in range(iters):
        near = np.linalg.norm(P - x, axis=1) <= r
        x = (P[near] * w[near, None]).sum(axis=0) / w[near].sum()
    return x


def forest_hands(
    depth_fg: np.ndarray,
    K: np.ndarray,
    step: int,
    p_min: float = 0.4,
    precision_m: float = 0.10,
    min_cm2: float = 20.0,
    dist: np.ndarray | None = None,
    forest: Forest | None = None,
    mode_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hand candidates of one frame from the body-part forest, on the detector's grid.

    depth_fg : (H, W) uint16 mm, 0 off the body; step : grid step, pixels
    (:func:`tracker.detect.grid_step`). Returns ((M, 3) metres, (M, 2) pixels, (M,) confidence cm²),
    best first (:func:`hand_proposals`).
    """
    from tracker.detect import backproject

    forest = forest or default_forest()
    sub = depth_fg[::step, ::step]
    vv, uu = np.nonzero(sub)
    none = (np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0))
    if vv.size == 0:
        return none
    vv, uu = vv * step, uu * step
    p = classify(depth_fg, uu, vv, K, forest)[:, HAND]
    z = depth_fg[vv, uu] / 1000.0
    P = backproject(uu, vv, z, K, dist)
    area = (z * step / K[0, 0]) * (z * step / K[1, 1]) * 1e4
    pos, conf, _ = hand_proposals(P, p, area, p_min, precision_m, min_cm2, mode_m)
    if not len(pos):
        return none
    px = project_uv(pos, K)
    return pos, px, conf


def project_uv(P: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(M, 3) metres → (M, 2) pixels (pinhole; the positions are only drawn and tested for being in view)."""
    return np.stack([K[0, 0] * P[:, 0] / P[:, 2] + K[0, 2], K[1, 1] * P[:, 1] / P[:, 2] + K[1, 2]], axis=1)


def merge_forest_hands(depth_fg, K, step, cfg, dist, C, px, cls, prev=None):
    """The detector's candidates with the forest's hands (:class:`tracker.detect.DetectConfig` ``hand_source``).

    C (M, 3), px (M, 2), cls (M,) of :func:`tracker.detect.geodesic_parts`. ``"forest"``: the shape
    hands are replaced by the (at most two) best forest hands; ``"both"``: forest hands first, shape
    hands kept where fewer than two. A forest hand within ``same_part_m`` of a kept candidate is
    that candidate. With ``prev`` (5, 3) (the previous frame's endpoints, NaN unknown), a cluster
    within ``gate_m`` of a previous hand needs only ``forest_keep_cm2`` (hysteresis: a hand seen
    keeps being seen while it lies flat on the thigh). Returns (C, px, cls).
    """
    lo = min(cfg.forest_min_cm2, cfg.forest_keep_cm2)
    Cf, pxf, conf = forest_hands(
        depth_fg, K, step, cfg.forest_p_min, cfg.forest_precision_m, lo, dist, mode_m=cfg.forest_mode_m
    )
    if len(Cf) and lo < cfg.forest_min_cm2:
        ph = np.zeros((0, 3)) if prev is None else prev[1:3][np.all(np.isfinite(prev[1:3]), axis=1)]
        near = (
            np.min(np.linalg.norm(Cf[:, None] - ph[None], axis=2), axis=1) <= cfg.gate_m
            if len(ph)
            else np.zeros(len(Cf), bool)
        )
        ok = (conf >= cfg.forest_min_cm2) | near
        Cf, pxf = Cf[ok], pxf[ok]
    shape_hands = cls == 1
    keepC, keeppx, keepcls = C[~shape_hands], px[~shape_hands], cls[~shape_hands]
    n = 0
    sources = [(Cf, pxf)] + ([(C[shape_hands], px[shape_hands])] if cfg.hand_source == "both" else [])
    for cands, cpx in sources:  # forest hands first, then the shape path's fill the slots left
        for c, p in zip(cands, cpx):
            if n == 2:
                break
            if len(keepC) and np.min(np.linalg.norm(keepC - c, axis=1)) < cfg.same_part_m:
                continue
            keepC, keeppx, keepcls = np.vstack([keepC, c]), np.vstack([keeppx, p]), np.append(keepcls, 1)
            n += 1
    return keepC, keeppx, keepcls
