"""Why joint samples at the Kinect frames are missing (issue 15 item 4): per joint and reason.

A joint at Kinect frame f is missing (``resample.FLAG_MISSING``) when one of its markers has no sample
(neither measured nor filled) at a MOCAP frame bracketing f, or f lies outside the MOCAP recording.
Each missing joint sample gets one reason, the first that holds:

``outside_recording``  the Kinect frame lies outside the MOCAP recording;
``out_of_volume``      most markers of the set (≥ ``OUT_OF_VOLUME_SHARE``) have no sample there: the subject
                       is outside the capture volume (or not in it yet);
``phantom_rejected``   a joint marker was measured there but cleaning rejected the sample (a ghost, a spike,
                       a broken distance; postproc/clean.py) and no fill replaced it;
``occluded_long``      a joint marker's gap there is longer than the fill limit (``max_gap_s``);
``occluded_edge``      a joint marker's gap there touches the start or end of the recording (nothing to fill
                       from on one side);
``occluded``           any other unfilled gap of a joint marker (every fill declined).
"""

from __future__ import annotations

import numpy as np

REASONS = ("outside_recording", "out_of_volume", "phantom_rejected", "occluded_long", "occluded_edge", "occluded")
OUT_OF_VOLUME_SHARE = 0.75


def joint_availability(
    status: np.ndarray,
    labels: tuple[str, ...],
    joint_markers: dict[str, tuple[str, ...]],
    fidx: np.ndarray,
    flags: np.ndarray,
    rate_hz: float,
    max_gap_s: float,
) -> dict:
    """Per-joint presence and reasons for the missing samples.

    status: (T, K) uint8 cleaned status codes (postproc.status.Status); labels (K,); joint_markers: joint →
    its markers (postproc.markerset.joint_markers), in the order of the J columns of ``flags``;
    fidx: (F,) fractional 0-based MOCAP frame index at each Kinect frame; flags: (F, J) resample flags.
    Returns {"present_percent", "missing_by_reason": {reason: n}, "per_joint": {J: {"present_percent",
    "missing": {reason: n}}}} (counts of joint samples).
    """
    from postproc.resample import FLAG_MISSING
    from postproc.runs import runs
    from postproc.status import Status

    status = np.asarray(status)
    T, K = status.shape
    have = (status != Status.MISSING) & (status != Status.REJECTED)
    rejected = status == Status.REJECTED
    # per marker: length of the unfilled run each frame belongs to, and whether it touches an end
    run_len = np.zeros((T, K), np.int64)
    at_edge = np.zeros((T, K), bool)
    for k in range(K):
        for a, b in runs(~have[:, k]):
            run_len[a:b, k] = b - a
            at_edge[a:b, k] = a == 0 or b == T
    most_gone = (~have).mean(axis=1) >= OUT_OF_VOLUME_SHARE  # (T,)
    max_n = int(round(max_gap_s * rate_hz))
    F, J = flags.shape
    fidx = np.asarray(fidx, float)
    inside = np.isfinite(fidx) & (fidx >= 0) & (fidx <= T - 1)
    i0 = np.clip(np.floor(np.where(inside, fidx, 0)).astype(int), 0, T - 1)
    i1 = np.clip(i0 + 1, 0, T - 1)
    per_joint, total = {}, dict.fromkeys(REASONS, 0)
    for j, (name, mk) in enumerate(joint_markers.items()):
        cols = [labels.index(m) for m in mk if m in labels]
        miss = flags[:, j] == FLAG_MISSING
        why = dict.fromkeys(REASONS, 0)
        for f in np.nonzero(miss)[0]:
            if not inside[f]:
                r = "outside_recording"
            else:
                fr = (i0[f], i1[f])
                if any(most_gone[i] for i in fr):
                    r = "out_of_volume"
                elif any(rejected[i, c] for i in fr for c in cols):
                    r = "phantom_rejected"
                elif any(run_len[i, c] > max_n for i in fr for c in cols if not have[i, c]):
                    r = "occluded_long"
                elif any(at_edge[i, c] for i in fr for c in cols if not have[i, c]):
                    r = "occluded_edge"
                else:
                    r = "occluded"
            why[r] += 1
            total[r] += 1
        per_joint[name] = {
            "present_percent": round(100.0 * float(1 - miss.mean()) if F else 0.0, 2),
            "missing": {k: v for k, v in why.items() if v},
        }
    n_miss = int((flags == FLAG_MISSING).sum())
    return {
        "present_percent": round(100.0 * (1 - n_miss / max(flags.size, 1)), 2),
        "missing_samples": n_miss,
        "missing_by_reason": {k: v for k, v in total.items() if v},
        "per_joint": per_joint,
    }


def summary_line(ja: dict) -> str:
    """One line for the CLI: present share and the reasons of the rest."""
    why = ", ".join(
        f"{k.replace('_', ' ')} {v}" for k, v in sorted(ja["missing_by_reason"].items(), key=lambda kv: -kv[1])
    )
    worst = sorted(ja["per_joint"].items(), key=lambda kv: kv[1]["present_percent"])[:3]
    w = ", ".join(f"{j} {d['present_percent']:.1f} %" for j, d in worst)
    return (
        f"joint samples present {ja['present_percent']:.2f} %; missing {ja['missing_samples']}"
        + (f" ({why})" if why else "")
        + f"; least present: {w}"
    )
