"""A reference skeleton that is not MOCAP (e.g. the Kinect SDK's): validity flags and the 14 joints.

Flags follow ``kinlab_msgs/msg/JointSet``: 0 measured, 2 missing. A reference joint is
*missing* in a frame when it is

* not finite (NaN / inf in any coordinate),
* obviously invalid: exactly (0, 0, 0), or not in front of the camera (z <= 0),
* *frozen*: bit-identical to the previous frame for ``frozen_frames`` or more consecutive
  frames (a tracker that lost the joint and repeats its last value; a real measurement
  never repeats to the last bit). The first frame of such a run is the last real value and
  keeps its flag; the repeats get flag 2.

The 14 evaluation joints (ARCHITECTURE.md "Joint set") are taken from the reference's own
joints by a mapping: a joint is one source joint or the mid-point of two (N = mid-point of
the shoulders); a derived joint is missing when any of its sources is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from capture.jointset import JOINTS as JOINTS14  # H N RS LS RE LE RW LW RH LH RK LK RA LA

FLAG_MEASURED, FLAG_MISSING = 0, 2
FROZEN_FRAMES = 3


@dataclass(frozen=True)
class ReferenceSkeleton:
    """Reference joints of a sequence, camera optical frame, metres.

    joints : (T, 14, 3) in :data:`JOINTS14` order, NaN where missing; flags : (T, 14) uint8.
    raw : (T, J, 3) the source's own joints (same frame, values kept as read); raw_flags : (T, J) uint8; raw_names : (J,).
    source : who measured it (``kinect-sdk``, ``mocap``, …); mapping : 14-joint name -> source
    joint names (one, or two for a mid-point).
    """

    joints: np.ndarray = field(repr=False)
    flags: np.ndarray = field(repr=False)
    raw: np.ndarray = field(repr=False)
    raw_flags: np.ndarray = field(repr=False)
    raw_names: tuple[str, ...]
    source: str
    mapping: tuple[tuple[str, tuple[str, ...]], ...]
    counts: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.joints.shape[0])


def flag_invalid(P: np.ndarray, frozen_frames: int = FROZEN_FRAMES) -> tuple[np.ndarray, dict]:
    """Flags of source joints and counts of each reason.

    Parameters
    ----------
    P : (T, J, 3) joints, camera optical frame (z forward), metres.
    frozen_frames : a joint repeated bit-identically for this many consecutive frames is frozen.

    Returns
    -------
    flags : (T, J) uint8, 0 or 2; counts : {"nonfinite", "invalid", "frozen", "missing"} joint-frames.
    """
    P = np.asarray(P, dtype=float)
    T, J, _ = P.shape
    nonfinite = ~np.isfinite(P).all(axis=2)
    with np.errstate(invalid="ignore"):
        invalid = ~nonfinite & ((P == 0).all(axis=2) | (P[:, :, 2] <= 0))
    frozen = np.zeros((T, J), bool)
    if T > 1 and frozen_frames >= 1:
        same = np.zeros((T, J), bool)
        same[1:] = (P[1:] == P[:-1]).all(axis=2) & ~nonfinite[1:]
        for j in range(J):
            run = 0
            for t in range(T):
                run = run + 1 if same[t, j] else 0
                if run >= frozen_frames:
                    frozen[t - run + 1 : t + 1, j] = True
    missing = nonfinite | invalid | frozen
    flags = np.where(missing, FLAG_MISSING, FLAG_MEASURED).astype(np.uint8)
    counts = {
        "nonfinite": int(nonfinite.sum()),
        "invalid": int(invalid.sum()),
        "frozen": int((frozen & ~nonfinite & ~invalid).sum()),
        "missing": int(missing.sum()),
    }
    return flags, counts


def to_joints14(
    P: np.ndarray, flags: np.ndarray, names: tuple[str, ...], mapping: dict[str, tuple[str, ...]]
) -> tuple[np.ndarray, np.ndarray]:
    """The 14 joints from source joints.

    P : (T, J, 3); flags : (T, J); names : (J,) source names; mapping : every name of
    :data:`JOINTS14` -> one or two source names (none: missing throughout). Returns (T, 14, 3) NaN where missing, (T, 14) flags.
    """
    idx = {n: i for i, n in enumerate(names)}
    T = P.shape[0]
    out = np.full((T, len(JOINTS14), 3), np.nan)
    fl = np.full((T, len(JOINTS14)), FLAG_MISSING, np.uint8)
    for k, j in enumerate(JOINTS14):
        src = [idx[s] for s in mapping.get(j, ())]
        if not src:  # the source has no such joint: missing in every frame
            continue
        out[:, k] = np.mean(P[:, src], axis=1)
        fl[:, k] = np.max(flags[:, src], axis=1)
    out[fl == FLAG_MISSING] = np.nan
    return out, fl


def build_reference(
    raw: np.ndarray,
    names: tuple[str, ...],
    mapping: dict[str, tuple[str, ...]],
    source: str,
    frozen_frames: int = FROZEN_FRAMES,
) -> ReferenceSkeleton:
    """Flag ``raw`` (T, J, 3, camera frame, metres) and map it to the 14 joints."""
    raw = np.asarray(raw, dtype=float)
    rflags, counts = flag_invalid(raw, frozen_frames)
    J14, f14 = to_joints14(raw, rflags, names, mapping)
    counts = dict(
        counts,
        frozen_frames=frozen_frames,
        missing_14=int((f14 == FLAG_MISSING).sum()),
        frames_with_missing_14=int((f14 == FLAG_MISSING).any(axis=1).sum()),
    )
    return ReferenceSkeleton(
        J14, f14, raw, rflags, tuple(names), source, tuple((j, tuple(mapping.get(j, ()))) for j in JOINTS14), counts
    )
