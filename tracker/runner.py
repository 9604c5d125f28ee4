"""Track one session: frames → detection → partitioned particle filter → estimates (per frame).

Frame status (:data:`STATUS`): 0 tracked; 1 no body in the foreground (the person left the
image, or nothing is in front of the background — the tracker keeps its state and goes on;
no estimate for that frame); 2 not initialised yet (auto-init waits for a frame where the head
and three more endpoints are identified); 3 re-initialised: from the detections after the
likelihood collapsed (a collapse is not counted while the body touches the image border), or
by the periodic re-check when another hypothesis fits the depth clearly better
(:meth:`tracker.pf.ParticleFilter.recheck`);
4 partly out of view — tracked, but the subject is leaving the image: the body foreground
touches the edge of the image part with depth (:func:`view_window` of the background clip;
at least :data:`BORDER_PX` pixels) or a joint of the estimate
projects outside the image (those joints are flagged in ``out_of_view``; they are the
filter's extrapolation, not seen).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from tracker import cues, hands, initpose, placed, stance
from tracker import detect as dt
from tracker import pf as pfm
from tracker import skeleton as sk
from tracker.inputs import Inputs

STATUS = {0: "tracked", 1: "no body", 2: "not initialised", 3: "re-initialised", 4: "partly out of view"}
BORDER_PX = 10
_ROOTS = np.array([sk.PT[p] for p in ("N", "RS", "LS", "RH", "LH")])


def view_window(depth: np.ndarray) -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1), inclusive: the bounding box of the valid (> 0) pixels of a raw
    (H, W) depth image — the part of the image the depth camera sees (the Kinect's depth,
    registered to the colour camera, has no data in bands along the image edges)."""
    ok = np.asarray(depth) > 0
    rows, cols = np.flatnonzero(ok.any(axis=1)), np.flatnonzero(ok.any(axis=0))
    if rows.size == 0:
        return 0, ok.shape[0] - 1, 0, ok.shape[1] - 1
    return int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])


def border_pixels(depth: np.ndarray, window: tuple[int, int, int, int] | None = None, band: int = 2) -> int:
    """Body-foreground pixels (depth > 0) of an (H, W) image within ``band`` pixels of the
    edges of ``window`` (:func:`view_window`; default the whole image)."""
    d = np.asarray(depth) > 0
    r0, r1, c0, c1 = window or (0, d.shape[0] - 1, 0, d.shape[1] - 1)
    inner = np.zeros_like(d)
    inner[r0 + band : r1 - band + 1, c0 + band : c1 - band + 1] = True
    win = np.zeros_like(d)
    win[r0 : r1 + 1, c0 : c1 + 1] = True
    return int(np.count_nonzero(d & win & ~inner))


def outside_image(
    P: np.ndarray, K: np.ndarray, shape: tuple[int, int], window: tuple[int, int, int, int] | None = None
) -> np.ndarray:
    """(J,) bool: points P (J, 3) (camera frame, m) behind the camera or projecting outside an
    image of ``shape`` (H, W), or outside ``window`` (:func:`view_window`) within it. Pinhole
    without distortion: the polynomial distortion folds far outside points back into the
    image, the pinhole does not (a few pixels off at the border)."""
    z = P[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * P[:, 0] / z + K[0, 2]
        v = K[1, 1] * P[:, 1] / z + K[1, 2]
    H, W = shape
    r0, r1, c0, c1 = window or (0, H - 1, 0, W - 1)
    return ~((z > 0) & (u >= c0) & (u <= c1) & (v >= r0) & (v <= r1))


def _reach(dims: sk.BodyDims) -> np.ndarray:
    """(5,) chain lengths root → endpoint (+10 %) of head, hands, feet."""
    L = dims.length
    arm_r = L["RS-RE"] + L["RE-RW"] + L["RW-RHd"]
    arm_l = L["LS-LE"] + L["LE-LW"] + L["LW-LHd"]
    leg_r = L["RH-RK"] + L["RK-RA"] + L["RA-RFt"]
    leg_l = L["LH-LK"] + L["LK-LA"] + L["LA-LFt"]
    return 1.1 * np.array([L["N-H"], arm_r, arm_l, leg_r, leg_l])


@dataclass(frozen=True)
class TrackOptions:
    """How to track: filter and detector parameters, initialisation ("truth" | "auto"), seed."""

    pf: pfm.PFConfig = pfm.PFConfig()
    # the tracker's hands are the detector's "shape" hands: on UTD-MHAD the scored hands (the detector's default,
    # surer) track no better on average, cost ~5 ms a frame (under 60 frames/s at 320x240) and sent one action
    # above 12 cm (docs/tracker.md, Detection on real Kinect v1 depth, sessions 6-7); `kinlab track --hands scored` takes them
    detect: dt.DetectConfig = dt.DetectConfig(hand_source="shape")
    init: str = "truth"
    seed: int = 0
    max_frames: int | None = None
    reach_gate: bool = False  # beyond §6.1.4 (with --ik): left-over candidates within reach of a chain root


@dataclass(frozen=True)
class TrackResult:
    """Per-frame output of :func:`track`.

    frames, stamps : (T,) device frame index and capture time (ns). points : (T, 19, 3)
    model points (metres, NaN where not tracked). states : (T, 28). status : (T,) uint8.
    endpoints : (T, 5, 3) identified detections. candidates : list of (M_t, 3).
    detect_s, filter_s : (T,) seconds spent per frame. out_of_view : (T, 14) bool, evaluation
    joints of the estimate outside the image (status 4 frames). collapsed : (T,) bool, the
    filter's collapse test (StepResult.collapsed) failed in that frame, counted or not.
    """

    frames: np.ndarray
    stamps: np.ndarray
    points: np.ndarray = field(repr=False)
    states: np.ndarray = field(repr=False)
    status: np.ndarray
    endpoints: np.ndarray = field(repr=False)
    candidates: list = field(repr=False)
    candidates_px: list = field(repr=False)
    detect_s: np.ndarray = field(repr=False)
    filter_s: np.ndarray = field(repr=False)
    cpu_s: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    out_of_view: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, len(sk.EVAL_JOINTS)), bool))
    collapsed: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, bool))

    @property
    def joints(self) -> np.ndarray:
        """(T, 14, 3) evaluation joints."""
        return self.points[:, sk.EVAL_INDEX]

    @property
    def fps(self) -> float:
        """Frames per wall-clock second of detection + filter (one thread)."""
        t = float(np.sum(self.detect_s) + np.sum(self.filter_s))
        return len(self.frames) / t if t > 0 else float("nan")

    @property
    def fps_cpu(self) -> float:
        """Frames per CPU second of detection + filter (not inflated by a shared, loaded machine)."""
        t = float(np.sum(self.cpu_s))
        return len(self.frames) / t if t > 0 else float("nan")


def track(
    inp: Inputs,
    frames: Iterable,
    opts: TrackOptions,
    on_frame: Callable[[object, dt.Detections, np.ndarray, int], None] | None = None,
) -> TrackResult:
    """Run the tracker over ``frames`` (capture ``Frame`` records: sequence, stamp_ns, image)."""
    rng = np.random.default_rng(opts.seed)
    filt = pfm.ParticleFilter(inp.dims, opts.pf, rng)
    if filt.stance is not None:
        filt.stance.up = stance.floor_up(inp.background, inp.K)
    layout = dt.initial_layout(inp.dims)
    reach = _reach(inp.dims)
    out_f, out_s, pts, sts, status, eps, cands, cpx, tdet, tpf = [], [], [], [], [], [], [], [], [], []
    tcpu: list[float] = []
    oov: list[np.ndarray] = []
    coll: list[bool] = []
    prev_det = np.full((5, 3), np.nan)
    window = None if inp.background is None else view_window(inp.background)
    whole_image = window is None and inp.segmented  # the person is all the depth there is
    nan_pts = np.full((len(sk.POINTS), 3), np.nan)
    x_first: np.ndarray | None = None  # the first estimate: a hypothesis for the re-check
    n_steps = 0
    for n, f in enumerate(frames):
        if opts.max_frames is not None and n >= opts.max_frames:
            break
        t0 = time.perf_counter()
        c0 = time.process_time()
        if window is None:
            window = (0, f.image.shape[0] - 1, 0, f.image.shape[1] - 1) if whole_image else view_window(f.image)
        roots = None
        if filt.initialised:
            Pe = sk.forward_kinematics(filt.estimate[None], inp.dims)[0]
            prev = Pe[sk.ENDPOINT_INDEX]
            if opts.reach_gate:
                roots = Pe[_ROOTS]
        else:
            prev = prev_det
        det = dt.detect(
            f.image,
            inp.K,
            inp.background,
            prev,
            layout,
            opts.detect,
            inp.dist,
            roots,
            reach if roots is not None else None,
        )
        t1 = time.perf_counter()
        st, P, x = 0, nan_pts, np.full(sk.D, np.nan)
        collapsed = at_border = False
        if det.empty:
            st = 1
        else:
            prev_det = np.where(np.isfinite(det.endpoints), det.endpoints, prev_det)
            if not filt.initialised:
                x0 = None
                if opts.init == "truth":
                    g = None if inp.gt is None else inp.gt.get(int(f.sequence))
                    x0 = None if g is None else initpose.from_truth(g, inp.dims)
                else:
                    cloud0 = cues.cloud_points(det.depth, inp.K, inp.dist, opts.pf.coverage_points)
                    obs0 = cues.Observation(
                        det.depth.astype(np.float32) * np.float32(0.001),
                        det.m1,
                        det.step,
                        det.endpoints,
                        inp.K,
                        inp.dist,
                        cloud0,
                    )
                    x0 = (
                        initpose.auto(det, inp.dims, inp.K, inp.dist, obs0)
                        if opts.pf.refine_iters > 0
                        else initpose.from_detections(det, inp.dims, inp.K, inp.dist)
                    )
                if x0 is not None:
                    filt.initialise(x0, spread=0.0 if opts.init == "truth" else 0.5)
            if not filt.initialised:
                st = 2
            else:
                cloud = (
                    cues.cloud_points(det.depth, inp.K, inp.dist, opts.pf.coverage_points)
                    if opts.pf.alpha_coverage > 0
                    else None
                )
                ep = det.endpoints
                scored = opts.detect.hand_source == "scored"
                if scored and opts.detect.hand_track_gate_m > 0:  # hands near the predicted ones (tracker/hands.py)
                    Pe = sk.forward_kinematics(filt.estimate[None], inp.dims)[0]
                    ep = hands.gate_to_track(
                        ep, Pe[sk.ENDPOINT_INDEX], opts.detect.hand_track_gate_m, opts.detect.hand_track_min_m
                    )
                obs = cues.Observation(
                    det.depth.astype(np.float32) * np.float32(0.001),
                    det.m1,
                    det.step,
                    ep,
                    inp.K,
                    inp.dist,
                    cloud,
                )
                r = filt.step(obs)
                P, x = r.joints, r.state
                collapsed = bool(r.collapsed)
                at_border = border_pixels(det.depth, window) >= BORDER_PX
                if at_border:  # a torso leaving the image is not a collapse of the filter
                    filt.collapsed_run = 0
                if opts.pf.reinit_after and filt.collapsed_run >= opts.pf.reinit_after:
                    x0 = initpose.from_detections(det, inp.dims, inp.K, inp.dist)
                    if x0 is not None:
                        filt.initialise(x0, spread=0.5)
                        st = 3
                elif opts.pf.recheck_every and not at_border:
                    hyps = filt.limb_hypotheses(obs)
                    if scored and opts.detect.hand_hyp_m > 0:  # far detected hands: arms reaching for them
                        hyps += hands.arm_hypotheses(
                            x, det.endpoints, P[sk.ENDPOINT_INDEX], inp.dims, filt.rng, opts.detect.hand_hyp_m
                        )
                    if n_steps % opts.pf.recheck_every == 0:
                        hyps.append(sk.swap_sides(x))
                        if x_first is not None:
                            h = x_first.copy()
                            h[:3] = x[:3]
                            hyps.append(h)
                        up = x.copy()  # the same limbs on an upright trunk facing the camera
                        up[3:12] = 0.0
                        hyps.append(up)
                        hyps.append(sk.rest_state(tz=float(x[2]), ty=float(x[1]), tx=float(x[0])))
                        if opts.pf.recheck_placed:  # the same at the pelvis the depth gives (tracker/placed.py)
                            hyps += placed.hypotheses(x, x_first, det.mask, det.depth, inp.dims, inp.K, inp.dist)
                    xb = filt.recheck(obs, hyps)
                    if xb is not None:
                        x = xb
                        P = sk.forward_kinematics(xb[None], inp.dims)[0]
                        st = 3
                if filt.stance is not None:
                    filt.stance.update(P, int(f.stamp_ns) * 1e-9, obs.depth, inp.K)
                n_steps += 1
                if x_first is None:
                    x_first = x.copy()
        out = np.zeros(len(sk.EVAL_JOINTS), bool)
        if st in (0, 3):
            out = outside_image(P[sk.EVAL_INDEX], inp.K, det.depth.shape, window)
            if st == 0 and (out.any() or at_border):
                st = 4
        oov.append(out)
        coll.append(collapsed)
        t2 = time.perf_counter()
        tcpu.append(time.process_time() - c0)
        out_f.append(int(f.sequence))
        out_s.append(int(f.stamp_ns))
        pts.append(P)
        sts.append(x)
        status.append(st)
        eps.append(det.endpoints)
        cands.append(det.candidates)
        cpx.append(det.candidates_px)
        tdet.append(t1 - t0)
        tpf.append(t2 - t1)
        if on_frame is not None:
            on_frame(f, det, P, st)
    return TrackResult(
        np.array(out_f, np.int64),
        np.array(out_s, np.int64),
        np.array(pts).reshape(-1, len(sk.POINTS), 3),
        np.array(sts).reshape(-1, sk.D),
        np.array(status, np.uint8),
        np.array(eps).reshape(-1, 5, 3),
        cands,
        cpx,
        np.array(tdet),
        np.array(tpf),
        np.array(tcpu),
        np.array(oov, bool).reshape(-1, len(sk.EVAL_JOINTS)),
        np.array(coll, bool),
    )


def gt_array(inp: Inputs, frames: np.ndarray) -> np.ndarray:
    """(T, 14, 3) ground truth at ``frames``; NaN where postproc has none."""
    out = np.full((len(frames), 14, 3), np.nan)
    if inp.gt:
        for i, k in enumerate(frames):
            g = inp.gt.get(int(k))
            if g is not None:
                out[i] = g
    return out
