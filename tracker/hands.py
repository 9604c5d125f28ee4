"""Scored hand candidates (beyond the thesis; the detector's ``hand_source="scored"``).

The body-part forest (:mod:`tracker.parts_forest`, trained on the virtual lab only) labels the
foreground grid cells; its hand cells are clustered into candidates (:func:`frame_candidates`),
and each candidate gets a confidence from what lies around it (:data:`FEATURES`): the forest's
own evidence (hand mass, peak and mean P(hand), cluster size), the parts the forest sees next to
it (forearm within 25 cm — a hand ends a forearm —, upper arm, leg — knees of a squat or a lunge
are the commonest false hands —, torso, head), where it lies on the body (geodesic distance from
the body's centre along the surface graph of :mod:`tracker.geodesic`, height and side relative
to the body's centroid, in metres and as a share of the body's height, depth relative to the
body), and its silhouette context (how much of a 10–20 cm ring around it is body, and how far
behind it the ring lies: a fist in front of the chest, a hand at the end of an outstretched arm).

The confidence is a small gradient-boosted tree ensemble (``hand_scorer.npz`` beside this module,
evaluated here in NumPy, :class:`Scorer`), fitted on real Kinect v1 depth with the Kinect SDK's
hand joints as labels (``scripts/train_hand_scorer.py``: UTD-MHAD subjects 1–2; the threshold
is chosen out-of-fold on the training subjects — the smallest score whose out-of-fold hand
precision reaches ``target_precision``). The cross-subject figures (fitted on one subject,
scored on the other) are in docs/tracker.md. The two best candidates above the threshold,
at least ``same_part_m`` apart, are the frame's hands (:func:`select`): fewer, surer hands.
The tracker (:mod:`tracker.runner`) takes them as unlabelled attractors near its own predicted
hands only (:func:`gate_to_track`) and the far ones as re-check hypotheses (:func:`arm_hypotheses`):
at face value they made tracking worse (docs/tracker.md, session 6).

Units: depth mm; positions metres (camera frame); areas cm².
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tracker.errors import TrackerError
from tracker.npzmodel import check_names, load_npz

FEATURES = (
    "conf",  # Σ P(hand)·area of the cluster, cm²
    "n",  # grid cells in the cluster
    "maxp",  # peak P(hand) in the cluster
    "meanp",  # mean P(hand) in the cluster
    "fa25",  # Σ P(forearm)·area within 25 cm (3D), cm²
    "ua15",  # upper arm within 15 cm
    "lg15",  # leg within 15 cm
    "to10",  # torso within 10 cm
    "hd15",  # head within 15 cm
    "gd",  # geodesic distance from the body's centre, m (2 where not reached)
    "dy",  # height below the body's centroid, m (image down +)
    "dx",  # |sideways| from the centroid, m
    "dz",  # depth − the body's median depth, m
    "ring_on",  # share of a 10–20 cm (lateral) ring around it that is body
    "ring_dz",  # median depth of that ring − its depth, m (1 where the ring is empty)
    "inner_on",  # share of the 10 cm disc around it that is body
    "dyn",  # dy / the body's height (2nd–98th percentile of its cells' heights)
)
MODEL_PATH = Path(__file__).with_name("hand_scorer.npz")


@dataclass(frozen=True)
class Scorer:
    """Gradient-boosted trees as arrays (node ids global). score = sigmoid(baseline + Σ leaf values).

    feature : (N,) int32 feature index at a split, −1 at a leaf; threshold : (N,) float64 (x ≤ t goes
    left); left, right : (N,) int32; value : (N,) float64 leaf values; roots : (T,) int32;
    baseline : float; threshold_score : the selection threshold; features : names (FEATURES order);
    about : provenance (training data, protocol).
    """

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    value: np.ndarray
    roots: np.ndarray
    baseline: float
    threshold_score: float
    features: tuple[str, ...] = FEATURES
    about: str = ""

    def score(self, X: np.ndarray) -> np.ndarray:
        """(M,) confidence in [0, 1] of candidates X (M, len(FEATURES))."""
        X = np.asarray(X, np.float64)
        raw = np.full(len(X), self.baseline)
        rows = np.arange(len(X))
        for r in self.roots:
            node = np.full(len(X), r, np.int64)
            while True:
                f = self.feature[node]
                split = f >= 0
                if not split.any():
                    break
                go_left = X[rows, np.maximum(f, 0)] <= self.threshold[node]
                node = np.where(split, np.where(go_left, self.left[node], self.right[node]), node)
            raw += self.value[node]
        return 1.0 / (1.0 + np.exp(-raw))

    def save(self, path: Path) -> None:
        np.savez_compressed(
            path,
            feature=self.feature.astype(np.int32),
            threshold=self.threshold.astype(np.float64),
            left=self.left.astype(np.int32),
            right=self.right.astype(np.int32),
            value=self.value.astype(np.float64),
            roots=self.roots.astype(np.int32),
            baseline=np.float64(self.baseline),
            threshold_score=np.float64(self.threshold_score),
            features=np.array(self.features),
            about=np.array(self.about),
        )

    @staticmethod
    def load(path: Path) -> Scorer:
        s = load_npz(
            path,
            "hand scorer",
            "scripts/train_hand_scorer.py",
            lambda z: Scorer(
                z["feature"].astype(np.int32),
                z["threshold"].astype(np.float64),
                z["left"].astype(np.int32),
                z["right"].astype(np.int32),
                z["value"].astype(np.float64),
                z["roots"].astype(np.int32),
                float(z["baseline"]),
                float(z["threshold_score"]),
                tuple(str(c) for c in z["features"]),
                str(z["about"]),
            ),
        )
        check_names(path, "hand scorer", "features", s.features, FEATURES)
        n = len(s.feature)
        if (
            not all(len(a) == n for a in (s.threshold, s.left, s.right, s.value))
            or not len(s.roots)
            or np.any(s.feature >= len(FEATURES))
            or np.any((s.feature >= 0) & ((s.left < 0) | (s.left >= n) | (s.right < 0) | (s.right >= n)))
            or np.any((s.roots < 0) | (s.roots >= n))
        ):
            raise TrackerError(f"hand scorer {path}: inconsistent tree arrays; regenerate it")
        return s


@functools.lru_cache(maxsize=4)
def load_scorer(path: str = "") -> Scorer:
    """The scorer at ``path`` ('' : the one shipped beside this module), cached."""
    return Scorer.load(Path(path) if path else MODEL_PATH)


def frame_candidates(
    depth_fg: np.ndarray,
    K: np.ndarray,
    step: int,
    centre: np.ndarray,
    exclude: np.ndarray,
    cfg,
    dist: np.ndarray | None = None,
    forest=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Hand candidates of one frame and their features.

    depth_fg : (H, W) uint16 mm, 0 off the body; step : the detector's grid step (pixels);
    centre : (3,) the body's centroid (:func:`tracker.detect.geodesic_parts`); exclude : (E, 3)
    parts found otherwise (head, feet): a candidate within ``cfg.same_part_m`` of one is that part.
    Forest hand cells (P(hand) ≥ ``cfg.forest_p_min``) clustered (average linkage,
    ``cfg.forest_precision_m``), clusters of Σ P(hand)·area ≥ ``cfg.scored_min_cm2``; position the
    weighted mean. Returns ((M, 3) positions, (M, len(FEATURES)) features).
    """
    from tracker import geodesic as geo
    from tracker import parts_forest as pfo
    from tracker.detect import backproject, cluster

    none = (np.zeros((0, 3)), np.zeros((0, len(FEATURES))))
    forest = forest or pfo.default_forest()
    sub = depth_fg[::step, ::step]
    gv, gu = np.nonzero(sub)
    if gv.size == 0 or not np.all(np.isfinite(centre)):
        return none
    vv, uu = gv * step, gu * step
    prob = pfo.classify(depth_fg, uu, vv, K, forest)
    z = depth_fg[vv, uu] / 1000.0
    P = backproject(uu, vv, z, K, dist)
    A = (z * step / K[0, 0]) * (z * step / K[1, 1]) * 1e4  # cm²
    p = prob[:, pfo.HAND]
    sel = np.flatnonzero(p >= cfg.forest_p_min)
    if sel.size == 0:
        return none
    # geodesic distance from the body's centre, on the same grid (the bounding box of the cells)
    gi0, gj0 = int(gv.min()), int(gu.min())
    Pg, valid, _ = geo.surface_grid(depth_fg, K, step, gi0, int(gv.max()) + 1, gj0, int(gu.max()) + 1)
    jump = cfg.geo_jump_mm / 1000.0
    seed, _ = geo.centre_seed(Pg, valid, jump)
    gfield = np.full(valid.shape, np.inf)
    if seed >= 0:
        geo.relax(Pg, valid, gfield, np.array([seed], np.int64), jump, np.inf)
    gd = gfield[gv - gi0, gu - gj0]
    body_z = float(np.median(P[:, 2]))
    y2, y98 = np.percentile(P[:, 1], [2, 98])
    height = max(float(y98 - y2), 0.3)
    cell_m2 = float(np.median(A)) * 1e-4
    ring_n = np.pi * (0.2**2 - 0.1**2) / cell_m2
    disc_n = np.pi * 0.1**2 / cell_m2
    FA, UA, LG, TO, HD = (pfo.CLASSES.index(c) for c in ("forearm", "upper_arm", "leg", "torso", "head"))
    w = p[sel] * A[sel]
    pos_l, X_l = [], []
    for c in cluster(P[sel], cfg.forest_precision_m, 1):
        wc = w[c]
        if wc.sum() < cfg.scored_min_cm2:
            continue
        pos = (P[sel][c] * wc[:, None]).sum(axis=0) / wc.sum()
        if len(exclude) and np.min(np.linalg.norm(exclude - pos, axis=1)) < cfg.same_part_m:
            continue
        d = np.linalg.norm(P - pos, axis=1)

        def mass(k: int, r: float, d=d) -> float:
            m = d <= r
            return float((prob[m, k] * A[m]).sum())

        lat = np.linalg.norm(P[:, :2] - pos[:2], axis=1)
        ring = (lat >= 0.10) & (lat <= 0.20)
        j = int(np.argmin(d))
        X_l.append(
            [
                float(wc.sum()),
                float(c.size),
                float(p[sel][c].max()),
                float(p[sel][c].mean()),
                mass(FA, 0.25),
                mass(UA, 0.15),
                mass(LG, 0.15),
                mass(TO, 0.10),
                mass(HD, 0.15),
                float(gd[j]) if np.isfinite(gd[j]) else 2.0,
                float(pos[1] - centre[1]),
                float(abs(pos[0] - centre[0])),
                float(pos[2] - body_z),
                float(ring.sum() / ring_n),
                float(np.median(P[ring, 2]) - pos[2]) if ring.any() else 1.0,
                float((lat <= 0.10).sum() / disc_n),
                float((pos[1] - centre[1]) / height),
            ]
        )
        pos_l.append(pos)
    if not pos_l:
        return none
    return np.asarray(pos_l), np.asarray(X_l)


def select(pos: np.ndarray, score: np.ndarray, threshold: float, same_part_m: float, n: int = 2) -> np.ndarray:
    """Indices of the (at most ``n``) best candidates with score ≥ ``threshold``, each at least
    ``same_part_m`` from those taken before it (best first)."""
    kept: list[int] = []
    for i in np.argsort(-score, kind="stable"):
        if len(kept) == n or score[i] < threshold:
            break
        if all(np.linalg.norm(pos[i] - pos[k]) >= same_part_m for k in kept):
            kept.append(int(i))
    return np.asarray(kept, np.int64)


def scored_hands(depth_fg, K, step, cfg, dist, C, px, cls, centre):
    """The detector's candidates with their shape hands replaced by the scored forest hands
    (``hand_source="scored"``). C (M, 3), px (M, 2), cls (M,) of :func:`tracker.detect.geodesic_parts`.
    Returns (C, px, cls)."""
    from tracker.parts_forest import project_uv

    keep = cls != 1
    C, px, cls = C[keep], px[keep], cls[keep]
    scorer = load_scorer(cfg.hand_model)
    pos, X = frame_candidates(depth_fg, K, step, centre, C, cfg, dist)
    if not len(pos):
        return C, px, cls
    thr = scorer.threshold_score if cfg.hand_min_score < 0 else cfg.hand_min_score
    idx = select(pos, scorer.score(X), thr, cfg.same_part_m)
    if not idx.size:
        return C, px, cls
    return (
        np.vstack([C, pos[idx]]),
        np.vstack([px, project_uv(pos[idx], K)]),
        np.append(cls, np.ones(idx.size, cls.dtype)),
    )


def gate_to_track(endpoints: np.ndarray, predicted: np.ndarray, gate_m: float, min_m: float = 0.0) -> np.ndarray:
    """The hand detections the tracker may use (beyond the thesis): each detected hand is an
    unlabelled attractor, assigned to the nearer of the tracker's predicted hands (Hungarian over
    both; the tracker's state decides left and right, not the detector's side guess), and kept
    only within ``gate_m`` of it. A hand farther from both predicted hands is no evidence about
    where the tracked arm is: the explicit cue (§6.3, ``cues.explicit_cue``) is rescaled over the
    particles, so one far detection, true or false, pulls the whole body's final weighting toward
    the particles that happen to reach for it.

    endpoints : (5, 3) identified detections (ENDPOINTS order, NaN: none); predicted : (5, 3) the
    tracker's model endpoints (NaN: unknown, that slot keeps nothing). gate_m ≤ 0: ``endpoints``
    as they are. Returns a (5, 3) copy with the hand rows (1, 2) re-assigned or NaN.
    """
    if gate_m <= 0:
        return endpoints
    from scipy.optimize import linear_sum_assignment

    out = np.array(endpoints, float, copy=True)
    H = out[1:3][np.all(np.isfinite(out[1:3]), axis=1)]
    out[1:3] = np.nan
    slots = [k for k in (1, 2) if np.all(np.isfinite(predicted[k]))]
    if len(H) and slots:
        D = np.linalg.norm(np.asarray(predicted, float)[slots][:, None, :] - H[None], axis=2)
        for i, j in zip(*linear_sum_assignment(D)):
            if min_m < D[i, j] <= gate_m:
                out[slots[i]] = H[j]
    return out


def arm_hypotheses(
    x: np.ndarray, endpoints: np.ndarray, predicted: np.ndarray, dims, rng: np.random.Generator, far_m: float
) -> list[np.ndarray]:
    """States (28,) for the tracker's re-check (:meth:`tracker.pf.ParticleFilter.recheck`) from the
    detected hands that :func:`gate_to_track` leaves out (beyond the thesis; the thesis' IK proposals
    from a detected hand, §7.2, as hypotheses instead of particles): for each detected hand farther
    than ``far_m`` from both predicted hands, each arm in turn reaches for it (:func:`tracker.ik.limb_ik`,
    the wrist one hand length from the hand toward the shoulder, :func:`tracker.ik.end_target`). The
    re-check takes one only where it explains the depth clearly better than the estimate, so a false
    hand costs a refinement, not a pulled arm. x : (28,) the estimate; endpoints, predicted : (5, 3)."""
    from tracker import ik

    out: list[np.ndarray] = []
    P = np.asarray(predicted, float)[1:3]
    for h in np.asarray(endpoints, float)[1:3]:
        if not np.all(np.isfinite(h)):
            continue
        d = np.linalg.norm(P - h, axis=1)
        if np.any(np.isfinite(d) & (d <= far_m)):
            continue
        for limb in ("rarm", "larm"):
            t = ik.end_target(limb, h, x[None], dims)
            out.append(ik.limb_ik(x[None], limb, t, dims, rng, n_swivel=4)[0])
    return out
