"""The static scene of a session without a background clip, estimated from the sequence itself.

Every kinlab recording has a background clip (``background_model``); an imported dataset has
none, and its depth may keep static objects beside the person (UTD-MHAD's segmented depth keeps
the chair of the sit-to-stand, joined to the legs). The scene is estimated from the frames:

1. per pixel (:func:`estimate`), the *static depth* ``b``: the centre of the densest run of the
   pixel's valid depths (within the Kinect v1 quantisation tolerance :func:`tolerance_mm`);
   the pixel is a *static candidate* when that depth is seen in at least ``min_share`` of the
   frames and something *behind* it (a depth farther than ``b``, or, on pre-segmented depth,
   no depth: the removed background) in at most ``max_behind`` of them. Background is only
   ever hidden by nearer things, never uncovered to show something farther: a person who sat
   still and then stood up and stepped forward leaves farther depths (or none) behind, and is
   no candidate;
2. per frame (:func:`static_pixels`), the static-candidate pixels showing their static depth
   are removed only where they are cut off from the *moving* body: the pixels of the frame that
   are not static (components of at least ``seed_share`` of the frame's valid pixels) are
   grown through depth-continuous neighbours (steps ≤ ``jump_mm``) into the static pixels;
   the static pixels this does not reach are the static scene. A person who stands still
   while an arm moves stays whole (the still torso is joined to the arm); a frame whose moving
   part is less than ``min_moving`` of its valid pixels (the person still, or nothing moving)
   loses nothing — a still person cannot be told from a static object, so nothing is removed.

On depth with floor and walls (not pre-segmented) the feet join the moving body to the floor,
and the floor to the walls: there the estimate removes only static things detached in depth
from everything that moves.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace

import numba
import numpy as np

MAX_FRAMES = 120  # frames used for the per-pixel estimate (evenly spaced over the sequence)


@dataclass(frozen=True)
class StaticConfig:
    """Parameters of the static-scene estimate (module docstring)."""

    min_share: float = 0.2  # a static depth is seen in at least this share of the frames
    max_behind: float = 0.35  # ... and something behind it in at most this share
    gap_frames: int = 3  # segmented depth: this many frames in a row without depth = the background behind
    jump_mm: float = 80.0  # neighbours further apart in depth are not one surface
    reach_mm: float = 100.0  # ... nor points further in depth than this from the pixel span_px back on the path
    span_px: int = 4  # (at 320 px width; scaled with the image width)
    front_px: int = 2  # ... whose depth is the nearest of the moving body within this radius (at 320 px width)
    seed_share: float = 0.02  # a moving component counts with at least this share of the frame's valid pixels
    min_moving: float = 0.25  # frames whose moving part is below this share of the valid pixels lose nothing
    min_object_share: float = 0.002  # a static object: a cut-off region of at least this share of the valid pixels
    detached_share: float = 0.5  # a static pixel is removed only if cut off in this share of the frames showing it
    gate_mm: tuple[float, float] = (400.0, 4500.0)  # valid depth range (as the detector's)


@dataclass(frozen=True)
class StaticScene:
    """The estimated static scene of a sequence.

    depth : (H, W) uint16 mm, the static depth of candidate pixels, 0 elsewhere.
    tol : (H, W) uint16 mm, the tolerance of a frame's depth around it.
    segmented : the depth holds the person only (no depth = removed background).
    n_frames : frames the estimate used.
    """

    depth: np.ndarray = field(repr=False)
    tol: np.ndarray = field(repr=False)
    segmented: bool
    n_frames: int
    config: StaticConfig = StaticConfig()

    @property
    def n_candidates(self) -> int:
        return int(np.count_nonzero(self.depth))


def tolerance_mm(z_mm: np.ndarray) -> np.ndarray:
    """(…) mm: how far one surface's depth may wander at depth ``z_mm``: 1.5 steps of the Kinect
    v1's disparity quantisation (≈ 2.85e-6 z² mm: 26 mm at 3 m, 46 mm at 4 m), at least 25 mm."""
    z = np.asarray(z_mm, np.float64)
    return np.maximum(25.0, 1.5 * 2.85e-6 * z * z)


@numba.njit(cache=True)
def _densest(vals: np.ndarray, nvalid: np.ndarray, out_b: np.ndarray, out_on: np.ndarray, out_far: np.ndarray):
    """Per row of ``vals`` (P, T) (valid values first, sorted ascending, ``nvalid`` of them): the
    densest window [x, x + 2 tol(x)], its median (out_b), count (out_on) and values beyond it (out_far)."""
    P = vals.shape[0]
    for p in range(P):
        n = nvalid[p]
        best, bi, bj = 0, 0, 0
        j = 0
        for i in range(n):
            x = vals[p, i]
            w = max(25.0, 1.5 * 2.85e-6 * x * x)
            if j < i:
                j = i
            while j + 1 < n and vals[p, j + 1] <= x + 2.0 * w:
                j += 1
            if j - i + 1 > best:
                best, bi, bj = j - i + 1, i, j
        if best == 0:
            out_b[p], out_on[p], out_far[p] = 0.0, 0, 0
            continue
        b = vals[p, (bi + bj) // 2]
        w = max(25.0, 1.5 * 2.85e-6 * b * b)
        on, far = 0, 0
        for i in range(n):
            if abs(vals[p, i] - b) <= w:
                on += 1
            elif vals[p, i] > b:
                far += 1
        out_b[p], out_on[p], out_far[p] = b, on, far


def _long_gaps(missing: np.ndarray, run: int) -> np.ndarray:
    """(P,) frames of ``missing`` (P, T) bool that lie in runs of at least ``run`` frames."""
    P, T = missing.shape
    out = np.zeros(P, np.int64)
    length = np.zeros(P, np.int64)
    for t in range(T + 1):
        m = missing[:, t] if t < T else np.zeros(P, bool)
        ended = ~m & (length >= run)
        out[ended] += length[ended]
        length = np.where(m, length + 1, 0)
    return out


def estimate(frames: np.ndarray, segmented: bool, cfg: StaticConfig = StaticConfig()) -> StaticScene:
    """The static scene of ``frames`` (T, H, W) uint16 mm (module docstring, step 1)."""
    D = np.asarray(frames)
    T, H, W = D.shape
    lo, hi = cfg.gate_mm
    valid = (D >= lo) & (D <= hi)
    nval = valid.sum(axis=0)
    need = max(1, int(np.ceil(cfg.min_share * T)))
    pix = np.flatnonzero(nval.ravel() >= need)
    depth = np.zeros(H * W, np.uint16)
    tol = np.zeros(H * W, np.uint16)
    if pix.size:
        V = D.reshape(T, -1)[:, pix].T.astype(np.float64)  # (P, T)
        ok = valid.reshape(T, -1)[:, pix].T
        V = np.where(ok, V, np.inf)
        V.sort(axis=1)
        nv = ok.sum(axis=1).astype(np.int64)
        b = np.zeros(pix.size)
        on = np.zeros(pix.size, np.int64)
        far = np.zeros(pix.size, np.int64)
        _densest(np.ascontiguousarray(V), nv, b, on, far)
        gaps = _long_gaps(~ok, cfg.gap_frames) if segmented else np.zeros(pix.size, np.int64)
        behind = far + gaps  # segmented: a run of frames without depth = the removed background behind
        seen = nv + gaps  # frames that count (a flicker of the segmentation is none)
        cand = (on >= cfg.min_share * seen) & (behind <= cfg.max_behind * seen)
        depth[pix[cand]] = np.round(b[cand]).astype(np.uint16)
        tol[pix[cand]] = np.round(tolerance_mm(b[cand])).astype(np.uint16)
    scene = StaticScene(depth.reshape(H, W), tol.reshape(H, W), bool(segmented), int(T), cfg)
    if scene.n_candidates == 0:
        return scene
    # keep the candidates that are cut off from the moving body in most frames showing them: a
    # body part that happens to match its pixel's static depth in a few frames (a shin below a
    # raised knee) is joined to the body in the others
    shown = np.zeros((H, W), np.int32)
    cut = np.zeros((H, W), np.int32)
    for t in range(T):
        s_t = _static_now(D[t], scene)
        shown += s_t
        cut += _cut_off(D[t], scene)
    keep = cut >= cfg.detached_share * np.maximum(shown, 1)
    return replace(scene, depth=np.where(keep, scene.depth, 0).astype(np.uint16))


def _static_now(d: np.ndarray, scene: StaticScene) -> np.ndarray:
    lo, hi = scene.config.gate_mm
    valid = (d >= lo) & (d <= hi)
    return valid & (scene.depth > 0) & (np.abs(d.astype(np.int32) - scene.depth.astype(np.int32)) <= scene.tol)


@numba.njit(cache=True)
def _grow(
    d: np.ndarray, seed: np.ndarray, front: np.ndarray, passable: np.ndarray, jump: float, reach: float, span: int
) -> np.ndarray:
    """``passable`` pixels reached from ``seed`` pixels, breadth first, through 4-neighbours whose depths
    differ by ≤ ``jump`` and by ≤ ``reach`` from the pixel ``span`` steps back along the path (for
    paths shorter than that, from ``front`` at the seed: the moving body's nearest depth around
    it). A surface bends gradually; a ramp of mixed pixels across a depth step does not carry the
    body onto a surface behind it."""
    H, W = d.shape
    reached = np.zeros((H, W), np.bool_)
    parent = np.full(H * W, -1, np.int64)
    queue = np.empty(H * W, np.int64)
    head, tail = 0, 0
    for r in range(H):
        for c in range(W):
            if seed[r, c]:
                queue[tail] = r * W + c
                tail += 1
    while head < tail:
        k = queue[head]
        head += 1
        r, c = k // W, k % W
        z = float(d[r, c])
        a = k
        steps = 1
        while steps < span and parent[a] >= 0:
            a = parent[a]
            steps += 1
        za = float(front[a // W, a % W]) if parent[a] < 0 else float(d[a // W, a % W])
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < H and 0 <= cc < W and passable[rr, cc] and not reached[rr, cc] and not seed[rr, cc]:
                zn = float(d[rr, cc])
                if abs(zn - z) <= jump and abs(zn - za) <= reach:
                    reached[rr, cc] = True
                    parent[rr * W + cc] = k
                    queue[tail] = rr * W + cc
                    tail += 1
    return reached


def _cut_off(depth: np.ndarray, scene: StaticScene) -> np.ndarray:
    """(H, W) bool: the static pixels of one frame cut off from the moving body (step 2), any size."""
    import cv2

    cfg = scene.config
    d = np.asarray(depth)
    lo, hi = cfg.gate_mm
    valid = (d >= lo) & (d <= hi)
    n_valid = int(np.count_nonzero(valid))
    none = np.zeros(d.shape, bool)
    if n_valid == 0 or scene.n_candidates == 0:
        return none
    static = _static_now(d, scene)
    if not static.any():
        return none
    moving = (valid & ~static).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(moving, connectivity=8)
    big = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= cfg.seed_share * n_valid) + 1
    seed = np.isin(lab, big)
    if np.count_nonzero(seed) < cfg.min_moving * n_valid:
        return none
    front = d
    if cfg.front_px > 0:
        k = 2 * max(1, round(cfg.front_px * d.shape[1] / 320)) + 1
        front = cv2.erode(np.where(seed, d, np.uint16(65535)).astype(np.uint16), np.ones((k, k), np.uint8))
    span = max(1, round(cfg.span_px * d.shape[1] / 320))
    reached = _grow(np.ascontiguousarray(d), seed, front, valid, float(cfg.jump_mm), float(cfg.reach_mm), span)
    return static & ~reached


def static_pixels(depth: np.ndarray, scene: StaticScene) -> np.ndarray:
    """(H, W) bool: the pixels of one frame ``depth`` (H, W) uint16 mm that show the static scene
    cut off from the moving body (module docstring, step 2), in regions of at least
    ``min_object_share`` of the frame's valid pixels (smaller ones are edge and floor noise); all
    False when nothing moves."""
    import cv2

    cut = _cut_off(depth, scene)
    if not cut.any():
        return cut
    n_valid = int(np.count_nonzero(depth > 0))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(cut.astype(np.uint8), connectivity=8)
    objects = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= scene.config.min_object_share * n_valid) + 1
    return np.isin(lab, objects)


def from_frames(
    frames: Iterable, n_total: int, segmented: bool, cfg: StaticConfig = StaticConfig()
) -> StaticScene | None:
    """:func:`estimate` over up to :data:`MAX_FRAMES` evenly spaced of the ``n_total`` frames of
    ``frames`` (capture ``Frame`` records, ``image`` (H, W) uint16 mm; read once, only the chosen
    ones kept). None with fewer than 2 frames."""
    pick = set(np.linspace(0, max(n_total - 1, 0), min(n_total, MAX_FRAMES)).round().astype(int).tolist())
    imgs = [np.asarray(f.image) for k, f in enumerate(frames) if k in pick]
    if len(imgs) < 2 or len({im.shape for im in imgs}) != 1:
        return None
    return estimate(np.stack(imgs), segmented, cfg)


def cleaned(frames: Iterable, scene: StaticScene | None, counts: list | None = None) -> Iterator:
    """``frames`` (capture ``Frame`` records) with the static scene's pixels (:func:`static_pixels`)
    set to 0 (no depth); unchanged when ``scene`` is None. ``counts`` collects the pixels removed per frame."""
    for f in frames:
        if scene is None:
            yield f
            continue
        m = static_pixels(f.image, scene)
        k = int(np.count_nonzero(m))
        if counts is not None:
            counts.append(k)
        if k:
            img = np.array(f.image, copy=True)
            img[m] = 0
            f = replace(f, image=img)
        yield f
