"""Train the body-part forest of tracker/parts_forest.py on the virtual lab (seeded; no recorded data).

Renders: subjects S1–S4 (training) and S5 (validation, reported), the 22 scripted motions at
random times, each pose varied (arms: abduction 0–15° at the side, so hands touch the thigh as
real people's do; shoulder rotation, elbow; body yaw ±20°, position ±0.3 m sideways, 2.6–3.5 m
away), through labsim's Kinect depth model (shadows, edge noise, quantisation, outliers), at
640×480 then taken down to 320×240 (every 2nd pixel) as the Kinect's 320×240 mode delivers it.
The foreground is the tracker's own (background subtraction against the empty room, then
:func:`tracker.detect.foreground`). Labels: a second ray cast of the body alone with each
primitive's own id → body part (head+hair, torso: chest/waist/pelvis/neck, upper arm, forearm,
hand, leg, foot; foreground pixels the body does not cover: ``other``). Pixels are sampled on
the detector's metric grid, hands and forearms oversampled.

    .venv/bin/python scripts/train_parts_forest.py [--out tracker/parts_forest.npz] [--frames 24]
        [--trees 6] [--depth 20] [--features 400] [--seed 0]

Needs scikit-learn (training only; the tracker evaluates the stored arrays itself).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from labsim import body, kinect, raycast  # noqa: E402
from labsim import scene as scene_mod  # noqa: E402
from labsim.motions import CH, MOTION_NAMES, semantic_pose  # noqa: E402
from labsim.world import TrialWorld, make_motion  # noqa: E402
from tracker import detect as dt  # noqa: E402
from tracker import parts_forest as pfo  # noqa: E402

# primitive → class (labsim.body.CAPSULES order, then the ellipsoids: head, hair, chest, waist, pelvis)
CAP_CLASS = {"neck": 1, "upper_arm_r": 2, "elbow_r": 2, "forearm_r": 3, "wrist_r": 3, "hand_r": 4, "foot_r": 6}
ELL_CLASS = (0, 0, 1, 1, 1)
OVERSAMPLE = {4: 8.0, 3: 3.0, 2: 2.0, 0: 1.5}


def prim_classes() -> tuple[np.ndarray, np.ndarray]:
    cap = np.array([CAP_CLASS.get(c[2], 5) for c in body.CAPSULES], np.int32)
    return cap, np.array(ELL_CLASS, np.int32)


def random_offsets(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4) feature offsets (ax, ay, bx, by) metres: 40 % unary (b = 0), radii 2–65 cm, denser near."""

    def disc(k):
        r = 0.02 + 0.63 * rng.random(k) ** 2
        a = rng.random(k) * 2 * math.pi
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)

    a, b = disc(n), disc(n)
    b[rng.random(n) < 0.4] = 0.0
    return np.hstack([a, b]).astype(np.float32)


def vary(ch: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    ch = ch.copy()
    for s in ("r", "l"):
        if ch[CH[f"{s}_sh_flex"]] < 25 and ch[CH[f"{s}_sh_abd"]] < 30 and rng.random() < 0.6:
            ch[CH[f"{s}_sh_abd"]] = rng.uniform(0.0, 15.0)  # hanging at the side, touching the thigh
            ch[CH[f"{s}_sh_flex"]] += rng.normal(0.0, 6.0)
            ch[CH[f"{s}_el"]] = rng.uniform(0.0, 25.0)
        elif rng.random() < 0.3:  # an arm pose of its own (throws, swings, arms before the chest)
            for c, lo, hi in (
                ("sh_flex", -30, 170),
                ("sh_abd", 0, 100),
                ("sh_hor", -20, 70),
                ("sh_rot", -30, 90),
                ("el", 0, 140),
            ):
                ch[CH[f"{s}_{c}"]] = rng.uniform(lo, hi)
        ch[CH[f"{s}_sh_rot"]] += rng.normal(0.0, 10.0)
        ch[CH[f"{s}_el"]] = max(0.0, ch[CH[f"{s}_el"]] + rng.normal(0.0, 8.0))
    return ch


class Renderer:
    """Labelled 320×240 frames of one virtual subject (the empty lab without clutter)."""

    def __init__(self, subject: str, seed: int):
        self.w = TrialWorld(subject, "M01", seed=seed, clutter=False)
        self.zs, self.ms, self.ns = self.w.rig.static_buffers()
        bg640 = np.where(np.isfinite(self.zs), np.round(self.zs * 1000), 0).astype(np.uint16)
        self.bg = np.ascontiguousarray(bg640[::2, ::2])
        o = self.w.optics
        self.K = np.array([[o.fx / 2, 0, o.cx / 2], [0, o.fy / 2, o.cy / 2], [0, 0, 1.0]])
        self.cap_cls, self.ell_cls = prim_classes()

    def frame(self, ch: np.ndarray, off: np.ndarray, yaw: float, rng: np.random.Generator):
        """Semantic pose ch (C,) at offset/yaw → (depth (240, 320) uint16 mm, labels (240, 320) int8,
        true hand centres (2, 3) camera metres: right, left)."""
        w = self.w
        pose = semantic_pose(w.subject, ch[None], off, yaw, 0.0)
        bp = body.primitives(w.subject, pose)
        caps, ells = scene_mod.to_camera(w.T_world_camera, caps=bp.caps[0], ells=bp.ells[0])
        e0 = np.zeros(0, np.int32)
        none = (np.zeros((0, 15)), e0, np.zeros((0, 4)), e0)
        dyn = raycast.CamPrims(caps, bp.cap_mat.astype(np.int32), ells, bp.ell_mat.astype(np.int32), *none)
        z, mat, nrm = self.zs.copy(), self.ms.copy(), self.ns.copy()
        raycast.render(w.rig.rays, w.optics, dyn, z, mat, nrm)
        depth = kinect.depth_artifacts(z, mat, nrm, w.rig.rays, w.rig.ir, w.rig.model, rng)
        # labels: the body alone, each primitive's own id as its material
        zb = np.full(self.zs.shape, np.inf, np.float32)
        mb = np.full(self.zs.shape, -1, np.int16)
        ids = raycast.CamPrims(
            caps, np.arange(len(caps), dtype=np.int32), ells, (100 + np.arange(len(ells))).astype(np.int32), *none
        )
        raycast.render(w.rig.rays, w.optics, ids, zb, mb, np.zeros(self.zs.shape + (3,), np.float32))
        lab = np.full(self.zs.shape, 7, np.int8)
        onb = (mb >= 0) & (zb <= self.zs + 1e-3)
        m = mb[onb]
        lab[onb] = np.where(
            m >= 100,
            self.ell_cls[np.clip(m - 100, 0, len(self.ell_cls) - 1)],
            self.cap_cls[np.clip(m, 0, len(self.cap_cls) - 1)],
        )
        hands = [i for i, c in enumerate(body.CAPSULES) if c[2] == "hand_r"]  # right, left
        Hc = 0.5 * (caps[hands, :3] + caps[hands, 3:6])
        return np.ascontiguousarray(depth[::2, ::2]), np.ascontiguousarray(lab[::2, ::2]), Hc


def render_set(subjects, frames_per_motion, offsets, rng, seed: int = 0, log=print, motions=MOTION_NAMES):
    """Features (n, F) float32 and labels (n,) int8 of pixels sampled from labelled renders."""
    X, Y = [], []
    grid = dt.DetectConfig()
    for si, subj in enumerate(subjects):
        r = Renderer(subj, 1000 + seed + si)
        t0 = time.time()
        for mi, mname in enumerate(motions):
            mot = make_motion(mname, r.w.subject, np.random.default_rng((seed, si, mi, 7)))
            for _ in range(frames_per_motion):
                t = rng.uniform(0.0, mot.duration_s)
                ch = vary(mot.channels(np.array([t]))[0], rng)
                yaw = mot.yaw + math.radians(rng.normal(0.0, 12.0))
                off = np.array([rng.normal(0.0, 0.25), rng.uniform(-0.4, 0.5), 0.0])
                d2, l2, _ = r.frame(ch, off, yaw, rng)
                mask, dfg = dt.foreground(d2, r.bg, grid)
                if not mask.any():
                    continue
                step = dt.grid_step(dfg, mask, r.K[0, 0], grid)
                vv, uu = np.nonzero(mask[::step, ::step])
                vv, uu = vv * step, uu * step
                y = l2[vv, uu]
                wts = np.array([OVERSAMPLE.get(int(c), 1.0) for c in range(8)])[y]
                k = min(300, len(y))
                pick = rng.choice(len(y), size=k, replace=False, p=wts / wts.sum())
                X.append(
                    pfo.features(
                        dfg, uu[pick].astype(np.int64), vv[pick].astype(np.int64), offsets, r.K[0, 0], r.K[1, 1]
                    )
                )
                Y.append(y[pick])
        log(f"  {subj}: {len(motions) * frames_per_motion} frames rendered ({time.time() - t0:.0f} s)")
    return np.vstack(X), np.concatenate(Y).astype(np.int8)


def to_forest(rf, offsets: np.ndarray) -> pfo.Forest:
    feats, thr, left, right, prob, roots = [], [], [], [], [], []
    base = 0
    C = len(pfo.CLASSES)
    for est in rf.estimators_:
        t = est.tree_
        n = t.node_count
        roots.append(base)
        f = t.feature.astype(np.int32)
        leaf = t.children_left < 0
        f[leaf] = -1
        feats.append(f)
        thr.append(t.threshold.astype(np.float32))
        left.append(np.where(leaf, 0, t.children_left + base).astype(np.int32))
        right.append(np.where(leaf, 0, t.children_right + base).astype(np.int32))
        v = t.value[:, 0, :]
        p = np.zeros((n, C), np.float32)
        p[:, est.classes_.astype(int)] = v / np.maximum(v.sum(axis=1, keepdims=True), 1e-12)
        prob.append(p)
        base += n
    return pfo.Forest(
        offsets,
        np.concatenate(feats),
        np.concatenate(thr),
        np.concatenate(left),
        np.concatenate(right),
        np.concatenate(prob),
        np.array(roots, np.int32),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=pfo.MODEL_PATH)
    ap.add_argument("--frames", type=int, default=24, help="poses per motion and subject")
    ap.add_argument("--trees", type=int, default=6)
    ap.add_argument("--depth", type=int, default=20)
    ap.add_argument("--features", type=int, default=400)
    ap.add_argument("--min-leaf", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train", default="S1,S2,S3,S4")
    ap.add_argument("--val", default="S5")
    ap.add_argument("--motions", default=",".join(MOTION_NAMES), help="comma-separated (default: all 22)")
    a = ap.parse_args()
    try:
        from sklearn.ensemble import RandomForestClassifier
    except ImportError:
        sys.exit("train_parts_forest: needs scikit-learn (.venv/bin/pip install scikit-learn)")
    rng = np.random.default_rng(a.seed)
    offsets = random_offsets(rng, a.features)
    print(f"rendering training set ({a.train}) ...", flush=True)
    motions = a.motions.split(",")
    X, Y = render_set(a.train.split(","), a.frames, offsets, rng, a.seed, motions=motions)
    print(f"{len(Y)} pixels; class counts {np.bincount(Y, minlength=8).tolist()}", flush=True)
    t0 = time.time()
    rf = RandomForestClassifier(
        n_estimators=a.trees,
        max_depth=a.depth,
        min_samples_leaf=a.min_leaf,
        max_features=0.1,
        bootstrap=True,
        random_state=a.seed,
        n_jobs=1,
    )
    rf.fit(X, Y)
    print(f"trained {a.trees} trees in {time.time() - t0:.0f} s", flush=True)
    forest = to_forest(rf, offsets)
    if a.val:
        Xv, Yv = render_set(
            a.val.split(","),
            max(2, a.frames // 2),
            offsets,
            np.random.default_rng(a.seed + 1),
            a.seed + 1,
            motions=motions,
        )
        pred = rf.predict_proba(Xv)
        lab = rf.classes_[np.argmax(pred, axis=1)]
        print(f"validation ({a.val}, {len(Yv)} pixels, oversampled as in training): accuracy {np.mean(lab == Yv):.3f}")
        for c, name in enumerate(pfo.CLASSES):
            s = Yv == c
            if s.any():
                print(
                    f"  {name:<10} recall {np.mean(lab[s] == c):.3f}  precision {np.mean(Yv[lab == c] == c) if (lab == c).any() else 0:.3f}"
                )
    forest.save(a.out)
    print(f"wrote {a.out} ({a.out.stat().st_size / 1e6:.2f} MB, {len(forest.feature)} nodes)")


if __name__ == "__main__":
    main()
