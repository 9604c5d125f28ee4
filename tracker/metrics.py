"""Tracking error metrics (thesis §4.2.4) over the 14 evaluation joints, and their plots.

- AE (Average Error): per frame, the mean joint error over the joints with ground truth;
- JAE (Joint Average Error): per joint, the mean error over the frames, with its std;
- OAE (Overall Average Error): the mean error over all (frame, joint) pairs, with its std.

Ground truth that is NaN (a joint postproc could not measure) is excluded and counted;
frames the tracker did not estimate (NaN estimate) are excluded and counted separately.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tracker.skeleton import EVAL_JOINTS


@dataclass(frozen=True)
class Scores:
    """Error statistics of one tracked trial (metres).

    ae : (T,) per-frame AE, NaN where no joint was scored. jae, jae_std : (14,).
    oae, oae_std : floats. within_10cm : share of scored (frame, joint) pairs with error < 0.1 m.
    n_scored : scored pairs. n_gt_missing : pairs without ground truth. n_untracked : pairs
    with ground truth but no estimate.
    """

    ae: tuple[float, ...]
    jae: tuple[float, ...]
    jae_std: tuple[float, ...]
    oae: float
    oae_std: float
    within_10cm: float
    n_scored: int
    n_gt_missing: int
    n_untracked: int
    joints: tuple[str, ...] = EVAL_JOINTS

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> Scores:
        kw: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}
        return cls(**kw)


def joint_errors(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Euclidean errors (T, J) of estimates est (T, J, 3) vs ground truth gt (T, J, 3); NaN propagates."""
    return np.linalg.norm(np.asarray(est, float) - np.asarray(gt, float), axis=-1)


def _nanstats(e: np.ndarray, axis=None):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(e, axis=axis), np.nanstd(e, axis=axis)


def score(est: np.ndarray, gt: np.ndarray) -> Scores:
    """AE, JAE, OAE (§4.2.4) of est (T, 14, 3) against gt (T, 14, 3), metres."""
    est, gt = np.asarray(est, float), np.asarray(gt, float)
    if est.shape != gt.shape or est.ndim != 3 or est.shape[1:] != (len(EVAL_JOINTS), 3):
        raise ValueError(f"est and gt must both be (T, 14, 3), got {est.shape} and {gt.shape}")
    gt_ok = np.all(np.isfinite(gt), axis=2)
    est_ok = np.all(np.isfinite(est), axis=2)
    e = joint_errors(est, gt)
    e[~(gt_ok & est_ok)] = np.nan
    ae, _ = _nanstats(e, axis=1)
    jae, jae_std = _nanstats(e, axis=0)
    scored = np.isfinite(e)
    n = int(scored.sum())
    oae, oae_std = _nanstats(e) if n else (np.nan, np.nan)
    within = float(np.mean(e[scored] < 0.10)) if n else float("nan")
    return Scores(
        tuple(float(v) for v in ae),
        tuple(float(v) for v in jae),
        tuple(float(v) for v in jae_std),
        float(oae),
        float(oae_std),
        within,
        n,
        int((~gt_ok).sum()),
        int((gt_ok & ~est_ok).sum()),
    )


def plot_jae(s: Scores, path: str | Path, title: str = "") -> Path:
    """Bar chart of JAE with its standard deviation per joint (Figure 6.17 style), cm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=100)
    x = np.arange(len(s.joints))
    jae, sd = np.array(s.jae) * 100, np.array(s.jae_std) * 100
    ax.bar(x, np.nan_to_num(jae), yerr=np.nan_to_num(sd), capsize=3, color="#4c72b0")
    for i in np.flatnonzero(~np.isfinite(jae)):
        ax.text(int(i), 0.5, "no GT", rotation=90, ha="center", va="bottom", fontsize=8, color="0.4")
    ax.set_ylim(bottom=0)
    ax.set_xticks(x, s.joints)
    ax.set_ylabel("JAE [cm]")
    ax.set_title(title or f"JAE with deviation (OAE {s.oae * 100:.1f} cm)")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_ae(s: Scores, path: str | Path, title: str = "", marks: np.ndarray | None = None) -> Path:
    """AE over frames (Figure 6.18 style), cm; ``marks`` (T,) bool frames shaded (e.g. no body)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=100)
    ae = np.array(s.ae) * 100
    ax.plot(np.arange(ae.size), ae, lw=1.2, color="#c44e52")
    if marks is not None and np.any(marks):
        ax.fill_between(
            np.arange(ae.size),
            0,
            1,
            where=marks,
            transform=ax.get_xaxis_transform(),
            color="0.85",
            label="no body / out of view / not tracked",
        )
        ax.legend(loc="upper right")
    ax.set_xlabel("frame")
    ax.set_ylabel("AE [cm]")
    ax.set_title(title or "AE over frames")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


#: a joint whose reference moves more than this (metres) from its first known position during
#: a sequence is a "moving joint" for the moving-joint scores
MOVING_M = 0.10


def still_pose(est: np.ndarray) -> np.ndarray:
    """The still-pose baseline: the first frame's estimate with every joint known, held for every
    frame where ``est`` (T, 14, 3) has an estimate (NaN elsewhere, so both are scored on the same
    frames). All NaN when no frame is fully estimated."""
    est = np.asarray(est, float)
    ok = np.all(np.isfinite(est), axis=(1, 2))
    out = np.full_like(est, np.nan)
    if ok.any():
        first = est[np.flatnonzero(ok)[0]]
        has = np.all(np.isfinite(est), axis=2)
        out[has] = np.broadcast_to(first, est.shape)[has]
    return out


def moving_joints(gt: np.ndarray, threshold: float = MOVING_M) -> np.ndarray:
    """(14,) bool: joints whose reference gt (T, 14, 3) moves more than ``threshold`` metres from
    its first known position within the sequence."""
    gt = np.asarray(gt, float)
    out = np.zeros(gt.shape[1], bool)
    for j in range(gt.shape[1]):
        ok = np.all(np.isfinite(gt[:, j]), axis=1)
        if ok.sum() >= 2:
            p = gt[ok, j]
            out[j] = float(np.max(np.linalg.norm(p - p[0], axis=1))) > threshold
    return out


def baselines(est: np.ndarray, gt: np.ndarray) -> dict:
    """Trivial baselines beside the tracker's OAE (metres; None where nothing is scored).

    ``oae_still``: the tracker's own first-frame estimate held (same model and bone lengths, so
    the model's fitting error counts for both); ``oae_ref_still``: the first frame's reference
    pose held (for reference); ``*_moving``: the same on the moving joints alone
    (:func:`moving_joints`). A tracker result counts only where it beats the still pose.
    """
    est, gt = np.asarray(est, float), np.asarray(gt, float)
    still = still_pose(est)
    ref = np.full_like(gt, np.nan)
    gok = np.all(np.isfinite(gt), axis=(1, 2))
    if gok.any():
        has = np.all(np.isfinite(est), axis=2)
        ref[has] = np.broadcast_to(gt[np.flatnonzero(gok)[0]], gt.shape)[has]
    mv = moving_joints(gt)

    def oae(a, joints=None):
        if joints is not None:
            if not joints.any():
                return None
            a2, g2 = a.copy(), gt.copy()
            a2[:, ~joints] = np.nan
            s = score(a2, g2)
        else:
            s = score(a, gt)
        return float(s.oae) if s.n_scored else None

    return {
        "oae_still": oae(still),
        "oae_ref_still": oae(ref),
        "moving_joints": [j for j, m in zip(EVAL_JOINTS, mv) if m],
        "oae_moving": oae(est, mv),
        "oae_still_moving": oae(still, mv),
        "oae_ref_still_moving": oae(ref, mv),
    }
