"""Depth preprocessing and body-part detection (thesis §5.2.4, §6.1).

Pipeline of one frame (:func:`detect`):

1. foreground (:func:`foreground`): pixels nearer than the background model by
   ``bg_margin_mm`` (background subtraction, §4.3.4) or inside a depth gate (pre-segmented
   depth, only the person non-zero, needs neither); holes filled, median filter (§5.2.4); the
   largest connected component is the body;
2. the dense m1 map (§6.1.2): 36 radial directions, search range 0–180 mm converted to pixels
   at each pixel's depth, a sharp depth *increase* counts (§6.1.1), on a grid whose cell is
   ``cell_mm`` at the body's depth (:func:`grid_step`: 4 px at 640×480 and 2.6 m, the thesis'
   "every 4 pixels"; 2 px at 320×240);
3. endpoints, default ``method="geodesic"`` (beyond the thesis, :func:`geodesic_parts`): the
   accumulative geodesic extrema of the body's surface graph (:mod:`tracker.geodesic`),
   classified in the body's frame (head above the centroid, feet the lowest, hands the other
   thin extrema with m1 ≥ ``t_end`` that pass the terminal-point test), hand slots the extrema
   left empty filled from the Tier-2 points; identities per class (:func:`identify_classes`).
   Hands come from the per-pixel body-part forest (:mod:`tracker.parts_forest`): a hand hanging
   at the thigh is no geodesic extremum, but the forest labels it.
   ``hand_source="scored"`` (:mod:`tracker.hands`): the forest's hand clusters, each with a
   confidence from its surroundings (forearm next to it, legs, place on the body, silhouette
   ring), the two surest above the scorer's threshold — fewer, surer hands; the tracker uses them
   only near its own predicted hands and as re-check hypotheses (``hand_track_*``, ``hand_hyp_m``,
   :func:`tracker.hands.gate_to_track`). ``"both"``: forest hands, the shape hands fill the slots
   left; ``"forest"``; ``"shape"`` (the default): the geodesic and Tier-2 hands alone (no forest;
   "scored" is better on real depth but picks false hands on the virtual lab's body, docs/tracker.md).
   ``method="lsc"`` is the thesis' path, steps 3–5 below:
3. Tier-1 points: grid pixels with m1 ≥ 0.85 (endpoint body parts); limbs are 0.5 ≤ m1 < 0.85;
4. Tier-2 points: bottom-up agglomerative clustering (average linkage) of the Tier-1 points'
   3D positions, merging stops at the precision (§6.1.3); cluster centres in 3D from depth
   (the 0.1 quantile of the members' depths: the extremity nearest the camera); beyond the
   thesis, a terminal-point test drops Tier-2 points that are no endpoint body part: an elbow
   or knee (two branches of the body leave it) or a point pressed against the torso (its one
   branch is wider than a limb) — the thesis' failure case of elbows taken for hands (§6.5.2);
5. identification (§6.1.4) into head, right/left hand, right/left foot
   (:data:`tracker.skeleton.ENDPOINTS` order): temporal association with the previous
   frame's positions (Hungarian assignment with a gate), and the initial-pose heuristic when
   5 Tier-2 points are found but fewer than 5 identified.

Units: depth images in mm; 3D positions in metres, camera frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import numpy as np

from calibration.camera import project_points
from tracker import skeleton as sk


@dataclass(frozen=True)
class DetectConfig:
    """Parameters of :func:`detect` (thesis values where the thesis gives them)."""

    step: int = 4  # grid step of the m1 map, pixels (§6.1.2: every 4 pixels)
    n_dir: int = 36  # radial directions (§6.1.2)
    range_mm: float = 180.0  # search range (§6.1.2)
    jump_mm: float = 80.0  # a depth increase larger than this is a "sharp" one (§6.1.1)
    t_end: float = 0.85  # m1 threshold of endpoint body parts (§6.1.2)
    t_limb: float = 0.5  # m1 threshold of limbs (§6.1.2)
    precision_m: float = 0.12  # clustering stops at this cluster distance (§6.1.3)
    cluster_z_weight: float = 0.0  # depth's weight in the clustering distance
    depth_quantile: float = 0.1  # a Tier-2 point's depth: this quantile of its members' depths (tier2)
    branch_radius_mm: float = 160.0  # terminal-point test of Tier-2 points at this radius (0: off; tier2)
    branch_step_mm: float = 30.0  # neighbouring pixels further apart in depth are not connected
    branch_min_exit_mm: float = 40.0  # a branch leaves through a rim at least this long (pixels × mm/px)
    branch_link_px: int = 3  # exit pixels this close belong to one branch
    branch_max_width_mm: float = 300.0  # an endpoint's one branch is a limb or the neck, narrower than the torso
    min_points: int = 2  # Tier-2 points from fewer Tier-1 points are dropped
    bg_margin_mm: float = 100.0  # foreground: this much nearer than the background
    gate_mm: tuple[float, float] = (400.0, 4500.0)  # valid depth range
    median_ksize: int = 5
    fill_shadows: int = 2  # passes of 5×5 max-filling of invalid pixels before the median (0: off)
    min_area: int = 800  # a body component smaller than this (pixels) is no body
    gate_m: float = 0.30  # temporal association gate (§6.1.4)
    heuristic_tol_m: float = 0.15  # RMS tolerance of the initial-pose layout (§6.1.4)
    heuristic_subsets: bool = True  # beyond §6.1.4: best 5 of up to heuristic_max points
    heuristic_max: int = 9
    with_m23: bool = False
    single_opening: bool = True  # Tier-1 also needs one run of misses on the ring (§5.2.2); False: §6.1 only
    # --- endpoint finder (beyond the thesis): "geodesic" (default) or "lsc" (Tier-1/Tier-2 of §6.1 above)
    method: str = "geodesic"
    cell_mm: float = 20.0  # grid cell at the body's median depth, mm (0: use ``step`` pixels as is)
    geo_jump_mm: float = 80.0  # surface-graph neighbours further apart in depth are not joined
    geo_max: int = 10  # at most this many geodesic extrema per frame
    geo_min_sep_m: float = 0.25  # an extremum lies at least this far (geodesic) from the centre and earlier ones
    part_radius_m: float = 0.08  # a part's position: mean of the surface within this geodesic radius of its tip
    foot_radius_m: float = 0.15  # ... a foot's (its tip is the outer corner of a leg cut flat at the floor)
    head_radius_m: float = 0.12  # ... the head's (its tip is the crown; the head is ~23 cm tall)
    thin_radius_m: float = 0.15  # thinness: surface area within this geodesic radius of the tip / radius²
    hand_thin_max: float = 1.0  # a hand's thinness is at most this (a tube ≈ width/radius; a torso corner ≥ π/4)
    head_above_m: float = 0.35  # the head lies at least this far above the body's centroid
    head_side_m: float = 0.20  # ... and at most this far to its side
    foot_below_m: float = 0.45  # a foot lies at least this far below the body's centroid
    hand_min_sep_m: float = 0.30  # a hand's geodesic separation (from the centre and the other extrema)
    same_part_m: float = 0.12  # two extrema of one class closer than this are one part
    hand_branch_test: bool = True  # hands also pass the terminal-point test (branch_* above)
    hand_lsc: bool = True  # Tier-2 points (lsc path) fill the hand slots the geodesic extrema left
    # hands: "scored" (default: forest hand clusters scored by tracker.hands, fitted on real depth and the virtual
    # lab: the two surest, nothing fills), "shape" (geodesic extrema + Tier-2, no forest: the tracker's own,
    # tracker.runner.TrackOptions), from the body-part forest (tracker.parts_forest, trained on the virtual lab):
    # "both" (forest hands first, the shape hands fill), "forest"
    hand_source: str = "scored"
    forest_p_min: float = 0.4  # pixels with P(hand) at least this are hand pixels
    forest_precision_m: float = 0.10  # ... clustered (average linkage) up to this distance
    forest_min_cm2: float = 20.0  # a hand: its cluster's Σ P(hand)·area at least this (cm²)
    forest_keep_cm2: float = 8.0  # ... or this, within gate_m of the previous frame's hand
    forest_mode_m: float = 0.0  # a hand's position: the cluster's densest point (mean shift, this radius; 0: mean)
    # "scored" (tracker.hands): forest hand clusters of at least scored_min_cm2, each scored by the
    # candidate scorer (hand_model: '' the shipped tracker/hand_scorer.npz); the two best above the
    # scorer's own threshold (hand_min_score < 0) or above hand_min_score are the hands, nothing fills
    scored_min_cm2: float = 4.0
    hand_model: str = ""
    hand_min_score: float = -1.0
    # with "scored", the tracker (tracker.runner) uses a detected hand only within this distance of one of its
    # predicted hands, assigned to the nearer one (tracker.hands.gate_to_track; 0: every identified hand as the
    # detector labelled it) ...
    hand_track_gate_m: float = 0.30
    hand_track_min_m: float = 0.15  # ... and only farther than this from it (a smaller gap is the detector's noise)
    hand_hyp_m: float = 0.15  # a hand farther than this from both predicted hands: re-check hypotheses (0: none)


@dataclass(frozen=True)
class Detections:
    """What the detector found in one frame.

    mask : (H, W) bool body foreground. depth : (H, W) uint16 mm, filtered, 0 off the body.
    m1 : (Hg, Wg) float32 grid map, −1 off the body (m2, m3 likewise, or None).
    candidates : (M, 3) Tier-2 points, metres. candidates_px : (M, 2) (u, v).
    endpoints : (5, 3) identified endpoint positions (ENDPOINTS order), NaN where not found.
    endpoint_px : (5, 2). endpoint_src : (5,) index into candidates or −1.
    empty : True when no body was found in the frame.
    candidate_class : (M,) int 0 head / 1 hand / 2 foot (``method="geodesic"``), None (``"lsc"``).
    step : the grid step of m1 in pixels (:func:`grid_step`; it varies with the body's depth).
    """

    mask: np.ndarray = field(repr=False)
    depth: np.ndarray = field(repr=False)
    m1: np.ndarray = field(repr=False)
    candidates: np.ndarray
    candidates_px: np.ndarray
    endpoints: np.ndarray
    endpoint_px: np.ndarray
    endpoint_src: np.ndarray
    step: int
    empty: bool = False
    m2: np.ndarray | None = field(default=None, repr=False)
    m3: np.ndarray | None = field(default=None, repr=False)
    candidate_class: np.ndarray | None = None  # (M,) 0 head, 1 hand, 2 foot (geodesic method), None (lsc)


def background_model(frames: np.ndarray) -> np.ndarray:
    """Per-pixel median of a background clip, ignoring invalid (0) samples.

    frames : (T, H, W) uint16 mm. Returns (H, W) uint16, 0 where never valid.
    """
    f = np.asarray(frames, dtype=np.float32)
    f[f <= 0] = np.nan
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(f, axis=0)
    return np.nan_to_num(med, nan=0.0).astype(np.uint16)


def _fg(d: np.ndarray, bg: np.ndarray | None, cfg: DetectConfig) -> np.ndarray:
    lo, hi = cfg.gate_mm
    fg = (d >= lo) & (d <= hi)
    if bg is not None:
        import cv2

        thr = cv2.subtract(bg, np.full_like(bg, int(cfg.bg_margin_mm)))  # saturating uint16
        fg &= (bg == 0) | (d < thr)
    return fg


def foreground(
    depth: np.ndarray, background: np.ndarray | None, cfg: DetectConfig = DetectConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """Body foreground of one depth frame (§5.2.4, §6.1).

    depth : (H, W) uint16 mm. background : (H, W) uint16 mm or None (depth gate only).
    Returns (mask (H, W) bool, filtered depth (H, W) uint16 with 0 off the body).
    The work (median filter, opening, connected components) is done inside the bounding
    box of the raw foreground only.
    """
    import cv2

    H, W = depth.shape
    empty = (np.zeros(depth.shape, bool), np.zeros(depth.shape, np.uint16))
    raw = _fg(depth, background, cfg)
    rows, cols = np.flatnonzero(raw.any(axis=1)), np.flatnonzero(raw.any(axis=0))
    if rows.size == 0:
        return empty
    m = cfg.median_ksize + 2
    r0, r1 = max(rows[0] - m, 0), min(rows[-1] + m + 1, H)
    c0, c1 = max(cols[0] - m, 0), min(cols[-1] + m + 1, W)
    d: np.ndarray = np.ascontiguousarray(depth[r0:r1, c0:c1], dtype=np.uint16)
    if cfg.fill_shadows:
        # invalid pixels (the Kinect's projector shadows beside an arm, dark spots) take the
        # farthest valid depth around them: the surface the shadow lies on, so that the shadow
        # between an arm and the torso is no false "depth increase" seen from the torso. Only
        # holes are filled — invalid pixels enclosed by valid ones —, not the invalid pixels
        # that reach the edge of the work window: on pre-segmented depth (only the person
        # non-zero) those are the removed background, and filling them would grow the body by
        # the filter's reach all round (arms thicker, the gaps beside them closed)
        kern = np.ones((5, 5), np.uint8)
        zero = (d == 0).astype(np.uint8)
        n, lab = cv2.connectedComponents(zero, connectivity=4)
        outer = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
        fillable = zero.astype(bool) & ~np.isin(lab, outer[outer > 0])
        for _ in range(cfg.fill_shadows):
            hole = fillable & (d == 0)
            if not hole.any():
                break
            d = np.where(hole, cv2.dilate(d, kern), d)
    d = cv2.medianBlur(d, cfg.median_ksize)
    fg = _fg(d, None if background is None else background[r0:r1, c0:c1], cfg)
    fg8 = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(fg8, connectivity=8)
    if n <= 1:
        return empty
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[big, cv2.CC_STAT_AREA] < cfg.min_area:
        return empty
    mask = np.zeros(depth.shape, bool)
    mask[r0:r1, c0:c1] = lab == big
    out = np.zeros(depth.shape, np.uint16)
    out[r0:r1, c0:c1] = np.where(mask[r0:r1, c0:c1], d, 0)
    return mask, out


def m_maps(depth_fg: np.ndarray, fx: float, cfg: DetectConfig = DetectConfig()):
    """Dense (m1, m2, m3, opening runs) maps of a foreground depth image; see :func:`tracker.kernels.m_maps`."""
    from tracker.kernels import m_maps as _k

    return _k(
        np.ascontiguousarray(depth_fg, dtype=np.uint16),
        float(fx),
        int(cfg.step),
        int(cfg.n_dir),
        float(cfg.range_mm),
        float(cfg.jump_mm),
        bool(cfg.with_m23),
    )


def backproject(
    u: np.ndarray, v: np.ndarray, z_m: np.ndarray, K: np.ndarray, dist: np.ndarray | None = None
) -> np.ndarray:
    """Pixels (u, v) at depth z (metres) → (..., 3) camera-frame points.

    ``dist`` (5,) plumb-bob k1 k2 p1 p2 k3: the depth image is registered to the colour image,
    whose pixels are distorted; they are undistorted first (OpenCV).
    """
    u, v, z_m = np.asarray(u, float), np.asarray(v, float), np.asarray(z_m, float)
    if dist is not None and np.any(np.asarray(dist) != 0) and u.size:
        import cv2

        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        n = cv2.undistortPoints(pts, K, np.asarray(dist, float)).reshape(-1, 2)
        xn, yn = n[:, 0].reshape(u.shape), n[:, 1].reshape(u.shape)
    else:
        xn, yn = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    return np.stack([xn * z_m, yn * z_m, z_m], axis=-1)


def project(P: np.ndarray, K: np.ndarray, dist: np.ndarray | None = None) -> np.ndarray:
    """Camera-frame points (..., 3) → pixels (..., 2), with plumb-bob distortion if ``dist`` (5,);
    NaN for a point on or behind the camera plane (the calibration room's lens model,
    :func:`calibration.camera.project_points`)."""
    return project_points(P, K, dist)


def cluster(points: np.ndarray, precision: float, min_points: int = 1) -> list[np.ndarray]:
    """Bottom-up agglomerative clustering (average linkage) that stops at ``precision`` (§6.1.3).

    points : (n, 3). Returns the index arrays of the clusters with ≥ ``min_points`` members.
    """
    n = len(points)
    if n == 0:
        return []
    if n == 1:
        return [np.array([0])] if min_points <= 1 else []
    from scipy.cluster.hierarchy import fcluster, linkage

    Z = linkage(points, method="average")
    lab = fcluster(Z, t=precision, criterion="distance")
    out = [np.flatnonzero(lab == c) for c in np.unique(lab)]
    return [c for c in out if c.size >= min_points]


def tier2(
    m1: np.ndarray,
    depth_fg: np.ndarray,
    K: np.ndarray,
    cfg: DetectConfig = DetectConfig(),
    runs: np.ndarray | None = None,
    dist: np.ndarray | None = None,
    exclude: np.ndarray | None = None,
    exclude_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Tier-1 points (m1 ≥ t_end; with ``runs``, one opening only) clustered into Tier-2 points.

    m1, runs : (Hg, Wg) grid maps. Returns ((M, 3) metres, (M, 2) pixels).

    A Tier-2 point's depth is the ``depth_quantile`` of its members' depths (default: near the
    nearest): the endpoint is the extremity of its limb, and when the limb points at the camera
    (a punch, a forearm held forward) the cluster spans hand, forearm and elbow in the image
    while the hand is the nearest surface; the median would put it at the elbow's depth.
    With ``branch_radius_mm`` > 0, Tier-2 points from which more than one body branch leaves
    (:func:`tracker.kernels.branch_counts`: an elbow or knee, the middle of a limb), or whose one
    branch is wider than ``branch_max_width_mm`` (a limb or the neck leaves a hand, foot or head;
    an elbow pressed against the torso opens onto the torso) are dropped — an endpoint body part
    is a terminal point (the failure of §6.5.2: elbows taken for hands).
    ``exclude`` (E, 3) metres: Tier-1 points within ``exclude_m`` (3D) of one of these are left
    out before clustering (parts found otherwise; fewer points to cluster).
    """
    t1 = m1 >= cfg.t_end
    if runs is not None and cfg.single_opening:
        t1 &= runs <= 1
    gi, gj = np.nonzero(t1)
    if gi.size == 0:
        return np.zeros((0, 3)), np.zeros((0, 2))
    v, u = gi * cfg.step, gj * cfg.step
    z = depth_fg[v, u].astype(float) / 1000.0
    P = backproject(u.astype(float), v.astype(float), z, K, dist)
    if exclude is not None and len(exclude) and exclude_m > 0:
        far = np.min(np.linalg.norm(P[:, None, :] - exclude[None], axis=2), axis=1) >= exclude_m
        if not far.any():
            return np.zeros((0, 3)), np.zeros((0, 2))
        P, u, v, z = P[far], u[far], v[far], z[far]
    # clustered in metres with depth down-weighted: a foot pointing at the camera stays one
    # blob although toe and heel differ in depth by more than the precision, while a hand held
    # in front of its elbow (30 cm nearer) stays apart from it
    Pc = P * np.array([1.0, 1.0, cfg.cluster_z_weight])
    cl = cluster(Pc, cfg.precision_m, cfg.min_points)
    if not cl:
        return np.zeros((0, 3)), np.zeros((0, 2))
    px = np.array([[u[c].mean(), v[c].mean()] for c in cl])
    zc = np.array([np.quantile(z[c], cfg.depth_quantile) for c in cl])
    if cfg.branch_radius_mm > 0:
        from tracker.kernels import branch_counts

        # reference pixel of each cluster: its member nearest to the centre (on the body)
        ref = np.array([c[np.argmin((u[c] - p[0]) ** 2 + (v[c] - p[1]) ** 2)] for c, p in zip(cl, px)])
        nb, widest = branch_counts(
            np.ascontiguousarray(depth_fg, dtype=np.uint16),
            float(K[0, 0]),
            u[ref].astype(np.int64),
            v[ref].astype(np.int64),
            float(cfg.branch_radius_mm),
            float(cfg.branch_step_mm),
            float(cfg.branch_min_exit_mm),
            int(cfg.branch_link_px),
        )
        keep = (nb <= 1) & (widest <= cfg.branch_max_width_mm)
        px, zc = px[keep], zc[keep]
    C = backproject(px[:, 0], px[:, 1], zc, K, dist)
    return C.reshape(-1, 3), px.reshape(-1, 2)


def grid_step(depth_fg: np.ndarray, mask: np.ndarray, fx: float, cfg: DetectConfig = DetectConfig()) -> int:
    """Grid step in pixels: ``cell_mm`` at the body's median depth (``cfg.step`` when ``cell_mm`` is 0).

    The m1 map and the surface graph then sample the same body alike at 320×240 and 640×480
    (a 20 mm cell is 4 px at fx 525 and 2.6 m, 2 px at fx 285.6 and 2.9 m).
    """
    if cfg.cell_mm <= 0 or not mask.any():
        return int(cfg.step)
    z = float(np.median(depth_fg[mask]))
    return int(np.clip(round(cfg.cell_mm * fx / max(z, 1.0)), 1, 16))


def geodesic_parts(
    depth_fg: np.ndarray,
    K: np.ndarray,
    step: int,
    cfg: DetectConfig = DetectConfig(),
    dist: np.ndarray | None = None,
    m1: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Endpoint candidates from the geodesic extrema of the body surface (:mod:`tracker.geodesic`).

    depth_fg : (H, W) uint16 mm, 0 off the body. Returns ((M, 3) metres, (M, 2) pixels, (M,) class
    0 head / 1 hand / 2 foot, (3,) the body's centroid, metres); M ≤ 5.

    Each extremum's part is the surface within ``part_radius_m`` (geodesic) of its tip: its
    position the mean pixel and the ``depth_quantile`` of the depths of that surface (the part's
    front, as in :func:`tier2`; 3D with the colour camera's distortion undone). Classes, in the body's frame (image up = up; centroid c of
    the body's surface): the head is the highest extremum at least ``head_above_m`` above c and at
    most ``head_side_m`` to its side (a hand in front of the face lies below the crown); feet the lowest extrema at least
    ``foot_below_m`` below c; hands the other extrema whose geodesic separation is at least
    ``hand_min_sep_m`` and whose surface is thin (area within ``thin_radius_m`` of the tip over
    that radius² at most ``hand_thin_max``: a forearm is a tube, an elbow on the hip or a
    shoulder corner is not). At most 1 head, 2 hands, 2 feet; extrema of a class closer than
    ``same_part_m`` are one part.
    """
    from tracker import geodesic as geo

    none = (np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0, np.int64), np.full(3, np.nan))
    # the graph over the body's bounding box only (grid rows/columns aligned with the m1 grid)
    rows, cols = np.flatnonzero(depth_fg.any(axis=1)), np.flatnonzero(depth_fg.any(axis=0))
    if rows.size == 0:
        return none
    gi0, gj0 = rows[0] // step, cols[0] // step
    gi1, gj1 = rows[-1] // step + 1, cols[-1] // step + 1
    P, valid, pix = geo.surface_grid(depth_fg, K, step, gi0, gi1, gj0, gj1)
    jump = cfg.geo_jump_mm / 1000.0
    seed, comp = geo.centre_seed(P, valid, jump)
    if seed < 0:
        return none
    idx, sep, _ = geo.extrema(P, valid, seed, jump, cfg.geo_max, cfg.geo_min_sep_m)
    if idx.size == 0:
        return none
    centre = P[comp].mean(axis=0)
    area = (P[..., 2] * step / K[0, 0]) * (P[..., 2] * step / K[1, 1])
    pxr, zr, thin = geo.part_stats(
        P,
        valid,
        pix.astype(np.float64),
        idx,
        jump,
        np.array([cfg.part_radius_m, cfg.foot_radius_m, cfg.head_radius_m]),
        cfg.thin_radius_m,
        cfg.depth_quantile,
        area,
    )
    px, zc = pxr[:, 0], zr[:, 0]
    C = backproject(px[:, 0], px[:, 1], zc, K, dist).reshape(-1, 3)
    dx, dy = C[:, 0] - centre[0], C[:, 1] - centre[1]
    cls = np.full(len(C), -1)

    def distinct(order: np.ndarray, k: int, c: int) -> None:
        kept: list[int] = []
        for i in order:
            if len(kept) == k:
                break
            if all(np.linalg.norm(C[i] - C[j]) >= cfg.same_part_m for j in kept):
                kept.append(int(i))
        cls[kept] = c

    head = np.flatnonzero((dy <= -cfg.head_above_m) & (np.abs(dx) <= cfg.head_side_m))
    if head.size:
        cls[head[np.argmin(C[head, 1])]] = 0
    feet = np.flatnonzero((dy >= cfg.foot_below_m) & (cls < 0))
    distinct(feet[np.argsort(-C[feet, 1])], 2, 2)
    m1_tip = np.ones(len(C)) if m1 is None else m1[gi0:gi1, gj0:gj1].ravel()[idx]
    hands = np.flatnonzero(
        (cls < 0)
        & (dy < cfg.foot_below_m)
        & (sep >= cfg.hand_min_sep_m)
        & (thin <= cfg.hand_thin_max)
        & (m1_tip >= cfg.t_end)
    )
    if cfg.hand_branch_test and cfg.branch_radius_mm > 0 and hands.size:
        # the terminal-point test of :func:`tier2` (an elbow has two branches, a shoulder corner
        # or an elbow on the hip one wider than a limb) at each hand candidate's part
        from tracker.kernels import branch_counts

        uv = np.rint(px[hands]).astype(np.int64)
        ok = depth_fg[uv[:, 1], uv[:, 0]] > 0
        nb, widest = branch_counts(
            np.ascontiguousarray(depth_fg, dtype=np.uint16),
            float(K[0, 0]),
            uv[:, 0].copy(),
            uv[:, 1].copy(),
            float(cfg.branch_radius_mm),
            float(cfg.branch_step_mm),
            float(cfg.branch_min_exit_mm),
            int(cfg.branch_link_px),
        )
        hands = hands[~ok | ((nb <= 1) & (widest <= cfg.branch_max_width_mm))]
    distinct(hands[np.argsort(-sep[hands])], 2, 1)
    for c, r in ((2, 1), (0, 2)):  # feet and head: their own, wider part around the tip
        sel = cls == c
        if sel.any():
            px[sel] = pxr[sel, r]
            C[sel] = backproject(pxr[sel, r, 0], pxr[sel, r, 1], zr[sel, r], K, dist).reshape(-1, 3)
    keep = cls >= 0
    return C[keep], px[keep], cls[keep], centre


def identify_classes(
    cands: np.ndarray,
    cls: np.ndarray,
    prev: np.ndarray,
    centre: np.ndarray,
    cfg: DetectConfig = DetectConfig(),
    roots: np.ndarray | None = None,
    reach: np.ndarray | None = None,
) -> np.ndarray:
    """Identities of classified candidates (head, hands, feet). Returns (5,) candidate index or −1.

    cands : (M, 3) metres; cls : (M,) 0 head / 1 hand / 2 foot; prev : (5, 3) previous endpoint
    positions (NaN: unknown); centre : (3,) the body's centroid. Within each class: temporal
    association with ``prev`` (Hungarian, ``gate_m``, §6.1.4); a candidate left over takes a slot
    left over by side — the subject's right is the image's left (as in the initial-pose
    heuristic) — and, with ``roots``/``reach`` (:func:`identify`), only a slot whose chain
    root lies within reach.
    """
    from scipy.optimize import linear_sum_assignment

    src = np.full(5, -1)
    for c, slots in ((0, [0]), (1, [1, 2]), (2, [3, 4])):
        cj = np.flatnonzero(cls == c)
        if cj.size == 0:
            continue
        known = [k for k in slots if np.all(np.isfinite(prev[k]))]
        if known:
            D = np.linalg.norm(prev[known][:, None, :] - cands[cj][None, :, :], axis=2)
            for i, j in zip(*linear_sum_assignment(D)):
                if D[i, j] <= cfg.gate_m:
                    src[known[i]] = cj[j]
        left = [j for j in cj if j not in set(src.tolist())]
        free = [k for k in slots if src[k] < 0]
        if roots is not None and reach is not None:
            ok = {
                (k, j): bool(np.all(np.isfinite(roots[k])) and np.linalg.norm(cands[j] - roots[k]) <= reach[k])
                for k in free
                for j in left
            }
        else:
            ok = {(k, j): True for k in free for j in left}
        if not left or not free:
            continue
        if len(free) == 1:
            k = free[0]
            # the side's candidate: right slot (first of the class) takes the smallest x
            order = sorted(left, key=lambda j: cands[j, 0] * (1 if k == slots[0] or len(slots) == 1 else -1))
            for j in order:
                if ok[(k, j)]:
                    src[k] = j
                    break
        elif len(left) == 1:
            j = left[0]
            k = slots[0] if cands[j, 0] < centre[0] else slots[1]
            if not ok[(k, j)]:
                k = slots[1] if k == slots[0] else slots[0]
            if ok[(k, j)]:
                src[k] = j
        else:
            a, b = sorted(left, key=lambda j: cands[j, 0])[:2]
            for k, j in ((slots[0], a), (slots[1], b)):
                if ok[(k, j)]:
                    src[k] = j
    return src


@functools.lru_cache(maxsize=16)
def initial_layout(dims: sk.BodyDims | None = None) -> np.ndarray:
    """Endpoint layout of the initial pose relative to its centroid, (5, 3) metres (§6.1.4)."""
    P = sk.forward_kinematics(sk.rest_state()[None], dims or sk.default_dims())[0, sk.ENDPOINT_INDEX]
    return P - P.mean(axis=0)


def identify(
    cands: np.ndarray,
    prev: np.ndarray,
    layout: np.ndarray,
    cfg: DetectConfig = DetectConfig(),
    roots: np.ndarray | None = None,
    reach: np.ndarray | None = None,
) -> np.ndarray:
    """Identities of Tier-2 points (§6.1.4). Returns (5,) candidate index per endpoint or −1.

    cands : (M, 3) metres. prev : (5, 3) previous positions of the endpoints (tracked or
    detected), NaN where unknown. layout : (5, 3) initial-pose layout (:func:`initial_layout`).
    roots, reach : optional (5, 3) positions of each endpoint's chain root (neck, shoulders,
    hips) and (5,) chain lengths — beyond the thesis: an endpoint the temporal gate missed may
    take a left-over candidate within reach of its root (nearest to its previous position).
    """
    from scipy.optimize import linear_sum_assignment

    src = np.full(5, -1)
    M = len(cands)
    known = np.flatnonzero(np.all(np.isfinite(prev), axis=1))
    if M and known.size:
        Dm = np.linalg.norm(prev[known, None, :] - cands[None, :, :], axis=2)
        r, c = linear_sum_assignment(Dm)
        for i, j in zip(r, c):
            if Dm[i, j] <= cfg.gate_m:
                src[known[i]] = j
    if 5 <= M <= cfg.heuristic_max and np.sum(src >= 0) < 5 and (M == 5 or cfg.heuristic_subsets):
        # initial-pose heuristic (§6.1.4, for exactly 5 points; beyond the thesis, optionally
        # the best-fitting 5 of up to heuristic_max): head topmost, feet the two lowest, hands
        # between; right = image left (subject facing the camera)
        from itertools import combinations

        best, best_rms = None, np.inf
        for combo in combinations(range(M), 5):
            sub = np.array(combo)
            order = sub[np.argsort(cands[sub, 1])]
            head, mid, low = order[0], order[1:3], order[3:5]
            hands = mid[np.argsort(cands[mid, 0])]
            feet = low[np.argsort(cands[low, 0])]
            guess = np.array([head, hands[0], hands[1], feet[0], feet[1]])
            Q = cands[guess] - cands[guess].mean(axis=0)
            rms = np.sqrt(np.mean(np.sum((Q[:, :2] - layout[:, :2]) ** 2, axis=1)))
            if rms < best_rms:
                best, best_rms = guess, rms
        if best is not None and best_rms <= cfg.heuristic_tol_m:
            return best
    if roots is not None and reach is not None and M:
        free_id = [i for i in range(5) if src[i] < 0 and np.all(np.isfinite(prev[i])) and np.all(np.isfinite(roots[i]))]
        free_c = [j for j in range(M) if j not in set(src.tolist())]
        if free_id and free_c:
            C = cands[free_c]
            cost = np.linalg.norm(prev[free_id, None, :] - C[None], axis=2)
            far = np.linalg.norm(roots[free_id, None, :] - C[None], axis=2) > reach[free_id, None]
            cost[far] = 1e6
            r, c = linear_sum_assignment(cost)
            for i, j in zip(r, c):
                if cost[i, j] < 1e6:
                    src[free_id[i]] = free_c[j]
    return src


def detect(
    depth: np.ndarray,
    K: np.ndarray,
    background: np.ndarray | None,
    prev: np.ndarray | None = None,
    layout: np.ndarray | None = None,
    cfg: DetectConfig = DetectConfig(),
    dist: np.ndarray | None = None,
    roots: np.ndarray | None = None,
    reach: np.ndarray | None = None,
) -> Detections:
    """Full detection of one frame (module docstring). depth (H, W) uint16 mm; K (3, 3); dist (5,) or None.

    roots, reach : see :func:`identify` (reach gating of left-over candidates).
    """
    if cfg.method not in ("geodesic", "lsc"):
        from tracker.errors import TrackerError

        raise TrackerError(f"detector method {cfg.method!r}: use 'geodesic' or 'lsc'")
    if cfg.hand_source not in ("forest", "shape", "both", "scored"):
        from tracker.errors import TrackerError

        raise TrackerError(f"detector hand_source {cfg.hand_source!r}: use 'forest', 'shape', 'both' or 'scored'")
    mask, dfg = foreground(depth, background, cfg)
    nan5 = np.full((5, 3), np.nan)
    if not mask.any():
        Hg, Wg = -(-depth.shape[0] // cfg.step), -(-depth.shape[1] // cfg.step)
        return Detections(
            mask,
            dfg,
            np.full((Hg, Wg), -1.0, np.float32),
            np.zeros((0, 3)),
            np.zeros((0, 2)),
            nan5,
            np.full((5, 2), np.nan),
            np.full(5, -1),
            cfg.step,
            empty=True,
        )
    step = grid_step(dfg, mask, K[0, 0], cfg)
    if step != cfg.step:
        cfg = replace(cfg, step=step)
    m1, m2, m3, runs = m_maps(dfg, K[0, 0], cfg)
    cls = None
    prev = nan5 if prev is None else prev
    if cfg.method == "geodesic":
        C, px, cls, centre = geodesic_parts(dfg, K, step, cfg, dist, m1)
        if cfg.hand_source == "scored":
            from tracker.hands import scored_hands

            C, px, cls = scored_hands(dfg, K, step, cfg, dist, C, px, cls, centre)
        elif cfg.hand_source != "shape":
            from tracker.parts_forest import merge_forest_hands

            C, px, cls = merge_forest_hands(dfg, K, step, cfg, dist, C, px, cls, prev)
        if (
            cfg.hand_source in ("shape", "both")
            and cfg.hand_lsc
            and np.sum(cls == 1) < 2
            and np.all(np.isfinite(centre))
        ):
            # Tier-2 points of §6.1 (terminal-point tested) as hands where the geodesic extrema
            # gave fewer than two: a fist held in front of the chest is an m1 blob of its own
            C2, px2 = tier2(m1, dfg, K, cfg, runs, dist, C, cfg.same_part_m)
            near = np.argsort(C2[:, 2])  # nearest the camera first: a fist is in front of its elbow
            for c2, p2 in zip(C2[near], px2[near]):
                if np.sum(cls == 1) >= 2:
                    break
                if c2[1] - centre[1] >= cfg.foot_below_m or (
                    len(C) and np.min(np.linalg.norm(C - c2, axis=1)) < cfg.same_part_m
                ):
                    continue
                C, px, cls = np.vstack([C, c2]), np.vstack([px, p2]), np.append(cls, 1)
        src = identify_classes(C, cls, prev, centre, cfg, roots, reach)
    else:
        C, px = tier2(m1, dfg, K, cfg, runs, dist)
        src = identify(C, prev, initial_layout() if layout is None else layout, cfg, roots, reach)
    ep = np.where((src >= 0)[:, None], C[np.maximum(src, 0)] if len(C) else nan5, np.nan)
    epx = np.where((src >= 0)[:, None], px[np.maximum(src, 0)] if len(C) else np.full((5, 2), np.nan), np.nan)
    return Detections(
        mask,
        dfg,
        m1,
        C,
        px,
        ep,
        epx,
        src,
        cfg.step,
        False,
        m2 if cfg.with_m23 else None,
        m3 if cfg.with_m23 else None,
        cls,
    )
