"""Synthetic trials for the tracker's tests: scripted skeleton states, rendered by render.py."""

from __future__ import annotations

import numpy as np

from tracker import skeleton as sk


def arms_and_step(T: int = 40, tz: float = 2.6) -> np.ndarray:
    """Raise both arms sideways and back, bend the right elbow, sway; (T, 28) states."""
    s = np.sin(np.linspace(0, np.pi, T))
    X = np.repeat(sk.rest_state(tz=tz, ty=0.1)[None], T, axis=0)
    X[:, sk.DOF["rsho_z"]] = 0.35 + 1.3 * s
    X[:, sk.DOF["lsho_z"]] = -0.35 - 1.1 * s
    X[:, sk.DOF["relb_x"]] = -0.15 - 1.0 * s
    X[:, sk.DOF["tx"]] = 0.08 * np.sin(np.linspace(0, 2 * np.pi, T))
    X[:, sk.DOF["rhip_x"]] = -0.5 * s
    X[:, sk.DOF["rknee_x"]] = 0.05 + 0.8 * s
    return X
