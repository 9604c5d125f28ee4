"""One static board placement of an extrinsics run: what the Camera-to-World solvers work on.

:func:`calibration.extrinsics.calibrate_extrinsics` pairs each static placement seen in the colour
frames with the one in the MOCAP export and fills a :class:`Placement`; every solver of
:mod:`calibration.solvers` takes a list of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Placement:
    """One static placement, as used by the solvers.

    frames : (first, last+1) colour frame indices; mocap_samples : (first, last+1).
    R_cb, t_cb : chosen T_camera_board (mm). pose_rms_px, sigma_rot_deg, sigma_t_mm : pose quality.
    ippe_ratio : IPPE reprojection error of the other solution / the chosen one (≫ 1: unambiguous; < 1: the
        markers chose the solution with the larger image error).
    flipped : the corner order was turned 180° (symmetric board) to agree with the markers.
    names : (Q,) matched marker names; P_cam, P_world : (Q, 3) mm; n_world, n_cam : (3,) board normals.
    missing : marker names not seen by the MOCAP; phantoms : number of unmatched MOCAP points; corr_rms_mm.
    corners : (N, 2) mean detected corners (in the chosen order); label : label of the middle frame.
    world_corners : (N, 3) the same corners in the world, through the MOCAP-fitted board pose, mm.
    """

    index: int
    frames: tuple[int, int]
    mocap_samples: tuple[int, int]
    R_cb: np.ndarray
    t_cb: np.ndarray
    pose_rms_px: float
    sigma_rot_deg: float
    sigma_t_mm: float
    ippe_ratio: float
    flipped: bool
    names: tuple[str, ...]
    P_cam: np.ndarray
    P_world: np.ndarray
    n_cam: np.ndarray
    n_world: np.ndarray
    missing: tuple[str, ...]
    phantoms: int
    corr_rms_mm: float
    corners: np.ndarray
    label: str
    world_corners: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
