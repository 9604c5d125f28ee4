"""Residual clock offset from depth consistency (what thesis §6.4.3 "manually adjusted").

Markers sit on the body surface, so a marker projected through the calibration into a depth
frame taken at the same instant lands on a pixel whose depth is (nearly) the marker's own
depth. With a wrong time offset δ, moving markers land on the wrong place (background,
another limb) and the depth disagrees. Each marker's residual ``r = D(u, v) - z`` should be
constant over time at the right offset (its bias — marker radius, surface shape — does not depend
on δ); the cost of δ is the mean over Kinect frames and markers of ``min((r - centre_k)², c²)``
(truncated so that occluded markers, whose pixel shows something in front, add a constant;
markers whose residual is never stable — silhouette markers seeing the background — are left
out). δ is searched on a uniform 1 ms grid over ±``search_s``; the cost's slow trend over the
range (a running median over 160 ms: the share of markers that happen to land on *some* surface
drifts with δ; 80 ms also flattened the broad, rounded dip of fast motions such as running in
place) is removed and the sharpest dip located by a least-squares parabola through the
points within ±6 ms of its lowest point. A pixel without depth is a state of its own
(:data:`NO_DEPTH`), not a dropped sample. The uncertainty is the robust spread (1.4826 MAD) of
that minimum over bootstrap resamples of *blocks* of consecutive Kinect frames (up to 1 s; the
whole search redone), so a cost without a clear minimum (a static subject) shows as a large σ.

Depth frames are streamed once (generators), never all held in memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.calib_io import Calibration
from postproc.clock import ClockFit


#: residual (mm) recorded for a marker whose pixel has no depth. "No depth" is a state of its own,
#: far from every real residual: a marker on IR-dark hair or a grazing surface sits on a hole in
#: every frame at the right δ (a timing signal as strong as a stable depth), for other markers
#: it is a miss. Dropping these samples instead biases δ by up to 4 ms: the projector shadow
#: lies on one side of the body only, and the hole-stable markers lose their signal.
NO_DEPTH = 1.0e6


@dataclass(frozen=True)
class Refinement:
    offset_ns: float      #: residual offset to add to the clock's offset (= minus the best δ)
    sigma_ns: float       #: bootstrap standard deviation
    n_frames: int
    n_samples: int
    cost_at_zero: float
    cost_at_best: float
    grid_ns: np.ndarray   #: (G,) offsets evaluated
    cost: np.ndarray      #: (G,) mean truncated cost (mm²)
    at_edge: bool         #: the minimum lies on the edge of the search range (unreliable)


def residuals(markers: np.ndarray, first_frame: int, clock: ClockFit, calib: Calibration,
              frames, grid_ns: np.ndarray, subsample: int = 1) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Depth residuals ``D(u, v) - z`` of every marker, frame and candidate offset.

    markers : (T, K, 3) world mm, NaN where not measured; frames : iterable of (stamp_ns, depth (H, W) uint16 mm),
    the depth possibly subsampled (``depth_full[::subsample, ::subsample]``).
    Returns (F, G, K) float32 mm, NaN where the marker is missing or off-image, ``NO_DEPTH`` where
    its pixel has no depth (see :data:`NO_DEPTH`).
    """
    T, K, _ = markers.shape
    G = grid_ns.size
    out = []
    for stamp_ns, depth in frames:
        r = np.full((G, K), np.nan, dtype=np.float32)
        f = clock.mocap_frame(np.asarray(stamp_ns + grid_ns, dtype=np.float64)) - first_frame  # (G,)
        i = np.floor(f).astype(np.int64)
        ok = (i >= 0) & (i + 1 < T)
        if ok.any():
            ii = i[ok]
            u = (f[ok] - ii)[:, None, None]
            p = markers[ii] * (1 - u) + markers[ii + 1] * u  # (g, K, 3)
            pc = calib.world_to_camera(p.reshape(-1, 3))
            uv = calib.project(pc)
            H, W = depth.shape
            col = np.round(uv[:, 0] / subsample)
            row = np.round(uv[:, 1] / subsample)
            inside = np.isfinite(col) & (col >= 0) & (col < W) & (row >= 0) & (row < H)
            d = np.zeros(col.size)
            d[inside] = depth[row[inside].astype(np.int64), col[inside].astype(np.int64)]
            rr = np.where(inside & (d > 0), d - pc[:, 2], np.where(inside, NO_DEPTH, np.nan))
            r[ok] = rr.reshape(int(ok.sum()), K)
        out.append(r)
    return np.array(out, dtype=np.float32).reshape(-1, G, K)


def frame_costs(r: np.ndarray, trunc_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame truncated deviation of each marker's residual from its own median over the trial.

    A marker's residual is constant over time at the right offset (its depth bias — marker radius,
    surface shape — does not depend on time); a wrong offset adds ``v_z · δ`` and lateral slips.
    A pixel without depth (``NO_DEPTH``) is one more state a marker can be stable in.
    r : (F, G, K). Returns (sum of min(dev², c²) (F, G), count (F, G)).
    """
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(r, axis=0)  # (G, K)
    c2 = trunc_mm * trunc_mm
    # centre: mean of the samples within c of the median (smoother in δ than the median itself)
    near = np.abs(r - med[None]) < trunc_mm
    cnt = near.sum(axis=0)
    centre = np.where(cnt > 0, np.where(near, r, 0).sum(axis=0) / np.maximum(cnt, 1), med)
    dev2 = (r - centre[None]) ** 2
    # a marker counts only if, at some offset, its residual is stable in most frames (it lies on a
    # surface facing the camera, or behind a stable occluder); markers on the silhouette see
    # the background at a depth that varies with the motion and carry no timing signal
    fin = np.isfinite(dev2)
    with np.errstate(invalid="ignore", divide="ignore"):
        stable = (fin & (dev2 < c2)).sum(axis=0) / fin.sum(axis=0)  # (G, K), NaN where never seen
    use = np.nanmax(np.nan_to_num(stable, nan=0.0), axis=0) > 0.5  # (K,)
    dev2 = np.minimum(dev2[:, :, use], c2)
    valid = np.isfinite(dev2)
    return np.where(valid, dev2, 0).sum(axis=2).astype(np.float64), valid.sum(axis=2).astype(np.float64)


def _argmin_parabola(grid: np.ndarray, cost: np.ndarray, half_ns: float = 3e6) -> float:
    """Offset of the cost minimum: vertex of a least-squares parabola through the points within
    ``half_ns`` of the best grid point (at least three), else the best grid point."""
    ok = np.isfinite(cost)
    if not ok.any():
        return float("nan")
    j = int(np.argmin(np.where(ok, cost, np.inf)))
    sel = ok & (np.abs(grid - grid[j]) <= half_ns)
    if sel.sum() < 3:
        k = np.argsort(np.abs(grid - grid[j]) + np.where(ok, 0, np.inf))[:3]
        sel = np.zeros_like(ok)
        sel[k] = True
    x = (grid[sel] - grid[j]) / 1e6
    y = cost[sel]
    if np.ptp(x) == 0:
        return float(grid[j])
    a, b, _ = np.polyfit(x, y, 2)
    if a > 0:
        xm = -b / (2 * a)
        if x.min() <= xm <= x.max():
            return float(grid[j] + xm * 1e6)
    return float(grid[j])


def _best(grid: np.ndarray, cost: np.ndarray, detrend_pts: int) -> float:
    """Offset of the sharpest dip: the minimum of ``cost`` minus its running median over
    ``detrend_pts`` grid points (slow trends of the cost over ±0.2 s — the share of markers that
    happen to land on some surface changes with δ — are not timing information)."""
    from scipy.ndimage import median_filter

    ok = np.isfinite(cost)
    if ok.sum() < 5:
        return float("nan")
    c = np.where(ok, cost, np.nanmax(cost[ok]))
    hp = c - median_filter(c, size=detrend_pts, mode="nearest")
    hp[~ok] = np.nan
    # the dip is ~10 ms wide (motion blur of a 30 Hz frame, marker speed): a ±6 ms parabola finds
    # its centre where a narrow one would lock onto noise at its bottom
    return _argmin_parabola(grid, hp, half_ns=6e6)


def estimate(S: np.ndarray, N: np.ndarray, grid: np.ndarray, rng: np.random.Generator, n_boot: int = 200,
             detrend_ms: float = 160.0, step_ms: float = 1.0, block: int | None = None) -> tuple[np.ndarray, float, float]:
    """Cost curve, best δ and its bootstrap σ from per-frame costs.

    S, N : (F, G) per-frame cost sums and counts (:func:`frame_costs`), frames in time order;
    grid : (G,) ns. The bootstrap resamples *blocks* of ``block`` consecutive frames (default
    a tenth of the frames, 3 to 30 — 1 s at 30 Hz; circular): neighbouring frames see the same phase of the motion,
    so single-frame resampling treats them as independent and understates σ.
    Returns (cost (G,), best δ ns, σ ns).
    """
    pts = max(5, int(round(detrend_ms / step_ms)) | 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cost = S.sum(axis=0) / N.sum(axis=0)
    best = _best(grid, cost, pts)
    F = S.shape[0]
    boots = []
    if F >= 5 and np.isfinite(best):
        L = int(block) if block else max(3, min(30, F // 10))
        nb = -(-F // L)
        for _ in range(n_boot):
            idx = ((rng.integers(0, F, nb)[:, None] + np.arange(L)[None]) % F).ravel()[:F]
            with np.errstate(invalid="ignore", divide="ignore"):
                cb = S[idx].sum(axis=0) / N[idx].sum(axis=0)
            boots.append(_best(grid, cb, pts))
    b = np.asarray(boots, dtype=np.float64)
    b = b[np.isfinite(b)]
    # robust spread (1.4826 MAD about the estimate): a few resamples that jump to another dip do
    # not hide a clear minimum, a flat cost still gives a large spread
    sigma = float(1.4826 * np.median(np.abs(b - best))) if b.size else float("nan")
    return cost, best, sigma


def refine_offset(markers: np.ndarray, first_frame: int, clock: ClockFit, calib: Calibration, frames,
                  rng: np.random.Generator, search_s: float = 0.2, step_ms: float = 1.0, n_boot: int = 200,
                  trunc_mm: float = 15.0, detrend_ms: float = 160.0, subsample: int = 1) -> Refinement:  # type: ignore[no-untyped-def]
    """Search the residual offset (see module docstring). ``markers`` must hold measured samples only.

    The grid is uniform (``step_ms`` over ±``search_s``) so that no offset is favoured; the
    minimum is taken after removing the cost's slow trend (running median over ``detrend_ms``);
    the bootstrap redoes the whole search on resampled blocks of frames, so a cost without a clear dip
    (a static subject gives no timing signal) shows as a large ``sigma_ns``.
    """
    half = search_s * 1e3
    grid = np.arange(-half, half + 1e-9, step_ms) * 1e6
    S, N = frame_costs(residuals(markers, first_frame, clock, calib, frames, grid, subsample), trunc_mm)
    cost, best, sigma = estimate(S, N, grid, rng, n_boot=n_boot, detrend_ms=detrend_ms, step_ms=step_ms)
    F = S.shape[0]
    j0 = int(np.argmin(np.abs(grid)))
    at_edge = bool(np.isfinite(best) and abs(best) >= search_s * 1e9 - 0.5 * detrend_ms * 1e6)
    # δ* matches Kinect frame k with the MOCAP sample at host time stamp_k + δ*, so the clock's
    # host time of every MOCAP frame moves by -δ*
    return Refinement(-best, sigma, F, int(N[:, j0].sum()), float(cost[j0]) if F else float("nan"),
                      float(np.nanmin(cost)) if np.isfinite(cost).any() else float("nan"), grid, cost, at_edge)
