"""Rigid / affine fits: independent path (scipy), coplanar degeneracy, reflections never returned."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.kabsch import affine_lstsq, kabsch, nearest_rotation
from calibration.world import rotation_angle_deg, solve_plain, solve_rigid, solve_virtual


def _planar(rng, n=33):
    P = np.zeros((n, 3))
    P[:, :2] = rng.uniform(-400, 400, size=(n, 2))
    return P + np.array([100.0, -50.0, 2500.0])


def test_kabsch_matches_scipy_align_vectors(rng):
    A = rng.normal(size=(40, 3)) * 300
    R = Rotation.random(random_state=3).as_matrix()
    t = np.array([10.0, -2000.0, 900.0])
    B = A @ R.T + t + rng.normal(0, 0.3, size=A.shape)
    R1, t1 = kabsch(A, B)
    rot, _ = Rotation.align_vectors(B - B.mean(0), A - A.mean(0))  # independent implementation
    assert rotation_angle_deg(R1 @ rot.as_matrix().T) < 1e-6
    assert rotation_angle_deg(R1 @ R.T) < 0.05 and np.linalg.norm(t1 - t) < 0.5  # σ ≈ 0.3 mm / 300 mm / √40


def test_kabsch_on_coplanar_points_is_proper_rotation(rng):
    A = _planar(rng)
    R = Rotation.random(random_state=5).as_matrix()
    B = A @ R.T + 5.0
    R1, t1 = kabsch(A, B)
    assert np.linalg.det(R1) == pytest.approx(1.0)
    assert rotation_angle_deg(R1 @ R.T) < 1e-6


def test_nearest_rotation_fixes_reflection():
    M = np.diag([1.0, 1.0, -1.0])
    R = nearest_rotation(M)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_plain_least_squares_degenerates_on_coplanar_markers(rng):
    """The thesis' reason for virtual markers: one board placement = coplanar markers = rank-deficient matrix."""
    Pc = _planar(rng)
    R = Rotation.from_euler("xyz", [80, 5, -3], degrees=True).as_matrix()
    t = np.array([120.0, -3000.0, 900.0])
    Pw = Pc @ R.T + t + rng.normal(0, 0.3, size=Pc.shape)
    M, _, rank, cond = affine_lstsq(Pc, Pw)
    assert rank == 2 and cond == float("inf")
    assert abs(np.linalg.det(M)) < 1e-6  # not a valid transformation
    plain = solve_plain(Pc, Pw)
    assert plain.degenerate
    n = np.tile([0.0, 0.0, 1.0], (len(Pc), 1))
    virt = solve_virtual(Pc, Pw, n, n @ R.T, offset_mm=200.0)
    assert not virt.degenerate and virt.rank == 3
    assert rotation_angle_deg(virt.R @ R.T) < 0.05 and np.linalg.norm(virt.t - t) < 1.0
    rig = solve_rigid(Pc, Pw)
    assert rotation_angle_deg(rig.R @ R.T) < 0.05


def test_virtual_markers_with_inconsistent_normals_flagged(rng):
    Pc = _planar(rng)
    R = Rotation.random(random_state=9).as_matrix()
    Pw = Pc @ R.T
    n = np.tile([0.0, 0.0, 1.0], (len(Pc), 1))
    wrong = solve_virtual(Pc, Pw, n, -(n @ R.T), offset_mm=200.0)  # normals disagree in sign
    assert wrong.raw_det == pytest.approx(-1.0)  # the least squares returns a reflection (opencv #8614) ...
    assert wrong.degenerate  # ... which is flagged, not passed off as a rotation


def _placements(rng, R, t, cam):
    """Two tilted board placements seen by ``cam``; T_world_camera = (R, t) mm, marker noise 0.2 mm."""
    from calibration.placement import Placement

    g = np.stack(np.meshgrid(np.arange(7) * 40.0, np.arange(5) * 40.0), -1).reshape(-1, 2)
    corners_b = np.hstack([g - g.mean(0), np.zeros((len(g), 1))])
    out = []
    for k, (tilt, pos) in enumerate((([20, -10, 3], [-150.0, 50.0, 1800.0]), ([-15, 25, -4], [200.0, -80.0, 2400.0]))):
        R_cb = Rotation.from_euler("xyz", tilt, degrees=True).as_matrix()
        P_cam = corners_b[::3] @ R_cb.T + pos
        C_cam = corners_b @ R_cb.T + pos
        out.append(
            Placement(
                k, (0, 1), (0, 1), R_cb, np.asarray(pos), 0.1, 0.0, 0.0, 10.0, False,
                tuple(f"M{i}" for i in range(len(P_cam))),
                P_cam, P_cam @ R.T + t + rng.normal(0, 0.2, P_cam.shape),
                R_cb[:, 2], R @ R_cb[:, 2], (), 0, 0.2,
                cam.project(C_cam), "f", C_cam @ R.T + t,
            )
        )  # fmt: skip
    return out


def test_every_solver_has_the_one_signature_and_is_found_by_name(rng):
    """The registry: f(placements, camera, offset_mm) -> Fit named as looked up; the writable ones recover T."""
    from calibration.camera import CameraModel
    from calibration.solvers import METHODS, SOLVERS

    cam = CameraModel(640, 480, 525.0, 525.0, 319.5, 239.5)
    R = Rotation.from_euler("xyz", [95, 3, -20], degrees=True).as_matrix()
    t = np.array([300.0, -2900.0, 1100.0])
    pls = _placements(rng, R, t, cam)
    assert list(SOLVERS) == ["rigid", "virtual_lstsq", "plain_lstsq", "corner_pnp"]
    assert METHODS == ("rigid", "virtual_lstsq", "corner_pnp")
    for name, solve in SOLVERS.items():
        fit = solve(pls, cam, 200.0)
        assert fit.method == name
        assert rotation_angle_deg(fit.R @ R.T) < 0.1 and np.linalg.norm(fit.t - t) < 3.0, name


def test_the_method_option_names_the_registry():
    """``kinlab calibrate extrinsics --method`` offers exactly the writable solvers, in registry order."""
    import typer

    from calibration import cli
    from calibration.solvers import METHODS

    app = typer.Typer()
    cli.register(app)
    cmd = typer.main.get_command(app).commands["calibrate"].commands["extrinsics"]
    (opt,) = [p for p in cmd.params if p.name == "method"]
    assert opt.default == METHODS[0] and opt.help.endswith(": " + " | ".join(METHODS) + ".")
