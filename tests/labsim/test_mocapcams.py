"""MOCAP line-of-sight: blocked by body primitives and chair boxes, facing rule, scene-driven gaps."""

import numpy as np

from labsim import mocapcams
from labsim.world import TrialWorld


def test_blocking_and_facing():
    cams = np.array([[0.0, -3.0, 1.0], [0.0, 3.0, 1.0], [3.0, 0.0, 1.0]])
    M = np.array([[[0.0, -0.2, 1.0]]])  # marker in front of a torso capsule, facing the first camera
    N = np.array([[[0.0, -1.0, 0.0]]])
    caps = np.array([[[0.0, 0.0, 0.5, 0.0, 0.0, 1.5, 0.15]]])
    none = np.zeros((1, 0, 15))
    vis, n = mocapcams.visibility(M, N, caps, none, np.zeros((0, 15)), cams, min_cameras=1)
    assert n[0, 0] == 1  # front camera only: the back one is behind the torso, the side one is 90° off the normal
    box = np.array([[0.0, -1.5, 1.0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0.3, 0.05, 0.3]])  # a panel in front
    vis, n = mocapcams.visibility(M, N, caps, none, box, cams, min_cameras=1)
    assert n[0, 0] == 0 and not vis[0, 0]


def test_scene_driven_gaps():
    """Arms hanging against the torso (M21 'put hands down') hide medial elbow markers far more than M01."""
    miss = {}
    for m in ("M01", "M21"):
        w = TrialWorld("S2", m, seed=1, seconds=6.0)
        w.trigger(w.rig.exposure_ns(0))
        d = w._mocap_data()
        k = w.marker_names.index("RELBM")
        miss[m] = 1 - d["visible"][d["present"], k].mean()
        assert (d["n_seen"] <= len(w.mocap_cameras)).all()
    assert miss["M21"] > miss["M01"] + 0.2
