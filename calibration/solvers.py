"""The Camera-to-World solvers behind one signature, looked up by name.

Every solver is ``f(placements, camera, offset_mm) -> Fit``: the static placements of a run
(:class:`calibration.placement.Placement`, jointly), the colour camera (:class:`calibration.camera.CameraModel`)
and the displacement of the thesis' virtual markers (mm; only ``virtual_lstsq`` uses it). It returns
``T_world_camera`` (:class:`calibration.world.Fit`, p_world = R p_cam + t, mm) with ``Fit.method`` = its name.
The math of each is in :mod:`calibration.world`.

:data:`SOLVERS` is the registry, in report order; :data:`METHODS` the names whose result may be
written (``kinlab calibrate extrinsics --method``): ``plain_lstsq`` is reported only, to show why the
thesis adds virtual markers (coplanar markers leave its matrix rank-deficient).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from calibration.camera import CameraModel
from calibration.placement import Placement
from calibration.world import Fit, solve_corner_pnp, solve_plain, solve_rigid, solve_virtual

Solver = Callable[[Sequence[Placement], CameraModel, float], Fit]


def _markers(pls: Sequence[Placement]) -> tuple[np.ndarray, np.ndarray]:
    """(Pc, Pw) : (N, 3) mm, the matched markers of every placement in camera and world."""
    return np.vstack([p.P_cam for p in pls]), np.vstack([p.P_world for p in pls])


def rigid(pls: Sequence[Placement], cam: CameraModel, offset_mm: float) -> Fit:
    """Kabsch / Umeyama without scale (det = +1) on the real markers."""
    return solve_rigid(*_markers(pls))


def virtual_lstsq(pls: Sequence[Placement], cam: CameraModel, offset_mm: float) -> Fit:
    """The thesis method: least squares with virtual markers ± ``offset_mm`` along each board normal."""
    Pc, Pw = _markers(pls)
    nc = np.vstack([np.repeat(p.n_cam[None], len(p.P_cam), 0) for p in pls])
    nw = np.vstack([np.repeat(p.n_world[None], len(p.P_cam), 0) for p in pls])
    return solve_virtual(Pc, Pw, nc, nw, offset_mm)


def plain_lstsq(pls: Sequence[Placement], cam: CameraModel, offset_mm: float) -> Fit:
    """The general least squares on the real markers only (degenerate for one placement)."""
    return solve_plain(*_markers(pls))


def corner_pnp(pls: Sequence[Placement], cam: CameraModel, offset_mm: float) -> Fit:
    """One PnP over every placement's corners put into the world, refined from the rigid solution."""
    Pc, Pw = _markers(pls)
    return solve_corner_pnp(
        np.vstack([p.world_corners for p in pls]),
        np.vstack([p.corners for p in pls]),
        cam.K,
        cam.D,
        solve_rigid(Pc, Pw),
    )


#: name -> solver, in report order
SOLVERS: dict[str, Solver] = {
    "rigid": rigid,
    "virtual_lstsq": virtual_lstsq,
    "plain_lstsq": plain_lstsq,
    "corner_pnp": corner_pnp,
}
#: the solvers whose T_world_camera may be written (``--method``)
METHODS: tuple[str, ...] = tuple(name for name in SOLVERS if name != "plain_lstsq")
