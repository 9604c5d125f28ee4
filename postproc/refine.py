"""Residual clock offset from depth consistency (what thesis §6.4.3 "manually adjusted").

Markers sit on the body surface, so a marker projected through the calibration into a depth
frame taken at the same instant lands on a pixel whose depth is (nearly) the marker's own
depth. With a wrong time offset δ, moving markers land on the wrong place (background,
another limb) and the depth disagrees. Each marker's residual ``r = D(u, v) - z`` should be
constant over time at the right offset (its bias — marker radius, surface shape — does not depend
on δ). A pixel without depth is a state of its own (:data:`NO_DEPTH`), not a dropped sample.

Cost (:func:`pair_costs`): for every frame and marker, the mean over the other frames of
``min((r_i - r_m)², c²)`` — pairwise, so that no per-marker centre has to be chosen (a median
centre flips between the surface and the hole state as δ changes and put spurious, narrow dips
into the cost that every bootstrap resample shared: confident, wrong minima on fast motions).
Markers never stable at any δ (silhouette markers seeing the background) are left out.
δ is searched on a uniform grid of :data:`GRID_STEP_MS` (1 ms) over ±``search_s``. The cost is a V (the share of samples
that leave their surface grows with ``|v·δ|`` on both sides); its tip is the centre of a symmetric
V fitted over ±``V_HALF_MS`` (:func:`v_tips`) — the flanks fix it far better than the rounded,
quantised bottom (Kinect depth steps are ~18 mm at 2.5 m).

Uncertainty (:func:`refine_offset`): ``σ² = σ_boot² + ((δ₁ − δ₂)/2)² + ((δ − δ_depth)/2)² + σ_model²`` —
the block bootstrap of frames (the whole fit redone), the two halves of the trial searched each on
its own, and the search on the depth values alone (holes left out; the hole state follows the
projector shadow and grazing limb sides, which lie on one side of a limb, so the two cues carry
different systematic errors). These two catch biases the bootstrap cannot see because every
resample shares them; ``σ_model`` (:data:`MODEL_SIGMA_MS`) is the error left on development trials
that all of them missed. A cost without a V (a static subject) shows as a large or infinite σ.

Depth frames are streamed once (generators), never all held in memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from postproc.calib_io import Calibration
from postproc.clock import ClockFit

#: residual (mm) recorded for a marker whose pixel has no depth. "No depth" is a state of its own,
#: far from every real residual: a marker on IR-dark hair or a grazing surface sits on a hole in
#: every frame at the right δ (a timing signal as strong as a stable depth), for other markers
#: it is a miss. Dropping these samples instead biases δ by up to 4 ms: the projector shadow
#: lies on one side of the body only, and the hole-stable markers lose their signal.
NO_DEPTH = 1.0e6

#: half-width (ms) of the window over which the cost's V is fitted (:func:`v_tips`)
V_HALF_MS = 30.0
#: step (ms) of the offset grid. Fixed: :func:`v_tips` counts grid points (its 9-point smoothing is 9 ms,
#: the 4 points blanked at each end 4 ms, a fit window must hold 80 % of ``2·V_HALF_MS + 1`` points), so
#: another step would change what those mean; :func:`refine_from_residuals` refuses any other grid
GRID_STEP_MS = 1.0
#: fewest Kinect frames in each half of the trial for the halves check
MIN_HALF_FRAMES = 10
#: model error (ms) added to σ in quadrature: on 16 development trials in the virtual lab (M02, M04,
#: M14, M16, M18; seeds 30–33, 8 s) the refinements that passed every check were off by 0.9 ms RMS
#: (up to 2.2 ms) — a bias of the depth cue itself on some motions that the trial's halves and the
#: depth-only search share, so no internal check can see it
MODEL_SIGMA_MS = 1.0


@dataclass(frozen=True)
class Refinement:
    offset_ns: float  #: residual offset to add to the clock's offset (= minus the best δ)
    sigma_ns: float  #: uncertainty: block bootstrap, halves and depth-only checks combined (inf: undetermined)
    n_frames: int
    n_samples: int
    cost_at_zero: float
    cost_at_best: float
    grid_ns: np.ndarray  #: (G,) offsets evaluated
    cost: np.ndarray  #: (G,) mean truncated cost (mm²)
    at_edge: bool  #: the minimum lies on the edge of the search range, or no V was found (unreliable)
    sigma_boot_ns: float = float("nan")  #: block-bootstrap part of ``sigma_ns``
    halves_offset_ns: tuple[float, float] = (float("nan"), float("nan"))  #: each half of the trial on its own
    depth_only_offset_ns: float = float("nan")  #: the search on depth values alone (holes left out)
    n_markers: int = 0  #: markers used (stable at some offset)


def residuals(
    markers: np.ndarray,
    first_frame: int,
    clock: ClockFit,
    calib: Calibration,
    frames,
    grid_ns: np.ndarray,
    subsample: int = 1,
) -> np.ndarray:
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


@nb.njit(cache=True)
def _pair_cost_columns(X: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """X (F, C) float32 (NaN: no sample). out[i, j] = mean over the other valid frames m of
    min((X[i, j] - X[m, j])², c²): sorted values, prefix sums, a sliding window of width c.
    dens[j]: the largest share of column j's samples within c of one of them."""
    F, C = X.shape
    out = np.full((F, C), np.nan)
    dens = np.zeros(C)
    c2 = c * c
    for col in range(C):
        x = X[:, col]
        idx = np.where(np.isfinite(x))[0]
        n = idx.size
        if n < 2:
            continue
        v = x[idx].astype(np.float64)
        o = np.argsort(v)
        s = v[o]
        p1 = np.zeros(n + 1)
        p2 = np.zeros(n + 1)
        for a in range(n):
            p1[a + 1] = p1[a] + s[a]
            p2[a + 1] = p2[a] + s[a] * s[a]
        lo = 0
        hi = 0
        for a in range(n):
            while s[a] - s[lo] >= c:
                lo += 1
            if hi < a + 1:
                hi = a + 1
            while hi < n and s[hi] - s[a] < c:
                hi += 1
            m = hi - lo
            if m > dens[col] * n:
                dens[col] = m / n
            near = m * s[a] * s[a] - 2.0 * s[a] * (p1[hi] - p1[lo]) + (p2[hi] - p2[lo])
            out[idx[o[a]], col] = (max(near, 0.0) + (n - m) * c2) / (n - 1)
    return out, dens


def pair_costs(
    r: np.ndarray, trunc_mm: float, use: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame pairwise consistency of each marker's residual with its residual in the other frames.

    At the right offset a marker's residual is the same in every frame (its depth bias does not depend
    on time); the cost of frame i is ``mean_m min((r_i - r_m)², c²)`` summed over the used markers.
    Pairwise, there is no per-marker centre to pick: a centre (the median over frames) jumps between
    two states (surface / no depth) as δ changes, and put spurious dips into the cost that every
    bootstrap resample shared (confident, wrong minima on fast motions).
    A marker is used (``use`` None) when at some offset more than half of its samples lie within ``c``
    of one value — on a surface facing the camera, behind a stable occluder, or on a hole; markers on
    the silhouette see the background at a depth that varies with the motion and carry no timing signal.
    r : (F, G, K). Returns (sum over used markers (F, G), number of markers (F, G), use (K,) bool).
    """
    F, G, K = r.shape
    if F < 2:
        return np.zeros((F, G)), np.zeros((F, G)), np.zeros(K, bool)
    X = np.ascontiguousarray(r.reshape(F, -1) if use is None else r[:, :, use].reshape(F, -1), dtype=np.float32)
    P, dens = _pair_cost_columns(X, float(trunc_mm))
    if use is None:
        use = dens.reshape(G, K).max(axis=0) > 0.5
        P = P.reshape(F, G, K)[:, :, use]
    else:
        P = P.reshape(F, G, -1)
    valid = np.isfinite(P)
    return np.where(valid, P, 0.0).sum(axis=2), valid.sum(axis=2).astype(np.float64), np.asarray(use, bool)


def v_tips(
    grid: np.ndarray, cost: np.ndarray, half_ms: float = V_HALF_MS, search_ms: float = 20.0, step_ms: float = 0.25
) -> np.ndarray:
    """Tip of the cost's V: centre ``c`` of the symmetric fit ``a + b·|δ - c|`` (b > 0, least squares over
    ``|δ - c| ≤ half_ms``), searched within ``search_ms`` of the lowest point of the lightly smoothed cost.

    A marker that is off by δ lands ``v·|δ|`` away on either side, so the share of samples that leave
    their surface grows with |δ| on both sides: the cost is a V whose flanks fix its centre far better than
    its rounded, noisy bottom (a parabola through the bottom was off by 2–4 ms on fast motions).
    grid : (G,) ns, uniform with step :data:`GRID_STEP_MS` (the smoothing width and the fit window's
    point count assume it; ``step_ms`` is the step of the candidate centres, not of the grid);
    cost : (B, G) or (G,). Returns (B,) ns (NaN where no V is found).
    """
    y = np.atleast_2d(np.asarray(cost, dtype=np.float64))
    B, G = y.shape
    g = grid / 1e6
    ok = np.isfinite(y)
    out = np.full(B, np.nan)
    if G < 9:
        return out
    fill = np.where(ok, y, np.nanmax(np.where(ok, y, -np.inf), axis=1, keepdims=True))
    sm = np.apply_along_axis(lambda v: np.convolve(v, np.ones(9) / 9, "same"), 1, fill)
    sm[:, :4] = np.inf
    sm[:, -4:] = np.inf
    j0 = np.argmin(sm, axis=1)
    cand = np.arange(g[0], g[-1] + 1e-9, step_ms)  # (C,)
    x = np.abs(g[None, :] - cand[:, None])  # (C, G)
    m = (x <= half_ms).astype(np.float64)
    ax = m * x
    yz = np.where(ok, y, 0.0)
    mk = ok.astype(np.float64)
    n = mk @ m.T  # (B, C)
    sx, sxx = mk @ ax.T, mk @ (ax * x).T
    sy, sxy, syy = yz @ m.T, yz @ ax.T, (yz * yz) @ m.T
    det = n * sxx - sx * sx
    with np.errstate(invalid="ignore", divide="ignore"):
        b = (n * sxy - sx * sy) / det
        a = (sy - b * sx) / n
        rss = (syy - a * sy - b * sxy) / n
    bad = ~(det > 0) | ~(b > 0) | (n < 0.8 * (2 * half_ms + 1))  # not a V, or a window cut by the range edge
    rss = np.where(bad, np.inf, rss)
    near = np.abs(cand[None, :] - g[j0][:, None]) <= search_ms
    rss = np.where(near, rss, np.inf)
    for i in range(B):
        k = int(np.argmin(rss[i]))
        if not np.isfinite(rss[i, k]):
            continue
        c = cand[k]
        if 0 < k < cand.size - 1 and np.isfinite(rss[i, k - 1]) and np.isfinite(rss[i, k + 1]):
            d2 = rss[i, k - 1] - 2 * rss[i, k] + rss[i, k + 1]
            if d2 > 0:
                c += 0.5 * step_ms * (rss[i, k - 1] - rss[i, k + 1]) / d2
        # both flanks must rise above the bottom (a slope or a Λ also fits some ``a + b|δ - c|``)
        yi, oi = y[i], ok[i]
        lo = oi & (g >= c - half_ms) & (g <= c - half_ms / 2)
        hi = oi & (g >= c + half_ms / 2) & (g <= c + half_ms)
        mid = oi & (np.abs(g - c) <= half_ms / 4)
        if lo.any() and hi.any() and mid.any() and min(yi[lo].mean(), yi[hi].mean()) > yi[mid].mean():
            out[i] = c * 1e6
    return out


def estimate(
    S: np.ndarray,
    N: np.ndarray,
    grid: np.ndarray,
    rng: np.random.Generator,
    n_boot: int = 200,
    block: int | None = None,
) -> tuple[np.ndarray, float, float]:
    """Cost curve, tip of its V and the block-bootstrap σ from per-frame costs.

    S, N : (F, G) per-frame cost sums and counts (:func:`pair_costs`), frames in time order;
    grid : (G,) ns. The bootstrap resamples *blocks* of ``block`` consecutive frames (default
    a tenth of the frames, 3 to 30 — 1 s at 30 Hz; circular): neighbouring frames see the same phase of
    the motion, so single-frame resampling treats them as independent and understates σ.
    Returns (cost (G,), best δ ns, σ ns = 1.4826 MAD of the resampled tips about the estimate; NaN
    when there is no bootstrap: n_boot = 0, F < 5 or no V — :func:`refine_from_residuals` then makes σ inf).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        cost = S.sum(axis=0) / N.sum(axis=0)
    best = float(v_tips(grid, cost)[0])
    F = S.shape[0]
    sigma = float("nan")
    if F >= 5 and np.isfinite(best) and n_boot > 0:
        L = int(block) if block else max(3, min(30, F // 10))
        nb_ = -(-F // L)
        idx = ((rng.integers(0, F, (n_boot, nb_))[:, :, None] + np.arange(L)[None, None]) % F).reshape(n_boot, -1)[
            :, :F
        ]
        w = np.zeros((n_boot, F))
        np.add.at(w, (np.repeat(np.arange(n_boot), F), idx.ravel()), 1.0)  # (B, F) times each frame is drawn
        Sb = w @ S  # (B, G)
        Nb = w @ N
        with np.errstate(invalid="ignore", divide="ignore"):
            b = v_tips(grid, Sb / Nb)
        # a resample without a V counts as far off (a flat cost gives no timing signal)
        b = np.where(np.isfinite(b), b, best + 1e9)
        sigma = float(1.4826 * np.median(np.abs(b - best)))
    return cost, best, sigma


def offset_grid(search_s: float = 0.2) -> np.ndarray:
    """(G,) ns: the uniform offset grid, :data:`GRID_STEP_MS` over ±``search_s``."""
    half = search_s * 1e3
    return np.arange(-half, half + 1e-9, GRID_STEP_MS) * 1e6


def refine_offset(
    markers: np.ndarray,
    first_frame: int,
    clock: ClockFit,
    calib: Calibration,
    frames,
    rng: np.random.Generator,
    search_s: float = 0.2,
    n_boot: int = 200,
    trunc_mm: float = 15.0,
    subsample: int = 1,
) -> Refinement:
    """Search the residual offset (see module docstring). ``markers`` must hold measured samples only.

    :func:`residuals` on :func:`offset_grid` then :func:`refine_from_residuals`.
    """
    grid = offset_grid(search_s)
    r = residuals(markers, first_frame, clock, calib, frames, grid, subsample)
    return refine_from_residuals(r, grid, rng, search_s=search_s, n_boot=n_boot, trunc_mm=trunc_mm)


def refine_from_residuals(
    r: np.ndarray,
    grid: np.ndarray,
    rng: np.random.Generator,
    search_s: float = 0.2,
    n_boot: int = 200,
    trunc_mm: float = 15.0,
) -> Refinement:
    """The offset, its σ and checks from a residual cube r (F, G, K) mm (:func:`residuals`) on grid (G,) ns
    (:func:`offset_grid` of ``search_s``; another step raises ValueError).

    The grid is uniform so that no offset is favoured. σ combines the
    block bootstrap with the disagreement of the two halves of the trial, each searched on its own
    (:func:`pair_costs` recomputed within the half), with that of the depth-only search, and with
    :data:`MODEL_SIGMA_MS` (module docstring). The bootstrap
    keeps every frame's pairing with the whole trial, so a bias that the whole trial shares stays hidden
    from it; two disjoint halves see different stretches of the motion. A half without a V makes σ infinite.
    """
    grid = np.asarray(grid, dtype=np.float64)
    if grid.size < 2 or not np.allclose(np.diff(grid), GRID_STEP_MS * 1e6, rtol=0, atol=1.0):
        raise ValueError(
            f"refine_from_residuals: the offset grid must be uniform with step {GRID_STEP_MS:g} ms "
            "(v_tips counts grid points); use offset_grid()"
        )
    r = np.asarray(r)
    if r.ndim != 3 or r.shape[1] != grid.size:
        raise ValueError(
            f"refine_from_residuals: residuals of shape {r.shape} do not match a grid of {grid.size} offsets"
        )
    F = r.shape[0]
    S, N, use = pair_costs(r, trunc_mm)
    cost, best, sigma_boot = estimate(S, N, grid, rng, n_boot=n_boot)
    halves = (float("nan"), float("nan"))
    if F >= 2 * MIN_HALF_FRAMES:
        hs = []
        for part in (r[: F // 2], r[F // 2 :]):
            Sh, Nh, _ = pair_costs(part, trunc_mm, use)
            with np.errstate(invalid="ignore", divide="ignore"):
                hs.append(float(v_tips(grid, Sh.sum(axis=0) / Nh.sum(axis=0))[0]))
        halves = (hs[0], hs[1])
    # the same search on the depth values alone (pixels without depth left out): a second cue whose
    # systematic error differs — the hole state follows the projector shadow and grazing limb sides,
    # which lie on one side of a limb only; the depth values follow the surface
    depth_only = float("nan")
    if F >= 2:
        rd = np.where(r >= 0.5 * NO_DEPTH, np.float32(np.nan), r)
        Sd, Nd, _ = pair_costs(rd, trunc_mm)
        with np.errstate(invalid="ignore", divide="ignore"):
            depth_only = float(v_tips(grid, Sd.sum(axis=0) / Nd.sum(axis=0))[0])
    if np.isfinite(halves[0]) and np.isfinite(halves[1]) and np.isfinite(sigma_boot):
        # no V from depth alone: no check (the caller warns: depth_only_offset_ns is NaN)
        cue = 0.5 * (best - depth_only) if np.isfinite(depth_only) else 0.0
        sigma = float(
            np.sqrt(sigma_boot**2 + (0.5 * (halves[0] - halves[1])) ** 2 + cue**2 + (MODEL_SIGMA_MS * 1e6) ** 2)
        )
    else:  # too few frames for the halves, a half without a V, or no bootstrap: undetermined
        sigma = float("inf")
    at_edge = False
    if not np.isfinite(best) and F and np.isfinite(cost).any():
        # no V anywhere inside the range: report the lowest point, flagged as unreliable
        best, at_edge = float(grid[int(np.nanargmin(cost))]), True
    elif np.isfinite(best):
        at_edge = bool(abs(best) >= search_s * 1e9 - V_HALF_MS * 1e6)
    j0 = int(np.argmin(np.abs(grid)))
    # δ* matches Kinect frame k with the MOCAP sample at host time stamp_k + δ*, so the clock's
    # host time of every MOCAP frame moves by -δ*
    return Refinement(
        -best,
        sigma,
        F,
        int(N[:, j0].sum()) if F else 0,
        float(cost[j0]) if F else float("nan"),
        float(np.nanmin(cost)) if F and np.isfinite(cost).any() else float("nan"),
        grid,
        cost,
        at_edge,
        sigma_boot_ns=sigma_boot,
        halves_offset_ns=(-halves[0], -halves[1]),
        depth_only_offset_ns=-depth_only,
        n_markers=int(use.sum()),
    )
