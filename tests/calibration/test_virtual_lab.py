"""Virtual-lab truth oracle: the whole pipeline (intrinsics run -> extrinsics run) against labsim's truth/."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from calibration.calibfile import load_calibration
from calibration.world import rotation_angle_deg
from labsim.calibscene import CalibrationWorld
from labsim.optics import RigidTransform
from tests.calibration.conftest import run_cli, write_pngs


def test_intrinsics_from_waved_board(lab):
    d = yaml.safe_load(lab["intrinsics"].read_text())
    K = np.asarray(d["camera_matrix"]["data"]).reshape(3, 3)
    o = lab["optics"]
    assert abs(K[0, 0] / o.fx - 1) < 0.002 and abs(K[1, 1] / o.fy - 1) < 0.002
    assert abs(K[0, 2] - o.cx) < 1.0 and abs(K[1, 2] - o.cy) < 1.0
    assert d["rms_px"] < 0.2
    assert d["k3_estimated"] is False  # the true lens has k3 = 0: k3 stays fixed
    status = {v["status"] for v in d["views"]}
    assert "rejected" in status  # the waving frames are motion-blurred and must be rejected with a reason
    assert all(v["reason"] for v in d["views"] if v["status"] in ("rejected", "dropped"))


def test_k3_freed_when_the_lens_has_it():
    from calibration.board import board_from_dict
    from calibration.intrinsics import calibrate_intrinsics
    from labsim.optics import Optics

    optics = Optics(dist=(0.10, -0.30, 0.0, 0.0, 1.5))
    w = CalibrationWorld("intrinsics", seed=11, views=18, hold_frames=2, move_frames=3, optics=optics)
    r = calibrate_intrinsics(
        ((str(f.frame_index), f.rgb) for f in w.kinect_frames()), board_from_dict(w.board.to_dict(), "b"), sequence=True
    )
    assert r.k3_free and abs(r.camera.dist[4] - 1.5) < 0.3
    assert abs(r.camera.fx / optics.fx - 1) < 0.002


def _run(lab, tmp_path, world: CalibrationWorld):
    sess = tmp_path / "ext"
    write_pngs(world.kinect_frames(), sess)
    world.write_mocap(sess / "mocap.trc")
    world.write_truth(tmp_path / "truth")  # read below by the test only
    out = tmp_path / "calibration.yaml"
    code, stdout, err = run_cli(
        [
            "calibrate",
            "extrinsics",
            sess,
            "--board",
            lab["board"],
            "--intrinsics",
            lab["intrinsics"],
            "-o",
            out,
            "--json",
        ]
    )
    return code, stdout, err, out


def _errors(cal_R, cal_t, cal, truth):
    T = np.asarray(truth["T_world_camera"])
    rot = rotation_angle_deg(cal_R @ T[:3, :3].T)
    trans = float(np.linalg.norm(cal_t - T[:3, 3]))
    # true marker centres reprojected: estimated calibration vs the true camera
    from labsim.optics import Optics

    tr = truth["intrinsics"]
    optics = Optics(tr["fx"], tr["fy"], tr["cx"], tr["cy"], tuple(tr["dist"]))
    Tcw = RigidTransform(T[:3, :3], T[:3, 3]).inverse()
    board = truth["board"]
    h = board["marker_height_mm"]
    L = np.array([[m["x"], m["y"], -h] for m in board["markers"]])
    d = []
    for p in truth["placements"]:
        Twb = np.asarray(p["T_world_board"])
        Pw = L @ Twb[:3, :3].T + Twb[:3, 3]
        true_uv = optics.project(Tcw.apply(Pw))
        est_uv = cal.camera.project((Pw - cal_t) @ cal_R)
        d.append(np.linalg.norm(est_uv - true_uv, axis=1))
    d = np.concatenate(d)
    return rot, trans, float(np.sqrt((d**2).mean()))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_camera_to_world_against_truth(lab, tmp_path, seed):
    world = CalibrationWorld("extrinsics", seed=seed, placements=4, hold_s=0.4, move_s=0.4)
    code, stdout, err, out = _run(lab, tmp_path, world)
    assert code == 0, err
    truth = json.loads((tmp_path / "truth" / "calibration_truth.json").read_text())
    cal = load_calibration(out)
    d = yaml.safe_load(out.read_text())
    for method in ("rigid", "virtual_lstsq", "corner_pnp"):
        M = np.asarray(d["solvers"][method]["T_world_camera"]["matrix"])
        rot, trans, px = _errors(M[:3, :3], M[:3, 3], cal, truth)
        assert rot <= 0.1, (method, rot)
        assert trans <= 2.0, (method, trans)
        assert px <= 1.0, (method, px)
        assert len(d["solvers"][method]["loo_rms_mm"]) == 4
    assert d["method"] == "rigid" and np.allclose(
        cal.R_world_camera, np.asarray(d["solvers"]["rigid"]["T_world_camera"]["matrix"])[:3, :3]
    )
    # what the scene injected is what the report says
    for p, k in zip(d["placements"], range(4)):
        assert p["missing"] == truth["missing_markers"][str(k)]
        assert p["phantoms"] >= 1
    assert len(list((out.parent / "report").glob("placement_*.png"))) == 4


def test_single_placement_plain_least_squares_degenerates(lab, tmp_path):
    """Same data, one placement: the thesis and rigid solvers hold, the plain least squares degenerates."""
    world = CalibrationWorld("extrinsics", seed=4, placements=1, hold_s=0.5)
    code, stdout, err, out = _run(lab, tmp_path, world)
    assert code == 0, err
    d = yaml.safe_load(out.read_text())
    truth = json.loads((tmp_path / "truth" / "calibration_truth.json").read_text())
    cal = load_calibration(out)
    plain = d["solvers"]["plain_lstsq"]
    assert plain["degenerate"] and plain["rank"] == 2 and abs(plain["raw_det"]) < 1e-6
    assert "degenerate" in plain["note"]
    P = np.asarray(plain["T_world_camera"]["matrix"])
    _, trans_plain, _ = _errors(P[:3, :3], P[:3, 3], cal, truth)
    assert trans_plain > 100.0  # the min-norm solution is metres off
    for method in ("rigid", "virtual_lstsq", "corner_pnp"):
        M = np.asarray(d["solvers"][method]["T_world_camera"]["matrix"])
        rot, trans, px = _errors(M[:3, :3], M[:3, 3], cal, truth)
        assert not d["solvers"][method]["degenerate"]
        assert trans < 5.0 and px < 1.5, (method, trans, px)  # one placement: weaker, but sane
    assert any("one placement only" in w for w in d["warnings"])


def test_upside_down_placement_is_turned_by_the_markers(lab, tmp_path):
    """The 8x6 board prints 180°-symmetric: for a board hung upside down the image's upright rule picks the
    wrong corner order; the MOCAP markers (asymmetric marker) must choose the turned pose candidate."""
    from scipy.spatial.transform import Rotation

    base = CalibrationWorld("extrinsics", seed=7, placements=2)
    T0 = base.T_world_camera.compose(base.keys[0])
    T1 = base.T_world_camera.compose(base.keys[1])
    c = np.array([3.5 * 80, 2.5 * 80, 0.0])  # pattern centre, board frame
    Rz = Rotation.from_euler("z", 180, degrees=True).as_matrix()
    R = np.asarray(T1.R) @ Rz  # turned about the board normal through the pattern centre
    t = np.asarray(T1.R) @ c + np.asarray(T1.t) - R @ c
    world = CalibrationWorld("extrinsics", seed=7, placement_poses=[T0, RigidTransform(R, t)], hold_s=0.4, move_s=0.4)
    code, stdout, err, out = _run(lab, tmp_path, world)
    assert code == 0, err
    d = yaml.safe_load(out.read_text())
    assert [p["corner_order_flipped"] for p in d["placements"]] == [False, True]
    truth = json.loads((tmp_path / "truth" / "calibration_truth.json").read_text())
    cal = load_calibration(out)
    rot, trans, px = _errors(cal.R_world_camera, cal.t_world_camera_mm, cal, truth)
    assert rot < 0.1 and trans < 3.0 and px < 1.0
