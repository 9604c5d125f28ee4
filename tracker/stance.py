"""Stance-foot prior: a foot at rest on the floor stays where it is (beyond the thesis' dynamics).

The thesis predicts with zero-order dynamics (§4.3.3: the previous estimate plus Gaussian noise)
and, in its full-body tracker of chapter 4, adds a *ground distance* to the distance cue (§4.3.4:
"for most of the time, the feet of the actor are on the ground"), which places the feet at the
floor's height but not at a place along it. Seen from the side, a walk is ambiguous for a
depth-only tracker exactly there: where the legs cross, either labelling of the two legs explains
the depth equally well, and a model leg that lags behind its swinging leg is handed the other one
(docs/tracker.md, CMU 35_01). What tells the legs apart is the gait itself: one foot stands still
on the floor while the other swings. This module keeps that one fact across frames:

* **contact**: a foot whose ankle (the tracker's estimate) has moved less than ``max_move`` metres
  over the last ``window_s`` seconds and lies within ``max_height`` of the lowest ankle height seen
  in the sequence (height along ``up``: the floor's normal, or the first estimate's trunk axis —
  the thesis initialises from a standing pose, Fig. 6.5) is *anchored* at its current position;
* **prior**: an anchored ankle that moves from its anchor costs the particle
  ``ln A · α · min(d / cap, 1)²`` of log-weight (the thesis' weighting function ``w = A^(−d)``,
  Eq. 4.15, with the distance on the same [0, 1] scale as the rescaled cues of Eq. 4.18, but
  absolute: it is not rescaled over the particle set, so a set that keeps the foot is not pushed
  apart), and, in the local refinement, a residual ``w · Δ`` capped at ``w · cap`` per anchored
  ankle — capped, so that a foot the depth clearly shows elsewhere (lifted, or an anchor that was
  wrong) wins over the prior;
* **release**: an anchor is dropped once the estimate's ankle is more than ``cap`` from it (the
  foot has lifted and the data moved it), and after every re-initialisation.

Nothing here looks at the ground truth or at a particular motion: the constants are the physics of
standing and walking (a standing foot moves by millimetres; a swinging ankle at ~1–4 m/s; the
ankle lifts a few centimetres at heel-off) at any frame rate (time from the frames' stamps).
Shapes: model points P (N, 19, 3) or (19, 3) in the camera frame, metres (:data:`tracker.skeleton.POINTS`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tracker import skeleton as sk

#: the two ankles (right, left): the points the prior holds
ANKLES = np.array([sk.PT["RA"], sk.PT["LA"]], np.int64)
_FEET = np.array([sk.PT["RFt"], sk.PT["LFt"]], np.int64)


def floor_up(
    background_mm: np.ndarray | None, K: np.ndarray, min_points: int = 500, iters: int = 200
) -> np.ndarray | None:
    """Unit normal (3,) of the floor, pointing up, in the camera frame, from a background depth
    image (H, W) in millimetres (``tracker.detect.background_model``), or None where no floor is
    seen (pre-segmented input without a background, a camera that sees no floor).

    RANSAC over the lower half of the image (a Kinect looks at a standing person from about hip
    height, so the floor fills the bottom of the image; walls and furniture fill the rest): of the
    planes through three points whose normal lies within 45° of the camera's −y (up in an upright
    camera), the one with the most points within 2 cm, refit by least squares on them; it counts
    when those are at least ``min_points`` and 10 % of the half's points. Pinhole back-projection
    without distortion (a few mm at the image edge). Deterministic (fixed seed)."""
    if background_mm is None:
        return None
    d = np.asarray(background_mm, float)
    H = d.shape[0]
    v, u = np.nonzero(d[H // 2 :] > 0)
    v = v + H // 2
    if v.size < min_points:
        return None
    step = max(1, v.size // 20000)
    v, u = v[::step], u[::step]
    z = d[v, u] / 1000.0
    X = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)
    rng = np.random.default_rng(0)
    best, best_n = None, 0
    for _ in range(iters):
        a, b, c = X[rng.choice(len(X), 3, replace=False)]
        n = np.cross(b - a, c - a)
        nn = float(np.linalg.norm(n))
        if nn < 1e-9:
            continue
        n = n / nn
        if abs(n[1]) < np.cos(np.pi / 4):
            continue
        inl = np.abs((X - a) @ n) < 0.02
        k = int(inl.sum())
        if k > best_n:
            best, best_n = inl, k
    if best is None or best_n * step < min_points or best_n < 0.1 * len(X):
        return None
    c = X[best].mean(axis=0)
    n = np.linalg.svd(X[best] - c, full_matrices=False)[2][2]
    n = n if n[1] < 0 else -n  # up: toward the camera's −y
    return n if -n[1] > np.cos(np.pi / 4) else None


@dataclass
class Stance:
    """Which feet are at rest on the floor, and where (module docstring). One per tracked sequence.

    cap : metres; the prior saturates there and an anchor farther than that from the estimate is
        released. window_s, max_move : a foot is at rest when its ankle moved at most ``max_move``
        metres over the last ``window_s`` seconds. max_height : metres above the lowest ankle
        height seen. up : unit up vector (3,) (:func:`floor_up`); None: the first estimate's trunk
        axis (pelvis to neck). anchors : (2, 3) right and left ankle anchors, NaN where none.
    """

    cap: float = 0.08
    window_s: float = 0.1
    max_height: float = 0.10
    foot_m: float = 0.08
    static_tol: float = 0.03
    static_share: float = 0.7
    gone_share: float = 0.5
    up: np.ndarray | None = None
    anchors: np.ndarray = field(default_factory=lambda: np.full((2, 3), np.nan))
    _rest: np.ndarray = field(default_factory=lambda: np.zeros(2), repr=False)
    _snap: list = field(default_factory=lambda: [None, None], repr=False)
    _prev: tuple[float, np.ndarray] | None = field(default=None, repr=False)
    _h_min: float = float("inf")

    def reset(self) -> None:
        """Drop the anchors and the recent motion (after a re-initialisation: the pose jumped)."""
        self.anchors = np.full((2, 3), np.nan)
        self._rest[:] = 0.0
        self._snap = [None, None]

    def keep_near(self, P: np.ndarray) -> None:
        """After a re-initialisation to the pose with points P (19, 3): keep the anchors its ankles
        lie within ``cap`` of, drop the others (the pose jumped; a foot that moved with it is not
        the one that stood there)."""
        for i in range(2):
            if not np.all(np.isfinite(self.anchors[i])) or np.linalg.norm(P[ANKLES[i]] - self.anchors[i]) > self.cap:
                self.anchors[i] = np.nan
                self._snap[i] = None
                self._rest[i] = 0.0

    @property
    def active(self) -> bool:
        return bool(np.isfinite(self.anchors).all(axis=1).any())

    def update(self, P: np.ndarray, t_s: float, depth_m: np.ndarray, K: np.ndarray) -> None:
        """After a frame's estimate P (19, 3) at time t_s (seconds) with the frame's body depth
        ``depth_m`` (H, W, metres, 0 off the body): release anchors the estimate has left, anchor
        feet at rest near the floor (:meth:`at_rest`)."""
        P = np.asarray(P, float)
        prev, self._prev = self._prev, (float(t_s), depth_m)
        if not np.all(np.isfinite(P[ANKLES])):
            return
        if self.up is None:
            a = P[sk.PT["N"]] - P[sk.PT["P"]]
            self.up = a / max(float(np.linalg.norm(a)), 1e-9)
        A = P[ANKLES]
        h = A @ self.up
        self._h_min = min(self._h_min, float(h.min()))
        for i in range(2):
            if np.all(np.isfinite(self.anchors[i])):
                if np.linalg.norm(A[i] - self.anchors[i]) > self.cap or self.left(i, depth_m):
                    self.anchors[i] = np.nan
                    self._rest[i] = 0.0
                    self._snap[i] = None
                continue
            if prev is None or h[i] - self._h_min > self.max_height:
                self._rest[i] = 0.0
                continue
            if self.at_rest(P, i, depth_m, prev[1], K):
                self._rest[i] += float(t_s) - prev[0]
            else:
                self._rest[i] = 0.0
            if self._rest[i] >= self.window_s - 1e-6:
                self.anchors[i] = A[i]
                w = self._window(P, i, depth_m.shape, K)
                self._snap[i] = None if w is None else (w, depth_m[w[2] : w[3], w[0] : w[1]].copy())

    def left(self, i: int, depth_m: np.ndarray) -> bool:
        """Whether anchored foot i has left its place in the depth: of the body pixels around it
        when it was anchored, more than ``gone_share`` are now off the body or farther than
        ``static_tol`` + 2 cm behind (the foot lifted away). Pixels that are now nearer count as
        staying: a swinging leg that passes in front of a standing foot hides it, it does not move it."""
        snap = self._snap[i]
        if snap is None:
            return False
        (u0, u1, v0, v1), ref = snap
        now = depth_m[v0:v1, u0:u1]
        was = ref > 0
        n = int(np.count_nonzero(was))
        if n < 10:
            return False
        gone = was & ((now <= 0) | (now > ref + self.static_tol + 0.02))
        return int(np.count_nonzero(gone)) > self.gone_share * n

    def _window(self, P: np.ndarray, i: int, shape: tuple[int, ...], K: np.ndarray) -> tuple[int, int, int, int] | None:
        """(u0, u1, v0, v1): the image square of half-size ``foot_m`` around the projection of
        foot i's ankle–foot mid-point (pinhole), clipped to the image; None outside it."""
        c = 0.5 * (P[ANKLES[i]] + P[_FEET[i]])
        if c[2] <= 0.1:
            return None
        H, W = shape[:2]
        u, v = K[0, 0] * c[0] / c[2] + K[0, 2], K[1, 1] * c[1] / c[2] + K[1, 2]
        r = max(2, int(round(K[0, 0] * self.foot_m / c[2])))
        u0, u1, v0, v1 = int(u) - r, int(u) + r + 1, int(v) - r, int(v) + r + 1
        if u1 <= 0 or v1 <= 0 or u0 >= W or v0 >= H:
            return None
        return max(u0, 0), min(u1, W), max(v0, 0), min(v1, H)

    def at_rest(self, P: np.ndarray, i: int, depth_m: np.ndarray, prev_m: np.ndarray, K: np.ndarray) -> bool:
        """Whether foot i (0 right, 1 left) of estimate P (19, 3) is still in the depth: of the body
        pixels (this frame's or the previous one's) in a square of half-size ``foot_m`` around the
        projection of the ankle–foot mid-point, at least ``static_share`` are body in both frames
        with depths within ``static_tol`` metres (a swinging foot at ~1–4 m/s moves 3–13 cm between
        Kinect frames, more than its own width; a standing one moves by millimetres)."""
        w = self._window(P, i, depth_m.shape, K)
        if w is None:
            return False
        u0, u1, v0, v1 = w
        a, b = depth_m[v0:v1, u0:u1], prev_m[v0:v1, u0:u1]
        fa, fb = a > 0, b > 0
        n = int(np.count_nonzero(fa | fb))
        if n < 10:
            return False
        same = fa & fb & (np.abs(a - b) < self.static_tol)
        return int(np.count_nonzero(same)) >= self.static_share * n

    def distances(self, P: np.ndarray) -> np.ndarray:
        """(N,) sum over the anchored ankles of ``min(d / cap, 1)²`` for model points P (N, 19, 3)."""
        out = np.zeros(P.shape[0])
        for i in range(2):
            if np.all(np.isfinite(self.anchors[i])):
                d = np.linalg.norm(P[:, ANKLES[i]] - self.anchors[i][None], axis=1)
                out += np.minimum(d / self.cap, 1.0) ** 2
        return out

    def log_weight(self, X: np.ndarray, dims: sk.BodyDims, alpha: float, A: float) -> np.ndarray:
        """(N,) log-weights ``−ln A · α · distances`` of particles X (N, 28) (Eq. 4.15); zeros
        without anchors."""
        if not self.active or alpha <= 0:
            return np.zeros(len(X))
        return -np.log(A) * alpha * self.distances(sk.forward_kinematics(X, dims))

    def residuals(self, X: np.ndarray, dims: sk.BodyDims, w: float) -> np.ndarray:
        """(B, 6) refinement residuals of states X (B, 28): per anchored ankle ``w · Δ`` with |Δ|
        capped at ``cap`` (zeros for a foot without an anchor)."""
        P = sk.forward_kinematics(np.asarray(X, float), dims)
        out = np.zeros((P.shape[0], 6))
        for i in range(2):
            if np.all(np.isfinite(self.anchors[i])):
                dv = P[:, ANKLES[i]] - self.anchors[i][None]
                n = np.linalg.norm(dv, axis=1, keepdims=True)
                out[:, 3 * i : 3 * i + 3] = w * dv * np.minimum(1.0, self.cap / np.maximum(n, 1e-12))
        return out
