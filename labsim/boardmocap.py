"""The MOCAP system's export of a calibration run: the board's markers as a static unlabelled object.

Unlabelled columns ``U001…`` in random order, a new set of trajectories each time the board is carried
to a new placement, sub-mm noise (labsim.mocapsys), one persistent phantom (a reflection near the
board), random short ghosts and flickers, and at some placements one marker missing (never the
asymmetric one). World frame, mm.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from labsim.board import Board
from labsim.mocapsys import MocapNoiseModel, observe
from labsim.optics import RigidTransform


def segment_of_mocap(kind: str, n_keys: int, hold: int, move: int, kin: np.ndarray) -> np.ndarray:
    """(T,) placement of each MOCAP sample's trajectories: a new set starts when the board is picked up
    after its last still frame (the carry into placement k belongs to k). kin : (T,) Kinect frame index."""
    if kind == "gesture":  # one continuous sweep: one set of trajectories
        return np.zeros(len(kin), dtype=np.int64)
    last_hold = hold - 1 + np.arange(n_keys) * (hold + move)  # Kinect frame index
    seg = np.searchsorted(last_hold, kin, side="left")
    return np.minimum(seg, n_keys - 1)


def board_export(
    board: Board,
    keys: list[RigidTransform],
    T_world_camera: RigidTransform,
    pose_at: Callable[[float], RigidTransform],
    kin: np.ndarray,
    seg: np.ndarray,
    noise_model: MocapNoiseModel,
    rate_hz: float,
    rng: np.random.Generator,
    *,
    phantom: bool,
    missing_prob: float,
    missing_markers: dict | None,
) -> dict:
    """Exported MOCAP data: names, xyz (T, C, 3), and per column what it is (truth).

    kin : (T,) fractional Kinect frame of each MOCAP sample (true clocks); seg : (T,) its placement
    (:func:`segment_of_mocap`); pose_at(f) : T_camera_board at Kinect frame f; keys : T_camera_board of each
    placement. ``missing_markers`` {placement: [names]} overrides the random choice (``missing_prob``).
    """
    Tm = len(kin)
    Mk = board.marker_points
    M = len(Mk)
    Twc = T_world_camera
    # true marker positions in the world
    true = np.empty((Tm, M, 3))
    for j in range(Tm):
        true[j] = Twc.apply(pose_at(kin[j]).apply(Mk))
    K = len(keys)
    missing: dict[int, list[int]] = {}
    for k in range(K):
        if missing_markers is not None:
            names = missing_markers.get(k, [])
            missing[k] = [board.marker_names.index(n) for n in names]
        elif rng.random() < missing_prob:
            cand = [m for m, n in enumerate(board.marker_names) if n != board.asymmetric_marker]
            missing[k] = [int(rng.choice(cand))]
        else:
            missing[k] = []
    vis = np.ones((Tm, M), bool)
    for k, ms in missing.items():
        for m in ms:
            vis[seg == k, m] = False
    obs = observe(true, vis, list(board.marker_names), noise_model, rng, rate_hz)
    cols, what = [], []
    # a new trajectory per marker per segment (the board is picked up and carried in between)
    for k in range(K):
        sel = seg == k
        for m in range(M):
            c = np.full((Tm, 3), np.nan)
            c[sel] = obs.xyz[sel, m]
            if np.isfinite(c).any():
                cols.append(c)
                what.append({"marker": board.marker_names[m], "placement": k})
    for p in range(M, obs.xyz.shape[1]):
        cols.append(obs.xyz[:, p])
        what.append({"marker": None, "phantom": obs.names[p]})
    if phantom:
        # a persistent reflection near the board's first placement, e.g. off the stand
        Twb0 = Twc.compose(keys[0])
        x0, y0, x1, y1 = board.extent
        pos = Twb0.apply(np.array([x1 + rng.uniform(40, 120), rng.uniform(y0, y1), rng.uniform(-30, 30)]))
        c = pos + rng.normal(0, noise_model.noise_mm, size=(Tm, 3))
        cols.append(c)
        what.append({"marker": None, "phantom": "stand-reflection"})
    order = rng.permutation(len(cols))
    xyz = np.stack([cols[o] for o in order], axis=1)
    names = [f"U{i + 1:03d}" for i in range(len(cols))]
    return {
        "names": names,
        "xyz": xyz,
        "what": {names[i]: what[o] for i, o in enumerate(order)},
        "missing": {k: [board.marker_names[m] for m in v] for k, v in missing.items()},
        "injections": obs.injections,
    }
