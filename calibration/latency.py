"""The Kinect's stamp latency, measured on a board both systems see moving (issue 15; thesis §6.4.1).

The MOCAP clock is tied to the host clock by the sync box to a few µs, but a Kinect frame's host stamp
lags its exposure by the USB/driver transfer latency (10–20 ms), which no timestamp reveals. It belongs to
the device on its host, not to a trial, so it is measured where a known target moves: the calibration
board carried between its placements (the calibration run) or swept before the camera for a few seconds
(a *sync gesture*), its markers recorded by the MOCAP system through the link.

Model. Kinect frame k has stamp ``s_k`` (the device clock mapped to the host by the whole recording's
lower envelope, ``capture.clockmap.fit_device_clock``) and was exposed at ``s_k − L``. The MOCAP samples
have host times from the sync box (``mocap_clock``). For a trial offset δ the MOCAP points at ``s_k − δ``
(linear interpolation, camera frame through the calibration) give the board's marker plane; shifted by
the marker height away from the camera it is the board surface. Inside the markers' image hull (shrunk
towards its centre, so a phantom or a board edge never brings background in) the depth pixels should lie
on that plane: ``m_k(δ)`` = median(depth − plane depth) over them. At δ = L it is the same (≈ 0) in every
frame; at a wrong δ the moving board's plane is where the board was |δ − L| earlier, so ``m_k`` departs in
proportion to the board's speed along its normal. Cost(δ) = Σ_k min((m_k − median_k m_k)², 30²) over the
frames where the board moves (MOCAP centroid > 100 mm/s); coarse grid −30…+100 ms (2 ms), fine grid
0.25 ms around the best, parabola through the minimum.

Uncertainty: ``σ² = σ_boot² + ((δ₁ − δ₂)/2)²`` — σ_boot the robust spread (1.4826 MAD) of 200 bootstrap
resamples of blocks of 5 consecutive moving frames on the fine grid, δ₁, δ₂ the two halves of the moving
frames searched each on its own. Not determined (no value written, the reason says why): fewer than
``MIN_MOVING`` moving frames (a board that never moves), the minimum at the edge of the search, or
σ > ``MAX_SIGMA_MS``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from calibration.errors import InputError
from capture.sessionfiles import CALIBRATION_YAML

MIN_MOVING = 10  #: frames with the board moving needed for an estimate
MOVING_MM_S = 100.0  #: centroid speed that counts as moving
MAX_SIGMA_MS = 3.0  #: above this the estimate is "not determined"
TRUNC_MM = 30.0
COARSE_MS = (-30.0, 100.0, 2.5)
FINE_HALF_MS, FINE_STEP_MS = 3.0, 0.25
METHODS = ("calibration-board", "sync-gesture")


@dataclass(frozen=True)
class KinectLatency:
    """The Kinect stamp latency of ``device_serial`` on ``host`` (ms): ``value_ms`` None = not determined
    (``reason`` says why). ``halves_ms`` (2,), ``sigma_boot_ms``: the parts of σ; ``n_frames``: moving frames."""

    value_ms: float | None
    sigma_ms: float | None
    device_serial: str
    host: str
    method: str
    n_frames: int
    reason: str = ""
    sigma_boot_ms: float | None = None
    halves_ms: tuple = field(default_factory=tuple)
    clock: str = "box-anchored"
    session: str = ""

    @property
    def determined(self) -> bool:
        return self.value_ms is not None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["halves_ms"] = [float(h) for h in self.halves_ms]
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = CALIBRATION_YAML) -> KinectLatency:
        """Read a ``kinect_latency`` block; an InputError naming ``source`` and the key if it is malformed."""
        if not isinstance(d, dict):
            raise InputError(f"{source}: kinect_latency must be a mapping, got {type(d).__name__}")
        for k in ("value_ms", "sigma_ms", "device_serial", "host", "method", "n_frames"):
            if k not in d:
                raise InputError(
                    f"{source}: kinect_latency lacks '{k}'; re-run `kinlab calibrate extrinsics` "
                    "or `kinlab calibrate latency`"
                )
        v, s = d["value_ms"], d["sigma_ms"]
        for k, x in (("value_ms", v), ("sigma_ms", s)):
            if x is not None and not (isinstance(x, (int, float)) and math.isfinite(x)):
                raise InputError(f"{source}: kinect_latency.{k} must be a number or null, got {x!r}")
        if v is not None and (s is None or s <= 0 or not -200 < v < 500):
            raise InputError(
                f"{source}: kinect_latency {v} ms with σ {s}: outside −200…500 ms or without a "
                "positive sigma_ms; re-measure it"
            )
        return cls(
            None if v is None else float(v),
            None if s is None else float(s),
            str(d["device_serial"]),
            str(d["host"]),
            str(d["method"]),
            int(d["n_frames"]),
            str(d.get("reason", "")),
            None if d.get("sigma_boot_ms") is None else float(d["sigma_boot_ms"]),
            tuple(float(h) for h in d.get("halves_ms") or ()),
            str(d.get("clock", "box-anchored")),
            str(d.get("session", "")),
        )


# ------------------------------------------------------------------ the MOCAP clock from the sync events
def mocap_clock(events: list, rate_hz: float, first_frame: int, source: str) -> tuple[float, float, str]:
    """(offset_ns, host ns per MOCAP frame, method) from the link's sync events (capture.records.SyncEvent).

    Box-anchored when the box time-stamps the trigger and the frames (host time of the trigger sent + the
    box's counter, box→host rate from the lower envelope of the receive times); else the lower envelope of
    (frame, receive time), which keeps the link's minimum receive latency (0.5–2 ms) in the offset.
    The same model as postproc's clock (postproc/clock.py), so the latency means the same in both rooms.
    """
    from capture.clockmap import lower_envelope

    fr = [e for e in events if e.kind == "frame" and e.mocap_frame >= 0]
    if len(fr) < 3:
        raise InputError(
            f"{source}: {len(fr)} MOCAP frame sync events; the Kinect latency needs the run recorded "
            "with the MOCAP link (kinlab record --mocap …)"
        )
    n = np.array([e.mocap_frame for e in fr], float)
    host = np.array([e.host_time_ns for e in fr], np.int64)
    h0 = int(host.min())
    sent = [e for e in events if e.kind == "trigger" and e.box_time_us < 0]
    ack = [e for e in events if e.kind == "trigger" and e.box_time_us >= 0]
    box = np.array([e.box_time_us for e in fr], float)
    if sent and ack and (box >= 0).all():
        b0 = float(box.min())
        _, slope = lower_envelope((box - b0) * 1e-3, (host - h0) * 1e-6)
        per_frame_us, box_first_us = np.polyfit(n - first_frame, box, 1)
        off = float(sent[0].host_time_ns) + slope * (box_first_us - float(ack[0].box_time_us)) * 1e3
        return off, slope * per_frame_us * 1e3, "box-anchored"
    a, b = lower_envelope((n - first_frame), (host - h0) * 1e-6)
    return h0 + a * 1e6, b * 1e6, "lower-envelope"


# ------------------------------------------------------------------ the estimator
@dataclass
class _Inputs:
    stamps_ns: np.ndarray  # (F,) int64 Kinect stamps (lower-envelope mapping)
    depth: list  # F × (H, W) uint16 mm
    P_cam: np.ndarray  # (T, C, 3) MOCAP points in the camera frame, mm, NaN missing
    t_mocap_ns: np.ndarray  # (T,) float host times of the MOCAP samples, relative to ref_ns
    ref_ns: int


def _points_at(inp: _Inputs, t_rel_ns: float) -> np.ndarray:
    """(n, 3) MOCAP points at host time t (relative ns): linear interpolation between the two samples
    around it, points present in both only."""
    tm = inp.t_mocap_ns
    j = int(np.searchsorted(tm, t_rel_ns)) - 1
    if j < 0 or j + 1 >= tm.size:
        return np.zeros((0, 3))
    w = (t_rel_ns - tm[j]) / (tm[j + 1] - tm[j])
    P = (1 - w) * inp.P_cam[j] + w * inp.P_cam[j + 1]
    return P[np.isfinite(P).all(axis=1)]


_TRIPLES = np.random.default_rng(15).integers(0, 2**31, size=(64, 3))


def _plane(P: np.ndarray) -> tuple[np.ndarray, float, np.ndarray] | None:
    """Robust plane through (n, 3) points (mm): (unit normal pointing away from the camera, d with n·p = d,
    inlier mask), or None with < 6 inliers. RANSAC over 64 fixed triples (10 mm gate), then least squares
    (SVD) on the inliers, twice — a phantom or a ghost beside the board never tilts it."""
    n = len(P)
    if n < 6:
        return None
    idx = _TRIPLES % n
    A, B, C = P[idx[:, 0]], P[idx[:, 1]], P[idx[:, 2]]
    N = np.cross(B - A, C - A)
    ln = np.linalg.norm(N, axis=1)
    ok = ln > 1e-6
    if not ok.any():
        return None
    N, A = N[ok] / ln[ok, None], A[ok]
    cnt = (np.abs(np.einsum("pk,tk->tp", P, N) - np.einsum("tk,tk->t", A, N)[:, None]) < 10.0).sum(axis=1)
    b = int(np.argmax(cnt))
    if cnt[b] < 6:
        return None
    keep = np.abs((P - A[b]) @ N[b]) < 10.0
    for _ in range(2):
        if keep.sum() < 6:
            return None
        c = P[keep].mean(axis=0)
        _, _, vt = np.linalg.svd(P[keep] - c, full_matrices=False)
        nrm = vt[2]
        keep = np.abs((P - c) @ nrm) < 8.0
    if keep.sum() < 6:
        return None
    c = P[keep].mean(axis=0)
    if nrm @ c < 0:
        nrm = -nrm
    return nrm, float(nrm @ c), keep


class _Grid:
    """Pixel sample grid (every ``step``-th pixel) with its undistorted rays."""

    def __init__(self, camera, shape: tuple[int, int], step: int = 4):
        import cv2

        H, W = shape
        self.step = step
        vv, uu = np.mgrid[step // 2 : H : step, step // 2 : W : step]
        self.uu, self.vv = uu, vv
        pts = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64).reshape(-1, 1, 2)
        und = cv2.undistortPoints(pts, np.asarray(camera.K, float), np.asarray(camera.D, float)).reshape(-1, 2)
        self.rays = np.column_stack([und, np.ones(len(und))]).reshape(uu.shape + (3,))


def _frame_residual(inp: _Inputs, k: int, delta_ns: float, camera, grid: _Grid, marker_h: float) -> float:
    """m_k(δ): median depth − board-plane depth (mm) inside the shrunk marker hull; NaN if unusable."""
    import cv2

    P = _points_at(inp, float(inp.stamps_ns[k] - inp.ref_ns) - delta_ns)
    if len(P) < 6:
        return float("nan")
    pl = _plane(P)
    if pl is None:
        return float("nan")
    nrm, d, keep = pl
    Q = P[keep]
    c = Q.mean(axis=0)
    Qs = c + 0.7 * (Q - c)  # shrink the hull towards its centre
    uv = camera.project(Qs)
    if not np.isfinite(uv).all():
        return float("nan")
    s = grid.step
    mask = np.zeros(grid.uu.shape, np.uint8)
    hull = cv2.convexHull(np.round((uv - s // 2) / s).astype(np.int32))
    cv2.fillConvexPoly(mask, hull, 1)
    sel = mask.astype(bool)
    if sel.sum() < 20:
        return float("nan")
    D = inp.depth[k][grid.vv[sel], grid.uu[sel]].astype(float)
    ok = D > 0
    if ok.sum() < 20:
        return float("nan")
    r = grid.rays[sel][ok]
    z_plane = (d + marker_h) / (r @ nrm)
    return float(np.median(D[ok] - z_plane))


def _cost(M: np.ndarray) -> np.ndarray:
    """(G,) cost of residual matrix M (F, G): Σ_f min((m − median_f m)², TRUNC²) over the frames usable at
    every δ of the grid (the same frames for all δ: a frame whose MOCAP trajectories change within the
    search — the board picked up — would otherwise weigh in at some δ only)."""
    M = M[np.isfinite(M).all(axis=1)]
    if len(M) == 0:
        return np.full(M.shape[1], np.inf)
    med = np.median(M, axis=0)
    return np.minimum((M - med) ** 2, TRUNC_MM**2).sum(axis=0)


def _argmin(cost: np.ndarray, grid_ms: np.ndarray) -> tuple[float, bool]:
    """Minimum of a sampled cost by a parabola through the best point and its neighbours; (δ, at_edge)."""
    i = int(np.argmin(cost))
    if i == 0 or i == len(cost) - 1:
        return float(grid_ms[i]), True
    y0, y1, y2 = cost[i - 1], cost[i], cost[i + 1]
    den = y0 - 2 * y1 + y2
    off = 0.5 * (y0 - y2) / den if den > 0 else 0.0
    return float(grid_ms[i] + np.clip(off, -1, 1) * (grid_ms[1] - grid_ms[0])), False


def estimate(
    inp: _Inputs,
    camera,
    marker_h: float,
    rng: np.random.Generator,
    *,
    device_serial: str,
    host: str,
    method: str,
    clock: str,
    session: str,
    progress=None,
) -> KinectLatency:
    """The latency from prepared inputs (see module docstring); ``progress(i, n)`` per grid step if given."""
    F = len(inp.stamps_ns)
    grid = _Grid(camera, inp.depth[0].shape)

    def lat(reason: str, n: int, value=None, sigma=None, boot=None, halves=()) -> KinectLatency:
        return KinectLatency(value, sigma, device_serial, host, method, n, reason, boot, tuple(halves), clock, session)

    # moving frames: the MOCAP centroid speed around each frame's stamp (δ = 0; 20 ms either side)
    speed = np.full(F, np.nan)
    for k in range(F):
        t = float(inp.stamps_ns[k] - inp.ref_ns)
        a, b = _points_at(inp, t - 20e6), _points_at(inp, t + 20e6)
        pa, pb = _plane(a) if len(a) >= 6 else None, _plane(b) if len(b) >= 6 else None
        if pa is not None and pb is not None:
            speed[k] = np.linalg.norm(b[pb[2]].mean(axis=0) - a[pa[2]].mean(axis=0)) / 0.04
    moving = np.nonzero(speed > MOVING_MM_S)[0]
    if moving.size < MIN_MOVING:
        return lat(
            f"not determined: the board moves (MOCAP centroid > {MOVING_MM_S:g} mm/s) in {moving.size} "
            f"Kinect frames, {MIN_MOVING} are needed — carry the board between placements while both "
            "systems record, or record a sync gesture (kinlab calibrate latency)",
            int(moving.size),
        )

    def residuals(deltas_ms: np.ndarray) -> np.ndarray:
        M = np.full((moving.size, deltas_ms.size), np.nan)
        for g, dm in enumerate(deltas_ms):
            for i, k in enumerate(moving):
                M[i, g] = _frame_residual(inp, int(k), dm * 1e6, camera, grid, marker_h)
            if progress is not None:
                progress(g, deltas_ms.size)
        return M

    coarse = np.arange(COARSE_MS[0], COARSE_MS[1] + 1e-9, COARSE_MS[2])
    Mc = residuals(coarse)
    d0, edge = _argmin(_cost(Mc), coarse)
    if edge:
        return lat(
            f"not determined: the depth/MOCAP consistency has no minimum inside {COARSE_MS[0]:g}…"
            f"{COARSE_MS[1]:g} ms (best at {d0:+.0f} ms)",
            int(moving.size),
        )
    fine = d0 + np.arange(-FINE_HALF_MS, FINE_HALF_MS + 1e-9, FINE_STEP_MS)
    Mf = residuals(fine)
    Mf = Mf[np.isfinite(Mf).all(axis=1)]
    if len(Mf) < MIN_MOVING:
        return lat(
            f"not determined: only {len(Mf)} moving frames with the board's markers seen throughout the search",
            int(len(Mf)),
        )
    value, edge = _argmin(_cost(Mf), fine)
    if edge:
        return lat(f"not determined: the fine search around {d0:+.1f} ms hit its edge", int(moving.size))
    # bootstrap over blocks of 5 consecutive moving frames
    n = len(Mf)
    blk = 5
    starts = np.arange(0, n, blk)
    boot_list = []
    for _ in range(200):
        pick = rng.choice(starts, size=starts.size, replace=True)
        rows = np.concatenate([np.arange(s, min(n, s + blk)) for s in pick])
        boot_list.append(_argmin(_cost(Mf[rows]), fine)[0])
    boots = np.array(boot_list)
    s_boot = float(1.4826 * np.median(np.abs(boots - np.median(boots))))
    h = n // 2
    halves = (_argmin(_cost(Mf[:h]), fine)[0], _argmin(_cost(Mf[h:]), fine)[0])
    sigma = math.sqrt(s_boot**2 + ((halves[0] - halves[1]) / 2) ** 2 + FINE_STEP_MS**2 / 12)
    if sigma > MAX_SIGMA_MS:
        return lat(
            f"not determined: estimate {value:+.2f} ms but σ {sigma:.2f} ms > {MAX_SIGMA_MS:g} ms (bootstrap "
            f"{s_boot:.2f} ms, halves {halves[0]:+.2f} / {halves[1]:+.2f} ms)",
            int(n),
            None,
            None,
            s_boot,
            halves,
        )
    return lat("", int(n), round(value, 3), round(sigma, 3), round(s_boot, 3), tuple(round(x, 3) for x in halves))


# ------------------------------------------------------------------ from a session
def measure_session(
    session: str | Path,
    camera,
    R_world_camera: np.ndarray,
    t_world_camera_mm: np.ndarray,
    marker_height_mm: float,
    *,
    mocap: str | Path | None = None,
    method: str = "calibration-board",
    rng: np.random.Generator | None = None,
    progress=None,
) -> KinectLatency:
    """Measure the Kinect stamp latency on a recorded session (folder with capture.mcap, its MOCAP export
    beside it or ``mocap``): its depth frames, frame stamps and sync events, the calibration's camera and
    T_world_camera (mm)."""
    from calibration.mocapfile import find_mocap, read_mocap
    from capture import topics
    from capture.clockmap import fit_device_clock
    from capture.errors import CaptureError
    from capture.sessionreader import SessionReader

    if method not in METHODS:
        raise InputError(f"latency method must be one of {', '.join(METHODS)}, got {method!r}")
    session = Path(session)
    sdir = session.parent if session.is_file() else session
    mpath = Path(mocap) if mocap else find_mocap(sdir)
    mo = read_mocap(mpath)
    with SessionReader(session) as r:
        where = str(r.path)
        meta = r.metadata.get("session", {}) if isinstance(r.metadata, dict) else {}
        events = r.sync_events()
        st = [s for s in r.frame_stamps() if s.stream.endswith("depth")]
        frames = [(int(f.sequence), np.asarray(f.image)) for f in r.iter_frames(topics.DEPTH)]
    if not frames:
        raise InputError(f"{where}: no depth frames on {topics.DEPTH}; the Kinect latency is measured on depth")
    if len(st) < 2:
        raise InputError(f"{where}: no Kinect frame stamps (/kinect/frame_stamps); record the run with `kinlab record`")
    try:
        dfit = fit_device_clock([s.device_timestamp_us for s in st], [s.host_receive_ns for s in st], where)
    except CaptureError as exc:
        raise InputError(str(exc)) from None
    dev_of = {s.frame_index & 0xFFFFFFFF: s.device_timestamp_us for s in st if s.stream == "depth"}
    frames = [(i, d) for i, d in frames if i in dev_of]
    stamps = dfit.stamp_ns([dev_of[i] for i, _ in frames])
    off, per_frame, clock = mocap_clock(events, mo.rate_hz, mo.first_frame, where)
    T = mo.positions.shape[0]
    ref = int(stamps[0])
    t_m = (off - ref) + np.arange(T) * per_frame
    P = (np.asarray(mo.positions, float) - np.asarray(t_world_camera_mm, float)) @ np.asarray(R_world_camera, float)
    inp = _Inputs(np.asarray(stamps, np.int64), [d for _, d in frames], P, t_m, ref)
    return estimate(
        inp,
        camera,
        float(marker_height_mm),
        rng or np.random.default_rng(0),
        device_serial=str(meta.get("device_serial", "")),
        host=str(meta.get("host", "")),
        method=method,
        clock=clock,
        session=str(sdir),
        progress=progress,
    )


def session_latency(src, res, board, mocap) -> KinectLatency:
    """The latency of the extrinsics run ``src`` (calibration.inputs.FrameSource of a session) with the solved
    ``res`` (ExtrinsicsResult: camera, fit.R, fit.t) — "not determined" (with the reason) where the run cannot
    give it (recorded without the MOCAP link, no depth, a board that never moves)."""
    import sys

    sdir = src.session_dir
    try:
        lat = measure_session(
            src.path,
            res.camera,
            np.asarray(res.fit.R),
            np.asarray(res.fit.t),
            float(board.marker_height_mm),
            mocap=mocap,
            method="calibration-board",
        )
    except InputError as exc:
        from capture.sessionreader import SessionReader

        with SessionReader(src.path) as r:
            meta = r.metadata.get("session", {}) if isinstance(r.metadata, dict) else {}
        lat = KinectLatency(
            None,
            None,
            str(meta.get("device_serial", "")),
            str(meta.get("host", "")),
            "calibration-board",
            0,
            f"not determined: {exc}",
            session=str(sdir),
        )
    if lat.determined:
        print(
            f"kinlab: Kinect stamp latency {lat.value_ms:.2f} ± {lat.sigma_ms:.2f} ms ({lat.n_frames} frames with the "
            f"board moving; device {lat.device_serial or '?'} on {lat.host or '?'})",
            file=sys.stderr,
        )
    else:
        print(
            f"kinlab: warning: {sdir}: Kinect stamp latency {lat.reason}; calibration.yaml records it as not "
            "determined (post-processing falls back to each trial's own estimate)",
            file=sys.stderr,
        )
    return lat


def latency_into(lat: KinectLatency | None, d: dict) -> dict:
    """``d`` (a calibration.yaml dict) with ``kinect_latency`` set from ``lat`` (nothing for None); a latency
    that is not determined adds a warning, never a value."""
    if lat is None:
        return d
    d = dict(d)
    d["kinect_latency"] = lat.to_dict()
    if not lat.determined:
        d["warnings"] = list(d.get("warnings") or []) + [f"Kinect stamp latency {lat.reason}"]
    return d


def write_latency_yaml(path: str | Path, lat: KinectLatency) -> Path:
    """``latency.yaml`` of a sync gesture: ``{kinlab_latency: 1, kinect_latency: {...}}`` (written whole)."""
    import os

    import yaml

    p = Path(path)
    tmp = p.with_name(p.name + ".part")
    tmp.write_text(yaml.safe_dump({"kinlab_latency": 1, "kinect_latency": lat.to_dict()}, sort_keys=False))
    os.replace(tmp, p)
    return p


def load_latency(path: str | Path) -> KinectLatency:
    """Read a ``latency.yaml`` (sync gesture) or the ``kinect_latency`` block of a calibration.yaml."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"latency file {p} not found; measure it with `kinlab calibrate latency`")
    try:
        d = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise InputError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(d, dict) or "kinect_latency" not in d:
        raise InputError(f"{p}: no kinect_latency block; is this the output of `kinlab calibrate latency`?")
    return KinectLatency.from_dict(d["kinect_latency"], str(p))
