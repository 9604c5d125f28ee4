"""CMU ASF/AMC: real files parse and retarget; malformed and mismatching files name file and line."""

import shutil

import numpy as np
import pytest

from labsim import body
from labsim.asfamc import AmcMotion, parse_amc, parse_asf
from labsim.errors import LabsimError
from labsim.subject import get_subject


@pytest.fixture
def cmu(shared_data):
    return shared_data / "cmu"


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
    assert J[0, 2, 0] < J[0, 3, 0]  # right shoulder on -x: facing -y (the Kinect)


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
    with pytest.raises(LabsimError, match=rf"m\.amc:{ln}: bone 'rtibia' has 2 values but s\.asf:{sk.bones['rtibia'].line} declares 1 dof"):
        parse_amc(amc, sk)


def test_asf_given_as_amc(cmu):
    with pytest.raises(LabsimError, match=r"14\.asf:\d+: data before the first frame number"):
        parse_amc(cmu / "14.asf", parse_asf(cmu / "35.asf"))


def test_skeleton_without_needed_bones(cmu, tmp_path):
    asf, amc = _copy(cmu, tmp_path)
    text = asf.read_text().replace("name rhumerus", "name rarm").replace("rclavicle rhumerus", "rclavicle rarm") \
        .replace("rhumerus rradius", "rarm rradius")
    asf.write_text(text)
    with pytest.raises(LabsimError, match="lacks bones needed for retargeting: rhumerus"):
        AmcMotion(asf, amc, get_subject("S1"))
