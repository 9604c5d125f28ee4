"""CMU ASF/AMC: real files parse and retarget; malformed and mismatching files name file and line."""

import shutil

import numpy as np
import pytest

from labsim import body
from labsim.asfamc import parse_amc, parse_asf
from labsim.errors import LabsimError
from labsim.retarget import AmcMotion
from labsim.subject import get_subject


@pytest.fixture
def cmu(test_data):
    return test_data / "cmu"


def test_real_cmu_retargeted(cmu):
    s = get_subject("S3")
    m = AmcMotion(cmu / "14.asf", cmu / "14_24.amc", s)
    assert m.duration_s == pytest.approx((3702 - 1) / 120.0)
    t = np.linspace(0, 20, 200)
    p = m.pose(t)
    assert np.isfinite(p.P).all()
    # our segment lengths, not CMU's
    assert np.allclose(np.linalg.norm(p.node("rsho") - p.node("relb"), axis=1), s.upper_arm)
    # feet on the floor, head at standing height most of the time
    J = body.joints(s, p)
    assert np.median(J[:, 0, 2]) == pytest.approx(0.928 * s.height, abs=0.08)
    # "direct traffic, wave, point": the wrists go above the shoulders
    assert (J[:, 6, 2] > J[:, 2, 2]).any() or (J[:, 7, 2] > J[:, 3, 2]).any()


def test_walk_moves_and_faces_camera(cmu):
    s = get_subject("S1")
    m = AmcMotion(cmu / "35.asf", cmu / "35_01.amc", s)
    p = m.pose(np.array([0.0, m.duration_s]))
    travel = np.linalg.norm(p.P[1, 0, :2] - p.P[0, 0, :2])
    assert 1.5 < travel < 6.0
    J = body.joints(s, p)
    # facing -y (the Kinect) at the start, turned by the placement (a walk this long goes
    # across the view, see test_cmu_walk_placed_where_the_kinect_sees_it)
    fwd = np.cross(J[0, 3] - J[0, 2], [0.0, 0.0, 1.0])[:2]
    ang = np.degrees(np.arctan2(fwd[0], -fwd[1]))
    assert abs(ang - m.turned_deg) < 20


def _copy(cmu, tmp_path):
    shutil.copy(cmu / "35.asf", tmp_path / "s.asf")
    shutil.copy(cmu / "35_01.amc", tmp_path / "m.amc")
    return tmp_path / "s.asf", tmp_path / "m.amc"


def _edit(path, lineno, new):
    lines = path.read_text().splitlines()
    lines[lineno - 1] = new
    path.write_text("\n".join(lines) + "\n")


def test_malformed_asf_number(cmu, tmp_path):
    asf, _ = _copy(cmu, tmp_path)
    lines = asf.read_text().splitlines()
    ln = next(i for i, l in enumerate(lines, 1) if l.strip().startswith("length 7.41015"))
    _edit(asf, ln, "     length seven")
    with pytest.raises(LabsimError, match=rf"s\.asf:{ln}: expected numbers"):
        parse_asf(asf)


def test_malformed_asf_unclosed(cmu, tmp_path):
    asf, _ = _copy(cmu, tmp_path)
    lines = asf.read_text().splitlines()
    ln = next(i for i, l in enumerate(lines, 1) if l.strip() == "end")
    _edit(asf, ln, "")
    with pytest.raises(LabsimError, match=r"s\.asf:\d+: 'begin' inside a bone"):
        parse_asf(asf)


def test_not_an_asf(tmp_path):
    p = tmp_path / "x.asf"
    p.write_text("hello\n")
    with pytest.raises(LabsimError, match="x.asf: not an ASF skeleton"):
        parse_asf(p)


def test_amc_bone_not_in_asf(cmu, tmp_path):
    asf, amc = _copy(cmu, tmp_path)
    _edit(amc, 6, "tail 1 2 3")
    with pytest.raises(LabsimError, match=r"m\.amc:6: bone 'tail' is not in the skeleton s\.asf"):
        parse_amc(amc, parse_asf(asf))


def test_amc_dof_count_mismatch(cmu, tmp_path):
    asf, amc = _copy(cmu, tmp_path)
    lines = amc.read_text().splitlines()
    ln = next(i for i, l in enumerate(lines, 1) if l.startswith("rtibia"))
    _edit(amc, ln, "rtibia 25.6 1.0")
    sk = parse_asf(asf)
    with pytest.raises(
        LabsimError,
        match=rf"m\.amc:{ln}: bone 'rtibia' has 2 values but s\.asf:{sk.bones['rtibia'].line} declares 1 dof",
    ):
        parse_amc(amc, sk)


def test_asf_given_as_amc(cmu):
    with pytest.raises(LabsimError, match=r"14\.asf:\d+: data before the first frame number"):
        parse_amc(cmu / "14.asf", parse_asf(cmu / "35.asf"))


def test_skeleton_without_needed_bones(cmu, tmp_path):
    asf, amc = _copy(cmu, tmp_path)
    text = (
        asf.read_text()
        .replace("name rhumerus", "name rarm")
        .replace("rclavicle rhumerus", "rclavicle rarm")
        .replace("rhumerus rradius", "rarm rradius")
    )
    asf.write_text(text)
    with pytest.raises(LabsimError, match="lacks bones needed for retargeting: rhumerus"):
        AmcMotion(asf, amc, get_subject("S1"))


def _joints_in_view(m, s, n=120, T_world_camera=None, optics=None):
    """Share of times (n over the clip) at which all 14 joints project inside the Kinect image
    (default optics and camera pose unless given) — an oracle independent of the placement's envelope."""
    from labsim.optics import DEFAULT_T_WORLD_CAMERA, Optics

    T = T_world_camera or DEFAULT_T_WORLD_CAMERA
    J = body.joints(s, m.pose(np.linspace(0.0, m.duration_s, n)))
    R, t = np.asarray(T.R), np.asarray(T.t) / 1000.0
    pc = (J - t) @ R
    opt = optics or Optics()
    uv = opt.project(pc)
    ok = (
        (uv[..., 0] >= 0)
        & (uv[..., 0] < opt.width)
        & (uv[..., 1] >= 0)
        & (uv[..., 1] < opt.height)
        & (pc[..., 2] > 0.8)
    )
    return float(np.mean(ok.all(axis=1)))


def test_cmu_in_place_motion_stays_facing_the_camera_in_view(cmu):
    s = get_subject("S3")
    m = AmcMotion(cmu / "14.asf", cmu / "14_24.amc", s)
    assert m.turned_deg == 0 and m.in_view_share == 1.0
    assert _joints_in_view(m, s) == 1.0


def test_cmu_walk_placed_where_the_kinect_sees_it(cmu):
    # 35_01 walks 3.2 m in 3 s: toward the camera it would leave the full-body view (the old
    # placement: from 3.9 m to 1.2 m); placed as an operator would, it walks across the view
    s = get_subject("S3")
    m = AmcMotion(cmu / "35.asf", cmu / "35_01.amc", s)
    assert 45 <= abs(m.turned_deg) <= 90
    assert 0.6 < m.in_view_share < 1.0  # too long to fit entirely: said, not hidden
    assert _joints_in_view(m, s) >= 0.6


def test_trial_places_the_cmu_path_in_its_own_cameras_view(cmu):
    """A trial whose Kinect stands 1.5 m right of the default pose: the body is placed in THAT camera's view."""
    from labsim.optics import look_at
    from labsim.world import TrialWorld

    T = look_at(np.array([1500.0, -3000.0, 900.0]), np.array([1500.0, 0.0, 950.0]))
    w = TrialWorld("S3", f"amc:{cmu / '14.asf'}:{cmu / '14_24.amc'}", T_world_camera=T)
    s = get_subject("S3")
    assert w.motion.in_view_share == 1.0
    assert _joints_in_view(w.motion, s, T_world_camera=w.T_world_camera, optics=w.optics) == 1.0
    # the placement for the default camera leaves the body outside this camera's image most of the time
    default = AmcMotion(cmu / "14.asf", cmu / "14_24.amc", s)
    assert _joints_in_view(default, s, T_world_camera=T) < 0.5


def test_place_in_view_short_and_long_paths():
    from labsim.viewplacement import body_extent, place_in_view

    s = get_subject("S2")
    W = np.broadcast_to(np.eye(3), (2, len(body.NODES), 3, 3)).copy()
    root = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    env = body_extent(s, W, root)
    short = np.stack([np.zeros(50), np.linspace(0.3, -0.3, 50)], axis=1)
    deg, shift, share = place_in_view(short, env)
    assert deg == 0 and share == 1.0 and np.all(np.abs(shift) < 0.15)
    toward = np.stack([np.zeros(50), np.linspace(1.5, -1.5, 50)], axis=1)  # 3 m toward the Kinect
    deg, shift, share = place_in_view(toward, env)
    assert abs(deg) >= 45 and share > 0.9


def _sim_trial(out, asf, amc):
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "kinlab",
            "sim",
            "trial",
            str(out),
            "--subject",
            "S3",
            "--motion",
            f"amc:{asf}:{amc}",
            "--seconds",
            "0.3",
            "--background",
            "0",
        ],
        capture_output=True,
        text=True,
        cwd=repo,
        timeout=600,
    )


def test_sim_trial_warns_when_the_cmu_path_leaves_the_view_and_records_the_share(cmu, tmp_path):
    import json
    import re

    m = AmcMotion(cmu / "35.asf", cmu / "35_01.amc", get_subject("S3"))  # the placement's own share (independent run)
    r = _sim_trial(tmp_path / "walk", cmu / "35.asf", cmu / "35_01.amc")
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    w = re.search(
        r"kinlab: warning: CMU path 35_01: only (\d+) % of the path keeps the whole body in the Kinect's view;",
        r.stderr,
    )
    assert w is not None, r.stderr
    assert int(w.group(1)) == round(100 * m.in_view_share) < 100
    place = json.loads((tmp_path / "walk" / "truth" / "truth.json").read_text())["motion_placement"]
    assert place["in_view_share"] == pytest.approx(m.in_view_share) and place["turned_deg"] == m.turned_deg
    # a path that fits: no warning, share 1 recorded
    r = _sim_trial(tmp_path / "still", cmu / "14.asf", cmu / "14_24.amc")
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr
    assert (
        json.loads((tmp_path / "still" / "truth" / "truth.json").read_text())["motion_placement"]["in_view_share"]
        == 1.0
    )
