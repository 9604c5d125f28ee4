"""Fit the hand-candidate scorer of tracker/hands.py on real Kinect v1 depth (UTD-MHAD + its SDK skeleton)
and the virtual lab.

For every frame of the given subjects' sequences the detector's own steps run (foreground, grid,
m1 map, geodesic parts for the body's centre, head and feet) and :func:`tracker.hands.frame_candidates`
gives the forest's hand clusters and their features. A candidate is a hand when it lies within
20 cm of an in-view SDK hand joint (the candidate moved back by the tracker's default hand depth
suppression, as bench/track_detect_real.py scores). Virtual-lab frames join them (``--sim``: the
body-part forest's renders of scripts/train_parts_forest.py, random times of the 22 motions, poses
varied, labelled by the rendered hands), so that one scorer serves real people and the virtual
subjects: fitted on real depth alone it took a virtual subject's hip for a hand. The scorer is a small gradient-boosted tree
ensemble (scikit-learn, training only; depth 2, 150 trees, ≥ 40 candidates a leaf, seeded; the
tracker evaluates the stored arrays itself). Its selection threshold is chosen out-of-fold on the
real frames: the actions (and motions) are split into ``--folds`` folds (number mod folds), each
fold scored by a model fitted on the others, and the threshold is the smallest score (grid of
0.025) at which the real out-of-fold hands (two best a frame, :func:`tracker.hands.select`) reach
``--target-precision``. The model written is then fitted on all the given frames.

Cross-subject figures (docs/tracker.md) fit on one subject and score the other:

    .venv/bin/python scripts/train_hand_scorer.py --subjects 1 --out /tmp/hs_s1.npz
    .venv/bin/python bench/track_detect_real.py --subjects 2 --set hand_source=scored --set hand_model=/tmp/hs_s1.npz

    .venv/bin/python scripts/train_hand_scorer.py [--data ../shared/data/utd_mhad] [--subjects 1,2]
        [--actions 1-27] [--sim S1,S2,S3,S4,S5] [--sim-frames 12] [--seed 0] [--out tracker/hand_scorer.npz]
        [--folds 3] [--target-precision 0.9] [--cache FILE.npz]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "tracker"))
sys.path.insert(0, str(ROOT / "scripts"))
import utd_load  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import hands  # noqa: E402
from tracker import skeleton as sk  # noqa: E402

HAND_SUPPRESSION = float(np.asarray(sk.default_dims().suppression)[sk.ENDPOINT_INDEX][1])
RULE_M = 0.20
SIM_BASE = 100  # seq[:, 0] of virtual-lab frames: SIM_BASE + the virtual subject's index
GBM = dict(max_depth=2, max_iter=150, min_samples_leaf=40, learning_rate=0.1, early_stopping=False, random_state=0)


def extract(data: Path, subjects: list[int], actions: list[int], cfg: dt.DetectConfig) -> dict:
    """Candidates of every frame: dict of arrays (frame-major), see the module docstring."""
    X, pos, frame, ys = [], [], [], []
    refs, vis, fseq = [], [], []
    nf = 0
    for s in subjects:
        for a in actions:
            depth, cam = utd_load.load(data, a, s)
            ref = utd_load.reference_parts(cam)[:, 1:3]
            v = utd_load.in_view(ref)
            for t in range(len(depth)):
                mask, dfg = dt.foreground(depth[t], None, cfg)
                refs.append(ref[t])
                vis.append(v[t])
                fseq.append((s, a))
                if mask.any():
                    for p, f in zip(*_candidates(dfg, mask, utd_load.K, cfg)):
                        q = p + np.array([0.0, 0.0, HAND_SUPPRESSION])
                        d = [np.linalg.norm(q - ref[t, k]) for k in (0, 1) if v[t, k]]
                        X.append(f)
                        pos.append(p)
                        frame.append(nf)
                        ys.append(bool(d) and min(d) <= RULE_M)
                nf += 1
            print(f"  s{s} a{a:2d}: {len(depth)} frames, {len(X)} candidates so far", file=sys.stderr, flush=True)
    return _as_arrays(X, pos, frame, ys, refs, vis, fseq)


def extract_sim(subjects: list[str], frames_per_motion: int, seed: int, cfg: dt.DetectConfig) -> dict:
    """Candidates of virtual-lab frames (the body-part forest's renders, scripts/train_parts_forest.py:
    the 22 scripted motions at random times, poses varied, through labsim's Kinect depth model at
    320×240), labelled by the rendered hands' centres (20 cm rule). Same dict as :func:`extract`;
    ``seq`` is (SIM_BASE + subject index, motion number), so the action folds split motions."""
    import train_parts_forest as tpf

    from labsim.motions import MOTION_NAMES
    from labsim.world import make_motion

    X, pos, frame, ys, refs, vis, fseq = [], [], [], [], [], [], []
    nf = 0
    rng = np.random.default_rng((seed, 17))
    for si, subj in enumerate(subjects):
        r = tpf.Renderer(subj, 5000 + seed + si)
        t0 = time.time()
        for mi, mname in enumerate(MOTION_NAMES):
            mot = make_motion(mname, r.w.subject, np.random.default_rng((seed, si, mi, 11)))
            for _ in range(frames_per_motion):
                t = rng.uniform(0.0, mot.duration_s)
                ch = tpf.vary(mot.channels(np.array([t]))[0], rng)
                yaw = mot.yaw + np.radians(rng.normal(0.0, 12.0))
                off = np.array([rng.normal(0.0, 0.25), rng.uniform(-0.4, 0.5), 0.0])
                depth, _, hc = r.frame(ch, off, yaw, rng)
                mask, dfg = dt.foreground(depth, r.bg, cfg)
                q = dt.project(hc, r.K)
                v = (q[:, 0] >= 0) & (q[:, 0] <= depth.shape[1] - 1) & (q[:, 1] >= 0) & (q[:, 1] <= depth.shape[0] - 1)
                refs.append(hc)
                vis.append(v)
                fseq.append((SIM_BASE + si, mi + 1))
                if mask.any():
                    for p, f in zip(*_candidates(dfg, mask, r.K, cfg)):
                        d = [np.linalg.norm(p + np.array([0.0, 0.0, HAND_SUPPRESSION]) - hc[k]) for k in (0, 1) if v[k]]
                        X.append(f)
                        pos.append(p)
                        frame.append(nf)
                        ys.append(bool(d) and min(d) <= RULE_M)
                nf += 1
        print(
            f"  virtual {subj}: {nf} frames, {len(X)} candidates so far ({time.time() - t0:.0f} s)",
            file=sys.stderr,
            flush=True,
        )
    return _as_arrays(X, pos, frame, ys, refs, vis, fseq)


def _candidates(dfg: np.ndarray, mask: np.ndarray, K: np.ndarray, cfg: dt.DetectConfig):
    """The detector's own steps up to :func:`tracker.hands.frame_candidates`: ((M, 3), (M, F))."""
    step = dt.grid_step(dfg, mask, K[0, 0], cfg)
    c2 = replace(cfg, step=step)
    m1, _, _, _ = dt.m_maps(dfg, K[0, 0], c2)
    C, _, cls, centre = dt.geodesic_parts(dfg, K, step, c2, None, m1)
    return hands.frame_candidates(dfg, K, step, centre, C[cls != 1], c2)


def _as_arrays(X, pos, frame, ys, refs, vis, fseq) -> dict:
    return dict(
        X=np.asarray(X, np.float64).reshape(-1, len(hands.FEATURES)),
        pos=np.asarray(pos, np.float64).reshape(-1, 3),
        frame=np.asarray(frame, np.int64),
        y=np.asarray(ys, bool),
        ref=np.asarray(refs, np.float64).reshape(-1, 2, 3),
        vis=np.asarray(vis, bool).reshape(-1, 2),
        seq=np.asarray(fseq, np.int64).reshape(-1, 2),
    )


def concat(a: dict, b: dict) -> dict:
    """The candidates of two extractions, frames of ``b`` after those of ``a``."""
    return {k: np.concatenate([a[k], b[k] + (len(a["ref"]) if k == "frame" else 0)]) for k in a}


def pr_at(D: dict, score: np.ndarray, thr: float, frames: np.ndarray, same_m: float) -> tuple[float, float]:
    """Hand precision / recall (class rule, 20 cm) of the frames ``frames`` when each takes its two best
    candidates above ``thr`` (:func:`tracker.hands.select`)."""
    det = ok = ref = found = 0
    starts = np.searchsorted(D["frame"], frames)
    ends = np.searchsorted(D["frame"], frames, side="right")
    for f, a, b in zip(frames, starts, ends):
        idx = a + hands.select(D["pos"][a:b], score[a:b], thr, same_m)
        Q = D["pos"][idx] + np.array([0.0, 0.0, HAND_SUPPRESSION])
        R, v = D["ref"][f], D["vis"][f]
        for k in (0, 1):
            if v[k]:
                ref += 1
                found += bool(len(Q)) and float(np.min(np.linalg.norm(Q - R[k], axis=1))) <= RULE_M
        for q in Q:
            det += 1
            ok += any(v[k] and np.linalg.norm(q - R[k]) <= RULE_M for k in (0, 1))
    return ok / max(det, 1), found / max(ref, 1)


def to_scorer(model, threshold: float, about: str) -> hands.Scorer:
    """The fitted HistGradientBoostingClassifier as :class:`tracker.hands.Scorer` arrays."""
    feat, thr, left, right, val, roots = [], [], [], [], [], []
    off = 0
    for it in model._predictors:
        nodes = it[0].nodes
        roots.append(off)
        leaf = nodes["is_leaf"].astype(bool)
        feat.append(np.where(leaf, -1, nodes["feature_idx"]))
        thr.append(nodes["num_threshold"])
        left.append(np.where(leaf, 0, nodes["left"].astype(np.int64) + off))
        right.append(np.where(leaf, 0, nodes["right"].astype(np.int64) + off))
        val.append(np.where(leaf, nodes["value"], 0.0))
        off += len(nodes)
    return hands.Scorer(
        np.concatenate(feat).astype(np.int32),
        np.concatenate(thr).astype(np.float64),
        np.concatenate(left).astype(np.int32),
        np.concatenate(right).astype(np.int32),
        np.concatenate(val).astype(np.float64),
        np.asarray(roots, np.int32),
        float(np.ravel(model._baseline_prediction)[0]),
        float(threshold),
        hands.FEATURES,
        about,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "utd_mhad")
    ap.add_argument("--subjects", default="1,2")
    ap.add_argument("--actions", default="1-27")
    ap.add_argument("--out", type=Path, default=ROOT / "tracker" / "hand_scorer.npz")
    ap.add_argument("--folds", type=int, default=3)
    ap.add_argument("--target-precision", type=float, default=0.9)
    ap.add_argument(
        "--sim",
        default="S1,S2,S3,S4,S5",
        help="virtual-lab subjects whose renders join the training ('' : real depth only)",
    )
    ap.add_argument("--sim-frames", type=int, default=12, help="virtual-lab poses per motion and subject")
    ap.add_argument("--seed", type=int, default=0, help="the virtual-lab renders' seed")
    ap.add_argument(
        "--cache", type=Path, default=None, help="features of the candidates (read if present, else written)"
    )
    a = ap.parse_args()
    if not a.data.is_dir():
        sys.exit(f"train_hand_scorer: {a.data} not found (UTD-MHAD, ../shared/data/SOURCES.md); pass --data")
    if a.folds < 2:
        sys.exit(f"train_hand_scorer: --folds {a.folds}: at least 2 (the threshold is chosen out-of-fold)")
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # one thread: on a shared machine OpenMP's spinning threads crawl
    from sklearn.ensemble import HistGradientBoostingClassifier

    lo, _, hi = a.actions.partition("-")
    actions = list(range(int(lo), int(hi or lo) + 1))
    subjects = [int(s) for s in a.subjects.split(",")]
    cfg = dt.DetectConfig()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared)")
    c0 = time.process_time()
    made = f"subjects {a.subjects} actions {a.actions} sim {a.sim} x {a.sim_frames} seed {a.seed}"
    if a.cache and a.cache.exists():
        with np.load(a.cache) as z:
            D = {k: z[k] for k in z.files if k != "made"}
            cached = str(z["made"]) if "made" in z.files else "(not recorded)"
        if cached != made:
            sys.exit(
                f"train_hand_scorer: {a.cache} holds the candidates of {cached}, not of {made}; "
                "pass those options or another --cache"
            )
    else:
        D = extract(a.data, subjects, actions, cfg)
        sims = [x for x in a.sim.split(",") if x]
        if sims:
            D = concat(D, extract_sim(sims, a.sim_frames, a.seed, cfg))
        if a.cache:
            np.savez_compressed(a.cache, made=np.array(made), **D)
    X, y = np.nan_to_num(D["X"], nan=0.0, posinf=2.0, neginf=-2.0), D["y"]
    nfr = len(D["ref"])
    print(
        f"{nfr} frames, {len(X)} candidates ({int(y.sum())} within {RULE_M * 100:.0f} cm of an SDK hand); CPU {time.process_time() - c0:.0f} s"
    )
    if y.all() or not y.any():
        sys.exit("train_hand_scorer: the candidates are all of one kind; nothing to fit")
    fold_of_frame = D["seq"][:, 1] % a.folds
    oof = np.zeros(len(X))
    for f in range(a.folds):
        te = fold_of_frame[D["frame"]] == f
        if te.all() or not te.any():
            sys.exit(
                f"train_hand_scorer: fold {f} of {a.folds} is empty or everything; use more actions or fewer folds"
            )
        m = HistGradientBoostingClassifier(**GBM).fit(X[~te], y[~te])
        oof[te] = m.predict_proba(X[te])[:, 1]
    real = D["seq"][:, 0] < SIM_BASE
    frames = np.flatnonzero(real)  # the threshold is the real depth's: the target is real people's hands
    grid = np.round(np.arange(0.05, 0.951, 0.025), 3)
    curve = [(t, *pr_at(D, oof, t, frames, cfg.same_part_m)) for t in grid]
    ok = [c for c in curve if c[1] >= a.target_precision]
    thr, p, r = ok[0] if ok else curve[-1]
    print("out-of-fold P / R (real):", "  ".join(f"{t:.3f}: {pp:.3f}/{rr:.3f}" for t, pp, rr in curve[::4]))
    print(f"threshold {thr:.3f}: out-of-fold hand P {p:.3f} R {r:.3f} on real depth (target P >= {a.target_precision})")
    if (~real).any():
        pv, rv = pr_at(D, oof, thr, np.flatnonzero(~real), cfg.same_part_m)
        print(f"  virtual lab, out-of-fold at that threshold: hand P {pv:.3f} R {rv:.3f} ({int((~real).sum())} frames)")
    m = HistGradientBoostingClassifier(**GBM).fit(X, y)
    about = (
        f"UTD-MHAD subjects {a.subjects} actions {a.actions} (SDK hand joints, 20 cm rule)"
        + (f" + virtual lab {a.sim} x {a.sim_frames} poses/motion seed {a.seed} (rendered hands)" if a.sim else "")
        + f"; GBM {GBM}; "
        f"threshold {thr:.3f} chosen out-of-fold ({a.folds} action folds, target P {a.target_precision}: P {p:.3f} R {r:.3f})"
    )
    sc = to_scorer(m, thr, about)
    err = float(np.max(np.abs(sc.score(X) - m.predict_proba(X)[:, 1])))
    if err > 1e-9:
        sys.exit(f"train_hand_scorer: exported trees disagree with scikit-learn by {err:g}")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    sc.save(a.out)
    print(
        f"wrote {a.out} ({len(sc.roots)} trees, {len(sc.feature)} nodes); CPU {time.process_time() - c0:.0f} s; load {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
