"""Track one session: frames → detection → partitioned particle filter → estimates (per frame).

Frame status (:data:`STATUS`): 0 tracked; 1 no body in the foreground (the person left the
image, or nothing is in front of the background — the tracker keeps its state and goes on;
no estimate for that frame); 2 not initialised yet (auto-init waits for a frame where the head
and three more endpoints are identified); 3 re-initialised from the detections after the
likelihood collapsed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from tracker import cues, initpose
from tracker import detect as dt
from tracker import pf as pfm
from tracker import skeleton as sk
from tracker.inputs import Inputs

STATUS = {0: "tracked", 1: "no body", 2: "not initialised", 3: "re-initialised"}
_ROOTS = np.array([sk.PT[p] for p in ("N", "RS", "LS", "RH", "LH")])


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
    detect: dt.DetectConfig = dt.DetectConfig()
    init: str = "truth"
    seed: int = 0
    max_frames: int | None = None
    reach_gate: bool = True  # beyond §6.1.4: left-over candidates within reach of a chain root


@dataclass(frozen=True)
class TrackResult:
    """Per-frame output of :func:`track`.

    frames, stamps : (T,) device frame index and capture time (ns). points : (T, 19, 3)
    model points (metres, NaN where not tracked). states : (T, 28). status : (T,) uint8.
    endpoints : (T, 5, 3) identified detections. candidates : list of (M_t, 3).
    detect_s, filter_s : (T,) seconds spent per frame.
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


def track(inp: Inputs, frames: Iterable, opts: TrackOptions,
          on_frame: Callable[[object, dt.Detections, np.ndarray, int], None] | None = None) -> TrackResult:
    """Run the tracker over ``frames`` (capture ``Frame`` records: sequence, stamp_ns, image)."""
    rng = np.random.default_rng(opts.seed)
    filt = pfm.ParticleFilter(inp.dims, opts.pf, rng)
    layout = dt.initial_layout(inp.dims)
    reach = _reach(inp.dims)
    out_f, out_s, pts, sts, status, eps, cands, cpx, tdet, tpf = [], [], [], [], [], [], [], [], [], []
    tcpu: list[float] = []
    prev_det = np.full((5, 3), np.nan)
    nan_pts = np.full((len(sk.POINTS), 3), np.nan)
    for n, f in enumerate(frames):
        if opts.max_frames is not None and n >= opts.max_frames:
            break
        t0 = time.perf_counter()
        c0 = time.process_time()
        roots = None
        if filt.initialised:
            Pe = sk.forward_kinematics(filt.estimate[None], inp.dims)[0]
            prev = Pe[sk.ENDPOINT_INDEX]
            if opts.reach_gate:
                roots = Pe[_ROOTS]
        else:
            prev = prev_det
        det = dt.detect(f.image, inp.K, inp.background, prev, layout, opts.detect, inp.dist, roots,
                        reach if roots is not None else None)
        t1 = time.perf_counter()
        st, P, x = 0, nan_pts, np.full(sk.D, np.nan)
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
                    x0 = initpose.from_detections(det, inp.dims, inp.K, inp.dist)
                if x0 is not None:
                    filt.initialise(x0, spread=0.0 if opts.init == "truth" else 0.5)
            if not filt.initialised:
                st = 2
            else:
                obs = cues.Observation(det.depth.astype(np.float32) * np.float32(0.001), det.m1, det.step,
                                       det.endpoints, inp.K, inp.dist)
                r = filt.step(obs)
                P, x = r.joints, r.state
                if opts.pf.reinit_after and filt.collapsed_run >= opts.pf.reinit_after:
                    x0 = initpose.from_detections(det, inp.dims, inp.K, inp.dist)
                    if x0 is not None:
                        filt.initialise(x0, spread=0.5)
                        st = 3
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
    return TrackResult(np.array(out_f, np.int64), np.array(out_s, np.int64),
                       np.array(pts).reshape(-1, len(sk.POINTS), 3), np.array(sts).reshape(-1, sk.D),
                       np.array(status, np.uint8), np.array(eps).reshape(-1, 5, 3), cands, cpx,
                       np.array(tdet), np.array(tpf), np.array(tcpu))


def gt_array(inp: Inputs, frames: np.ndarray) -> np.ndarray:
    """(T, 14, 3) ground truth at ``frames``; NaN where postproc has none."""
    out = np.full((len(frames), 14, 3), np.nan)
    if inp.gt:
        for i, k in enumerate(frames):
            g = inp.gt.get(int(k))
            if g is not None:
                out[i] = g
    return out
