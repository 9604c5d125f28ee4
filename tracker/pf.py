"""Partitioned particle filter (thesis §3.3.4 Figure 3.4, §4.3.3, §6.3, Table 6.1).

One time step (:meth:`ParticleFilter.step`): for each of the 9 partitions in order
(:data:`PARTITIONS`), resample to the partition's particle count from the previous weights
(systematic), apply the partition's dynamics (zero-order Gaussian, or first-order with the
estimate's velocity), optionally replace a share of the particles by IK proposals, weight the
particles with the partition's cues; after the last partition every particle is weighted
once more with all cues on the whole body (final weighting); the estimate is the weighted
mean. The particle set carried to the next frame is the final resample.

Cues per partition (§6.3): the explicit distance cue uses the head for the torso, the hand
for a forearm, the foot for a calf, none for upper arms and thighs, all detected endpoints
for the final weighting; the depth and implicit cues use the bones of the partition (all
bones in the final weighting).

Beyond the thesis (all on by default, measured on real depth in docs/tracker.md):

* the coverage cue (:func:`cues.coverage_cue`, ``alpha_coverage``): the thesis' cues look from
  the model to the data only, so a limb lying over the torso scores as well as one where the
  arm really is; the coverage cue asks the model to explain the observed body points (their
  distance to the nearest bone capsule), in each partition for the bones it moves;
* the local refinement (:mod:`tracker.refine`, ``refine_iters``): after the weighted-mean
  estimate, a few Levenberg–Marquardt steps of an articulated ICP against the depth move the
  estimate and shift the particle set with it;
* hidden samples (``depth_behind``): in the depth cue and the refinement a bone sample deeper
  than the observed surface is hidden by another part and costs at most 5 cm, not the whole
  difference (the far side of a subject in profile; :func:`cues.depth_cue`).

:meth:`PFConfig.thesis` switches all three off.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tracker import cues, ik, kernels
from tracker import resample as rs
from tracker import skeleton as sk
from tracker.errors import TrackerError
from tracker.stance import Stance

_B = {n: i for i, n in enumerate(sk.BONE_NAMES)}
_E = {n: i for i, n in enumerate(sk.ENDPOINTS)}
#: bone-sample inputs of kernels.weigh: parent, child, t, suppression, slot, slot count, low
_Samples = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]
#: coverage inputs of kernels.weigh: parent, child, radius of the moved capsules, then of the others
_Coverage = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
_TORSO_BONES = ("P-RH", "P-LH", "P-N", "N-RS", "N-LS")


@dataclass(frozen=True)
class Partition:
    """One partition of Table 6.1: its DOFs, the bones its cues look at, its endpoints."""

    name: str
    dofs: tuple[int, ...]
    bones: tuple[int, ...]
    endpoints: tuple[int, ...]
    limb: str | None = None  # IK limb whose root angles (and bend) this partition holds


def _p(name, dofs, bones, eps=(), limb=None):
    return Partition(name, tuple(sk.DOF[d] for d in dofs), tuple(_B[b] for b in bones), tuple(_E[e] for e in eps), limb)


#: Table 6.1: 25 DOF in 9 partitions.
PARTITIONS = (
    _p(
        "torso",
        ("tx", "ty", "tz", "root_rx", "root_ry", "root_rz", "back_z", "head_x", "head_z"),
        ("P-RH", "P-LH", "P-N", "N-H", "N-RS", "N-LS"),
        ("H",),
    ),
    _p("r_upper_arm", ("rsho_x", "rsho_y", "rsho_z"), ("RS-RE",), (), "rarm"),
    _p("l_upper_arm", ("lsho_x", "lsho_y", "lsho_z"), ("LS-LE",), (), "larm"),
    _p("r_forearm", ("relb_x",), ("RE-RW", "RW-RHd"), ("RHd",)),
    _p("l_forearm", ("lelb_x",), ("LE-LW", "LW-LHd"), ("LHd",)),
    _p("r_thigh", ("rhip_x", "rhip_y", "rhip_z"), ("RH-RK",), (), "rleg"),
    _p("l_thigh", ("lhip_x", "lhip_y", "lhip_z"), ("LH-LK",), (), "lleg"),
    _p("r_calf", ("rknee_x",), ("RK-RA", "RA-RFt"), ("RFt",)),
    _p("l_calf", ("lknee_x",), ("LK-LA", "LA-LFt"), ("LFt",)),
)


def _moved_bones(part: Partition) -> np.ndarray:
    """Bones a partition's coverage cue tests: its own and every bone below them — for the torso
    only the torso's own bones and the head: the limbs it carries still hold the last frame's
    pose, and an arm that has moved since would otherwise pull the torso toward the arm's new
    place (the arm's own partitions come later in the frame)."""
    if part.name == "torso":
        names = list(_TORSO_BONES) + ["N-H"]
        return np.array(sorted(sk.BONE_NAMES.index(n) for n in names), np.int64)
    own = {sk.BONE_NAMES[b] for b in part.bones}
    moved = set()
    for name, *_ in sk.BONES:
        if name in own:
            moved.add(name)
    grew = True
    while grew:
        grew = False
        for name, parent, _child, *_ in sk.BONES:
            if name not in moved and any(sk.BONES[sk.BONE_NAMES.index(m)][2] == parent for m in moved):
                moved.add(name)
                grew = True
    return np.array(sorted(sk.BONE_NAMES.index(m) for m in moved), np.int64)


_ELBOW_ALT = {_E["RHd"]: sk.PT["RE"], _E["LHd"]: sk.PT["LE"]}
_MOVED = tuple(_moved_bones(p) for p in PARTITIONS)
_OTHER = {m.tobytes(): np.setdiff1d(np.arange(sk.NB), m) for m in _MOVED}
_FIRST_LEG = next(i for i, p in enumerate(PARTITIONS) if p.name == "r_thigh")  # leg partitions: the stance prior
_LIMB_END = {"rarm": _E["RHd"], "larm": _E["LHd"], "rleg": _E["RFt"], "lleg": _E["LFt"]}


#: share of an upper-arm/thigh partition's particles replaced by IK proposals when IK is on
#: (``kinlab track --ik``); off by default: over 22 motions x 5 subjects it wins on M14 (jump,
#: -2 cm) but loses on M5 (S1-S2, where it was tuned) and M7/M8/M16 (S3-S5), docs/tracker.md
IK_SHARE = 0.15


def default_sigma() -> np.ndarray:
    """Zero-order dynamics: standard deviation per DOF (28,) — metres, radians per frame."""
    s = np.zeros(sk.D)
    s[0:3] = 0.02
    s[3:6] = 0.04
    s[6:9] = 0.05
    s[9:12] = 0.08
    s[[12, 13, 14, 16, 17, 18]] = 0.12
    s[[15, 19]] = 0.15
    s[[20, 21, 22, 24, 25, 26]] = 0.08
    s[[23, 27]] = 0.12
    return s


@dataclass(frozen=True)
class PFConfig:
    """Parameters of the partitioned particle filter.

    particles : (9,) particle count per partition (:data:`PARTITIONS` order).
    sigma : (28,) dynamics standard deviation per DOF; DOFs outside every partition stay fixed.
    A : survival constant of ``w = A^(−d)`` (Eq. 4.15; the thesis uses 100).
    alpha_* : cue exponents of Eq. 4.18, in [0, 1].
    velocity : first-order dynamics: a share ``velocity_share`` of the particles moves by the
        estimate's last velocity (damped by ``velocity_damp``) before the noise, the rest stays
        zero-order — a mixture that follows fast motions without shaking slow ones.
    root_velocity : first-order dynamics on the root translation alone (beyond the thesis' zero-order
        dynamics, §4.3.3; 0 disables): every torso particle moves by this share of the estimate's
        last root translation before the noise — a subject crossing the view at walking speed
        (~3 cm a frame) otherwise leaves the pelvis behind by more than the noise covers.
    ik_swivel_sigma, ik_swivel_uniform : the IK swivel: Gaussian around the current elbow/knee,
        for a share ``ik_swivel_uniform`` of the proposals uniform around the circle instead.
    ik_share : share of each limb partition's particles drawn around the limb IK solution for
        a detected hand/foot (0, the default, disables; :data:`IK_SHARE` with ``--ik``; §7.2) — only while the detection lies more than
        ``ik_min_gap`` metres from the last estimate's hand/foot (the limb is lagging or lost),
        and not while it lies within ``ik_elbow_gate`` metres of the last estimate's elbow/knee
        of that limb (0 disables the gate): a hand detected there is the elbow, which the
        detector takes for a hand when it sticks out sideways (hands on hips, M7/M9/M17; the
        thesis' failure case §6.5.2) — a hand centre lies a forearm (~30 cm) from its elbow.
    elbow_alt : beyond the thesis (opt-in: it loses on M5 and M16, see docs/tracker.md), a
        hand detection may be explained by the elbow as well as
        by the hand, for particles whose hand lies where m1 < ``elbow_alt_m1`` (the detector
        could not have seen it as an endpoint there; :func:`cues.explicit_cue` ``alt``).
    alpha_coverage, coverage_cap, coverage_points : the coverage cue's exponent (0 disables),
        truncation (m) and about how many foreground points it tests (module docstring);
        ``coverage_final``: also in the final full-body weighting (off: the refinement that
        follows does the same work; on UTD-MHAD no loss in accuracy, docs/tracker.md).
    refine_iters : Levenberg–Marquardt iterations of the local refinement (0 disables).
    recheck_every, recheck_iters : every this many frames (0: never) other hypotheses (limbs
        swapped, the first frame's pose at the current place, the limbs on an upright trunk, the
        default standing pose) are
        refined with this many iterations and replace the estimate when they fit the depth
        clearly better (:meth:`ParticleFilter.recheck`). ``recheck_placed``: also those poses
        with their root where the depth puts an upright body's pelvis (:mod:`tracker.placed`:
        an estimate left below a person who rose from a chair).
    depth_behind : beyond the thesis, the most a bone sample hidden behind the observed surface
        costs in the depth cue and pulls in the refinement (m; inf: the thesis' symmetric depth
        difference, capped at ``depth_cap``; :func:`tracker.cues.depth_cue`). The default, 5 cm
        (about a limb's radius; set once, not tuned), lets the far arm and shoulder of a subject
        in profile lie behind the near side: with the symmetric difference they are pulled onto
        it and the trunk turns toward the camera (docs/tracker.md, CMU 35_01).
    stance, stance_refine : the stance-foot prior (:mod:`tracker.stance`): its exponent in the leg
        partitions' weighting (0 disables) and its residual weight in the local refinement.
    reinit_after : re-initialise after this many consecutive collapsed frames (0: never);
        a frame has collapsed when fewer than ``collapse_on_body`` of the estimate's torso
        samples fall on the body foreground.
    """

    particles: tuple[int, ...] = (400, 150, 150, 60, 60, 150, 150, 60, 60)
    sigma: tuple[float, ...] = tuple(default_sigma())
    A: float = 100.0
    alpha_explicit: float = 1.0
    alpha_depth: float = 1.0
    alpha_implicit: float = 0.5
    depth_cap: float = 0.3
    depth_behind: float = 0.05
    sample_step: float = 0.06
    velocity: bool = False
    velocity_damp: float = 0.5
    velocity_share: float = 0.25
    root_velocity: float = 0.0
    ik_share: float = 0.0
    ik_swivel_sigma: float = 0.3
    ik_swivel_uniform: float = 0.5
    ik_sigma: float = 0.05
    ik_min_gap: float = 0.15
    ik_elbow_gate: float = 0.15
    elbow_alt: bool = False
    elbow_alt_m1: float = 0.85
    reinit_after: int = 5
    collapse_on_body: float = 0.5
    alpha_coverage: float = 1.0
    coverage_cap: float = 0.15
    coverage_points: int = 160
    coverage_final: bool = False
    refine_iters: int = 3
    refine_torso_prior: float = 0.05
    recheck_every: int = 5
    recheck_iters: int = 2
    recheck_placed: bool = True
    stance: float = 0.0
    stance_refine: float = 1.0

    def __post_init__(self) -> None:
        if len(self.particles) != len(PARTITIONS) or min(self.particles) < 1:
            raise TrackerError(
                f"--particles needs {len(PARTITIONS)} positive counts "
                f"({', '.join(p.name for p in PARTITIONS)}), got {self.particles}"
            )
        if len(self.sigma) != sk.D:
            raise TrackerError(f"sigma needs {sk.D} values")
        if not (0.0 <= self.ik_share <= 1.0):
            raise TrackerError(f"ik_share must be within [0, 1], got {self.ik_share}")
        if self.A <= 1.0:
            raise TrackerError(f"A must be > 1, got {self.A}")
        if not self.depth_behind > 0:
            raise TrackerError(f"depth_behind must be > 0 metres (inf: the thesis' depth cue), got {self.depth_behind}")

    def thesis(self) -> PFConfig:
        """The thesis configuration: zero-order dynamics, the thesis' cues only (no coverage cue, no
        refinement), no IK proposals, no re-initialisation."""
        return replace(
            self,
            velocity=False,
            ik_share=0.0,
            reinit_after=0,
            elbow_alt=False,
            alpha_coverage=0.0,
            refine_iters=0,
            recheck_every=0,
            stance=0.0,
            depth_behind=float("inf"),
            root_velocity=0.0,
        )


@dataclass(frozen=True)
class StepResult:
    """Output of one filter step.

    state : (28,) estimate (weighted mean). joints : (19, 3) its model points, metres.
    ess : effective sample size of the final weights. on_body : share of the estimate's
    torso samples on the body foreground. collapsed : on_body below the threshold.
    """

    state: np.ndarray
    joints: np.ndarray
    ess: float
    on_body: float
    collapsed: bool


@dataclass
class ParticleFilter:
    """The tracker's filter state; ``rng`` injected."""

    dims: sk.BodyDims
    cfg: PFConfig
    rng: np.random.Generator
    X: np.ndarray = field(init=False, repr=False)
    estimate: np.ndarray = field(init=False, repr=False)
    velocity: np.ndarray = field(init=False, repr=False)
    collapsed_run: int = 0
    stance: Stance | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.stance = Stance() if self.cfg.stance > 0 else None
        self._sig = np.asarray(self.cfg.sigma, float)
        step = self.cfg.sample_step
        self._samples = [sk.bone_samples(self.dims, p.bones, step) for p in PARTITIONS]
        self._all = sk.bone_samples(self.dims, tuple(range(sk.NB)), step)
        torso = tuple(_B[b] for b in _TORSO_BONES)
        self._low = [np.isin(s.bone, torso) for s in self._samples]
        self._all_low = np.isin(self._all.bone, torso)
        self._torso_s = sk.bone_samples(self.dims, torso, step)
        self._sup = np.asarray(self.dims.suppression)
        # constant inputs of the compiled weighting (kernels.weigh), per partition and for the
        # final full-body weighting
        self._fk = (
            np.asarray(self.dims.lengths, float),
            sk._NB_GATHER,
            sk._NB_PARENT,
            sk._NB_CHILD,
            sk._NB_KEY,
            sk._NB_U,
            len(sk.POINTS),
        )
        self._idx = [np.array(p.dofs, np.int64) for p in PARTITIONS]
        self._lim = [(sk.LIMITS[i, 0].copy(), sk.LIMITS[i, 1].copy(), self._sig[i].copy()) for i in self._idx]
        self._pre = [self._prepare(s, lo, m) for s, lo, m in zip(self._samples, self._low, _MOVED)]
        self._pre_all = self._prepare(self._all, self._all_low, np.arange(sk.NB) if self.cfg.coverage_final else None)
        self.X = np.zeros((0, sk.D))
        self.estimate = np.full(sk.D, np.nan)
        self.velocity = np.zeros(sk.D)

    @property
    def initialised(self) -> bool:
        return self.X.shape[0] > 0

    def initialise(self, x0: np.ndarray, spread: float = 0.0) -> None:
        """Start from state x0 (28,); ``spread`` scales a Gaussian around it by ``sigma``."""
        N = self.cfg.particles[0]
        X = np.repeat(np.asarray(x0, float)[None], N, axis=0)
        if spread > 0:
            X += self.rng.normal(0.0, 1.0, X.shape) * self._sig * spread
            X = sk.reflect(X)
        self.X = X
        self.estimate = np.asarray(x0, float).copy()
        self.velocity = np.zeros(sk.D)
        self.collapsed_run = 0
        if self.stance is not None:  # anchors the new state's feet have left go
            self.stance.keep_near(sk.forward_kinematics(self.estimate[None], self.dims)[0])

    def _prepare(
        self, samples: sk.BoneSamples, low: np.ndarray, moved: np.ndarray | None
    ) -> tuple[_Samples, _Coverage | None]:
        """Constant arrays of one weighting for :func:`tracker.kernels.weigh`: bone samples and the
        coverage cue's moved / other capsules (``moved`` None: no coverage term)."""
        _, slot = np.unique(samples.bone, return_inverse=True)
        smp: _Samples = (
            sk._PARENT_IDX[samples.bone].astype(np.int64),
            sk._CHILD_IDX[samples.bone].astype(np.int64),
            np.asarray(samples.t, float),
            np.ascontiguousarray(samples.suppression, float),
            slot.astype(np.int64),
            int(slot.max()) + 1,
            np.ascontiguousarray(low, bool),
        )
        if moved is None:
            return smp, None
        other = _OTHER[moved.tobytes()] if moved.size < sk.NB else np.zeros(0, np.int64)
        c = np.ascontiguousarray
        cov: _Coverage = (
            c(cues._PAR[moved]),
            c(cues._CHI[moved]),
            c(cues._RADIUS[moved]),
            c(cues._PAR[other]),
            c(cues._CHI[other]),
            c(cues._RADIUS[other]),
        )
        return smp, cov

    def _weigh(
        self, X: np.ndarray, pre: tuple[_Samples, _Coverage | None], endpoints: tuple[int, ...], obs: cues.Observation
    ) -> np.ndarray:
        """Log-weights (N,) of particles X (N, 28) with the cues of one partition (``pre`` from
        :meth:`_prepare`), compiled (:func:`tracker.kernels.weigh`); the same as :meth:`_weigh_np`."""
        cfg = self.cfg
        if cfg.elbow_alt:
            return self._weigh_np_pre(X, pre, endpoints, obs)
        smp, cov = pre
        fr = self._frame
        cloud = fr["cloud"] if cov is not None and cfg.alpha_coverage > 0 else fr["empty"]
        cov_in: _Coverage = cov if cov is not None else fr["nocov"]
        rows = [k for k in endpoints if fr["found"][k]]
        ep_pt = sk.ENDPOINT_INDEX[rows].astype(np.int64)
        return kernels.weigh(
            X,
            *self._fk,
            *smp,
            fr["K"],
            fr["dist"],
            obs.depth,
            obs.m1,
            int(obs.step),
            float(cfg.depth_cap),
            float(cfg.depth_behind),
            float(cfg.alpha_depth),
            float(cfg.alpha_implicit),
            cloud,
            float(cfg.alpha_coverage),
            *cov_in,
            sk.LIMITS[:, 0],
            sk.LIMITS[:, 1],
            float(cfg.coverage_cap),
            ep_pt,
            np.ascontiguousarray(self._sup[ep_pt], float),
            np.ascontiguousarray(obs.endpoints[rows], float).reshape(-1, 3),
            float(cfg.alpha_explicit),
            -float(np.log(cfg.A)),
        )

    def _weigh_np_pre(self, X, pre, endpoints, obs) -> np.ndarray:
        if pre is self._pre_all:
            return self._weigh_np(X, self._all, self._all_low, endpoints, obs, coverage=self.cfg.coverage_final)
        k = next(i for i, p in enumerate(self._pre) if p is pre)
        return self._weigh_np(X, self._samples[k], self._low[k], endpoints, obs, _MOVED[k])

    def _begin_frame(self, obs: cues.Observation) -> None:
        """Per-frame inputs of the compiled weighting (contiguous copies made once a frame)."""
        z = np.zeros(0, np.int64)
        self._frame: dict[str, Any] = {
            "K": np.ascontiguousarray(obs.K, float),
            "dist": np.zeros(5) if obs.dist is None else np.ascontiguousarray(np.asarray(obs.dist, float)[:5]),
            "cloud": np.zeros((0, 3)) if obs.cloud is None else np.ascontiguousarray(obs.cloud, float).reshape(-1, 3),
            "empty": np.zeros((0, 3)),
            "nocov": (z, z, np.zeros(0), z, z, np.zeros(0)),
            "found": np.all(np.isfinite(obs.endpoints), axis=1),
        }

    def _weigh_np(
        self, X, samples, low, endpoints, obs, moved: np.ndarray | None = None, coverage: bool = True
    ) -> np.ndarray:
        """NumPy reference of :meth:`_weigh` (and the path with ``elbow_alt``)."""
        P = sk.forward_kinematics(X, self.dims)
        pts = sk.sample_points(P, samples)
        terms = []
        if coverage and self.cfg.alpha_coverage > 0 and obs.cloud is not None and obs.cloud.shape[0]:
            bones = np.arange(sk.NB) if moved is None else moved
            cover_obs, base = obs, None
            if moved is not None and moved.size < sk.NB:
                # the other bones from the particles' mean pose; points they already explain
                # (distance 0) add the same to every particle and are left out
                x_mean = sk.reflect(np.mean(X, axis=0)[None])
                Pm = sk.forward_kinematics(x_mean, self.dims)[0]
                base = cues.bone_distance(Pm, _OTHER[moved.tobytes()], obs.cloud)
                keep = base > 0
                cover_obs = replace(obs, cloud=obs.cloud[keep])
                base = base[keep]
            dc = cues.coverage_cue(P, bones, cover_obs, base, self.cfg.coverage_cap)
            terms.append((self.cfg.alpha_coverage, cues.rescale(dc)))
        dd, di = cues.bone_cues(
            pts,
            samples,
            low,
            obs,
            self.cfg.depth_cap,
            self.cfg.alpha_depth > 0,
            self.cfg.alpha_implicit > 0,
            self.cfg.depth_behind,
        )
        if self.cfg.alpha_depth > 0:
            terms.append((self.cfg.alpha_depth, cues.rescale(dd)))
        if self.cfg.alpha_implicit > 0:
            terms.append((self.cfg.alpha_implicit, cues.rescale(di)))
        if self.cfg.alpha_explicit > 0 and endpoints:
            d = cues.explicit_cue(
                P, endpoints, obs, self._sup, _ELBOW_ALT if self.cfg.elbow_alt else None, self.cfg.elbow_alt_m1
            )
            if d is not None:
                terms.append((self.cfg.alpha_explicit, cues.rescale(d)))
        return cues.log_weight(terms, self.cfg.A) if terms else np.zeros(len(X))

    def step(self, obs: cues.Observation) -> StepResult:
        """Advance one frame with observation ``obs``; see the module docstring."""
        if not self.initialised:
            raise TrackerError("particle filter used before initialisation")
        cfg, rng = self.cfg, self.rng
        X = self.X
        W = np.full(len(X), 1.0 / len(X))
        drift = self.velocity * cfg.velocity_damp if cfg.velocity else None
        self._begin_frame(obs)
        for k, part in enumerate(PARTITIONS):
            idx = self._idx[k]
            # systematic resampling (rs.systematic), then the dynamics, compiled
            X = X[kernels.systematic(W, cfg.particles[k], rng.random())]
            if drift is not None:
                movers = rng.random(len(X)) < cfg.velocity_share
                X[np.ix_(movers, idx)] += drift[idx]
            if k == 0 and cfg.root_velocity > 0:
                X[:, 0:3] += cfg.root_velocity * self.velocity[0:3]
            lo, hi, sig = self._lim[k]
            kernels.diffuse(X, rng.normal(0.0, 1.0, (len(X), idx.size)), idx, sig, lo, hi)
            if part.limb is not None and cfg.ik_share > 0:
                X = np.ascontiguousarray(self._ik_proposals(X, part, obs))
            lw = self._weigh(X, self._pre[k], part.endpoints, obs)
            if self.stance is not None and k >= _FIRST_LEG:
                lw = lw + self.stance.log_weight(X, self.dims, cfg.stance, cfg.A)
            W = rs.normalise_log(lw)
        W = rs.normalise_log(self._weigh(X, self._pre_all, tuple(range(5)), obs))
        est = W @ X
        est = sk.reflect(est[None])[0]
        self.X = X[kernels.systematic(W, cfg.particles[0], rng.random())]
        if cfg.refine_iters > 0:
            from tracker.refine import refine

            ref = refine(
                est,
                self.dims,
                obs,
                self._all,
                cfg.refine_iters,
                w_torso=cfg.refine_torso_prior,
                dt_px=self._silhouette(obs),
                extra=self._stance_residuals(),
                behind=cfg.depth_behind,
            )
            self.X = sk.reflect(self.X + (ref - est)[None])
            est = ref
        self.velocity = est - self.estimate if np.all(np.isfinite(self.estimate)) else np.zeros(sk.D)
        self.estimate = est
        P = sk.forward_kinematics(est[None], self.dims)
        on = self._on_body(P, obs)
        collapsed = on < cfg.collapse_on_body
        self.collapsed_run = self.collapsed_run + 1 if collapsed else 0
        return StepResult(est, P[0], rs.ess(W), on, collapsed)

    def _stance_residuals(self):
        """The stance prior's residuals for the refinement (:meth:`tracker.stance.Stance.residuals`), or None."""
        st, w = self.stance, self.cfg.stance_refine
        if st is None or not st.active or w <= 0:
            return None
        return lambda X: st.residuals(X, self.dims, w)

    def recheck(self, obs: cues.Observation, hypotheses: list[np.ndarray], margin: float = 0.15) -> np.ndarray | None:
        """Re-initialisation without detections (beyond the thesis): refine each hypothesis
        state (28,) against the frame (:func:`tracker.refine.refine_cost`) and compare with the
        estimate's own fit; when one explains the depth better by more than ``margin`` (share of
        the estimate's cost), the filter restarts there and that state is returned, else None.
        Catches what the collapse test cannot: an estimate that lies on the body but in the
        wrong pose (arms swapped after a turn, a torso left twisted)."""
        from tracker.refine import fit_cost, refine_cost

        if not self.initialised or obs.cloud is None or obs.cloud.shape[0] < 10 or not hypotheses:
            return None
        dt_px = self._silhouette(obs)
        extra = self._stance_residuals()  # a hypothesis that moves a standing foot pays for it

        def prior(x: np.ndarray) -> float:
            return 0.0 if extra is None else float(np.sum(extra(x[None]) ** 2))

        behind = self.cfg.depth_behind
        c0 = fit_cost(self.estimate, self.dims, obs, self._all, dt_px=dt_px, behind=behind) + prior(self.estimate)
        best, cbest = None, c0 * (1.0 - margin)
        for h in hypotheses:
            x, c = refine_cost(
                sk.reflect(np.asarray(h, float)[None])[0],
                self.dims,
                obs,
                self._all,
                iters=self.cfg.recheck_iters,
                dt_px=dt_px,
                extra=extra,
                behind=behind,
            )
            c += prior(x)
            if c < cbest:
                best, cbest = x, c
        if best is not None:
            self.initialise(best, spread=0.3)
        return best

    def limb_hypotheses(
        self, obs: cues.Observation, unexplained_m: float = 0.08, min_points: int = 5
    ) -> list[np.ndarray]:
        """States (28,) for :meth:`recheck` that send an arm to body points the estimate leaves
        unexplained (farther than ``unexplained_m`` from every bone capsule): for each arm, the
        unexplained point farthest from its shoulder within the arm's reach becomes the hand,
        the arm's IK (:func:`tracker.ik.limb_ik`) reaches for it. The data-driven counterpart of
        the thesis' IK proposals from detected hands (§7.2): it needs no detection, so it also
        follows an arm the detector does not see as an endpoint. [] when nothing is left over."""
        if obs.cloud is None or not self.initialised:
            return []
        Pe = sk.forward_kinematics(self.estimate[None], self.dims)[0]
        d = cues.bone_distance(Pe, np.arange(sk.NB), obs.cloud)
        U = obs.cloud[d > unexplained_m]
        if len(U) < min_points:
            return []
        out = []
        L = self.dims.length
        for limb, (sh, hand_bone) in (("rarm", ("RS", "RW-RHd")), ("larm", ("LS", "LW-LHd"))):
            S = Pe[sk.PT[sh]]
            up, fore = ik.LIMBS[limb][0] + "-" + ik.LIMBS[limb][1], ik.LIMBS[limb][1] + "-" + ik.LIMBS[limb][2]
            reach = L[up] + L[fore] + L[hand_bone]
            r = np.linalg.norm(U - S, axis=1)
            near = r <= 1.05 * reach
            if near.sum() < 3:
                continue
            far = U[near][np.argmax(r[near])]
            g = far - S
            n = np.linalg.norm(g)
            wrist = S + g * max(n - L[hand_bone], 0.05) / max(n, 1e-9)
            out.append(ik.limb_ik(self.estimate[None], limb, wrist, self.dims, self.rng, n_swivel=4)[0])
        return out

    def _silhouette(self, obs: cues.Observation) -> np.ndarray:
        """The silhouette distance transform of ``obs.depth`` (:func:`tracker.refine._silhouette_distance`),
        computed once per observation (the refinement and the re-check of a frame share it)."""
        from tracker.refine import _silhouette_distance

        c = getattr(self, "_dt_cache", None)
        if c is None or c[0] is not obs.depth:
            c = (obs.depth, _silhouette_distance(obs.depth))
            self._dt_cache = c
        return c[1]

    def _on_body(self, P: np.ndarray, obs: cues.Observation) -> float:
        pts = sk.sample_points(P, self._torso_s)
        u, v, inside = cues._pixels(pts, obs)
        return float(np.mean(inside & (obs.depth[v, u] > 0)))

    def _ik_proposals(self, X: np.ndarray, part: Partition, obs: cues.Observation) -> np.ndarray:
        """Replace a share of the particles by the limb IK solution for a detected end (§7.2)."""
        limb = part.limb
        if limb is None:
            raise TrackerError(f"partition {part.name}: IK proposals need a limb partition")
        e = _LIMB_END[limb]
        det = obs.endpoints[e]
        if not np.all(np.isfinite(det)):
            return X
        if np.all(np.isfinite(self.estimate)):
            Pe = sk.forward_kinematics(self.estimate[None], self.dims)[0]
            j = sk.ENDPOINT_INDEX[e]
            pred = Pe[j] - np.array([0.0, 0.0, self._sup[j]])
            if self.cfg.ik_min_gap > 0 and np.linalg.norm(pred - det) <= self.cfg.ik_min_gap:
                return X
            m = sk.PT[ik.LIMBS[limb][1]]
            mid = Pe[m] - np.array([0.0, 0.0, self._sup[m]])
            if self.cfg.ik_elbow_gate > 0 and np.linalg.norm(mid - det) <= self.cfg.ik_elbow_gate:
                return X
        n = int(round(self.cfg.ik_share * len(X)))
        if n == 0:
            return X
        pick = self.rng.choice(len(X), size=n, replace=False)
        target = ik.end_target(limb, det, X[pick], self.dims)
        Y = ik.limb_ik(
            X[pick],
            limb,
            target,
            self.dims,
            self.rng,
            self.cfg.ik_swivel_sigma,
            uniform_share=self.cfg.ik_swivel_uniform,
        )
        a = ik.LIMBS[limb]
        idx = np.r_[a[3] : a[3] + 3, a[4]]
        Y[:, idx] += self.rng.normal(0.0, self.cfg.ik_sigma, (n, idx.size))
        Y[:, idx] = sk.reflect(Y[:, idx], sk.LIMITS, idx)
        X = X.copy()
        X[pick] = Y
        return X
