"""Resampling MOCAP trajectories at Kinect frame times (thesis §6.4.3: "only the frames corresponding
to Kinect frames are extracted" — here interpolated at each Kinect frame's aligned capture time,
not picked as the nearest MOCAP frame).

Interpolation is cubic (4-point Lagrange on the MOCAP samples i-1, i, i+1, i+2 around the
fractional frame) where all four are present, linear where only the two bracketing samples
are, NaN otherwise. Flags say, per Kinect frame and trajectory, whether the bracketing
samples were measured, or whether the value leans on filled samples (the interpolation
spans a gap).
"""

from __future__ import annotations

import numpy as np

FLAG_MEASURED = 0  #: both bracketing samples measured
FLAG_FILLED = 1  #: a bracketing sample was gap-filled
FLAG_MISSING = 2  #: NaN: a bracketing sample is missing or the time is outside the recording


def interpolate(traj: np.ndarray, measured: np.ndarray, fidx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate trajectories at fractional sample indices.

    traj : (T, J, 3) float (NaN missing); measured : (T, J) bool (True = measured, not filled);
    fidx : (F,) fractional indices into traj (0 = first sample).
    Returns (values (F, J, 3), flags (F, J) uint8).
    """
    T, J, _ = traj.shape
    F = fidx.size
    out = np.full((F, J, 3), np.nan)
    flags = np.full((F, J), FLAG_MISSING, dtype=np.uint8)
    i = np.floor(fidx).astype(np.int64)
    u = (fidx - i)[:, None, None]
    inside = (i >= 0) & (i + 1 <= T - 1) | ((i == T - 1) & (u[:, 0, 0] == 0))
    i1 = np.clip(i, 0, T - 1)
    i2 = np.clip(i + 1, 0, T - 1)
    i0 = np.clip(i - 1, 0, T - 1)
    i3 = np.clip(i + 2, 0, T - 1)
    p0, p1, p2, p3 = traj[i0], traj[i1], traj[i2], traj[i3]
    lin = p1 + (p2 - p1) * u
    # Lagrange cubic through (-1, 0, 1, 2)
    w0 = -u * (u - 1) * (u - 2) / 6
    w1 = (u + 1) * (u - 1) * (u - 2) / 2
    w2 = -(u + 1) * u * (u - 2) / 2
    w3 = (u + 1) * u * (u - 1) / 6
    cub = w0 * p0 + w1 * p1 + w2 * p2 + w3 * p3
    ok_lin = np.isfinite(lin).all(axis=2) & inside[:, None]
    ok_cub = ok_lin & np.isfinite(cub).all(axis=2) & ((i - 1) >= 0)[:, None] & ((i + 2) <= T - 1)[:, None]
    out[ok_lin] = lin[ok_lin]
    out[ok_cub] = cub[ok_cub]
    meas = measured[i1] & measured[i2]
    flags[ok_lin] = np.where(meas[ok_lin], FLAG_MEASURED, FLAG_FILLED)
    return out, flags
