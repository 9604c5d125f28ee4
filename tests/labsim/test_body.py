"""Subjects, joint tree, markers and true joints."""

import numpy as np
import pytest

from labsim import body
from labsim.errors import LabsimError
from labsim.motions import ScriptedMotion
from labsim.subject import SUBJECT_NAMES, get_subject, load_subject_yaml


def test_default_subjects_thesis_sexes_and_differ():
    subs = [get_subject(n) for n in SUBJECT_NAMES]
    assert SUBJECT_NAMES == ("S1", "S2", "S3", "S4", "S5")
    assert [s.sex for s in subs] == ["male", "male", "female", "male", "female"]  # thesis §6.4.3
    assert len({round(s.height, 3) for s in subs}) == 5
    assert len({round(s.thigh_r, 4) for s in subs}) == 5


def test_unknown_subject():
    with pytest.raises(LabsimError, match="unknown subject 'S9'.*S1"):
        get_subject("S9")


def _pose(name="M05", t=None, subj="S2"):
    s = get_subject(subj)
    m = ScriptedMotion(name, s, np.random.default_rng(0))
    t = np.linspace(0, m.duration_s, 50) if t is None else t
    return s, m.pose(t)


def test_markers_pair_midpoints_are_joints_and_neck_rule():
    s, p = _pose()
    for ms in (body.MARKERS_26, body.MARKERS_28):
        M = body.markers(s, p, ms)
        J = body.joints(s, p, ms)
        ix = {n: i for i, n in enumerate(ms.names)}
        for j, name in enumerate(body.JOINTS):
            if name in ms.pairs:
                a, b = ms.pairs[name]
                assert np.allclose(J[:, j], 0.5 * (M[:, ix[a]] + M[:, ix[b]]))
        # N: mid-point of the shoulder centres, in both sets (C7/STRN straddle the same point)
        assert np.allclose(J[:, 1], 0.5 * (J[:, 2] + J[:, 3]), atol=1e-9)
        # joints are the kinematic centres
        assert np.allclose(J[:, body.JOINTS.index("RE")], p.node("relb"))
        assert np.allclose(J[:, body.JOINTS.index("H")], p.node("headc"))
    assert len(body.MARKERS_26.names) == 26 and len(body.MARKERS_28.names) == 28
    assert len(set(body.MARKERS_26.names)) == 26


def test_bone_lengths_constant_and_markers_on_surface():
    s, p = _pose("M18")
    for a, b, L in (("rsho", "relb", s.upper_arm), ("lkne", "lank", s.shank), ("rhip", "rkne", s.thigh)):
        d = np.linalg.norm(p.node(a) - p.node(b), axis=1)
        assert np.allclose(d, L)
    M = body.markers(s, p)
    k = body.MARKERS_26.names.index("RELBL")
    assert np.allclose(np.linalg.norm(M[:, k] - p.node("relb"), axis=1), s.elbow_r + body.MARKER_RADIUS)


def test_rest_pose_faces_camera_right_side_negative_x():
    s, p = _pose("M01", t=np.array([0.0]))
    J = body.joints(s, p)[0]
    assert J[body.JOINTS.index("RS"), 0] < J[body.JOINTS.index("LS"), 0]
    assert J[0, 2] > J[1, 2] > J[8, 2] > J[10, 2] > J[12, 2] > 0  # head above neck above hips above knees above ankles
    assert abs(J[0, 2] - 0.928 * s.height) < 0.03


def test_yaml_subject(tmp_path):
    p = tmp_path / "p7.yaml"
    p.write_text("name: P7\nsex: female\nheight_m: 1.64\ngirth: 1.1\nlengths: {thigh: 0.41}\n")
    s = load_subject_yaml(p)
    assert s.name == "P7" and s.thigh == 0.41 and s.sex == "female"


@pytest.mark.parametrize(
    "text, msg",
    [
        ("name: X\nsex: male\n", "missing key 'height_m'"),
        ("name: X\nsex: robot\nheight_m: 1.7\n", "sex must be"),
        ("name: X\nsex: male\nheight_m: 7\n", "height_m must be within"),
        ("name: X\nsex: male\nheight_m: 1.7\nlengths: {tail: 0.3}\n", "lengths.tail is not a known field"),
        ("name: X\nsex: male\nheight_m: 1.7\nlengths: {thigh: -0.3}\n", "thigh must be"),
        ("name: X\nsex: male\nheight_m: 1.7\nwings: 2\n", "unknown key 'wings'"),
        ("name: [\n", "not valid YAML"),
        # cut inside the group (bench/fuzz_text.py subject.sim seed 3108: AttributeError, a traceback)
        ("name: X\nsex: male\nheight_m: 1.7\nlengths:\n  th", "lengths must be a mapping of field: metres"),
        ("name: X\nsex: male\nheight_m: 1.7\nradii: [0.1]\n", "radii must be a mapping of field: metres"),
    ],
)
def test_yaml_subject_bad(tmp_path, text, msg):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(LabsimError, match=msg) as e:
        load_subject_yaml(p)
    assert "bad.yaml" in str(e.value)


def test_markers_sit_outside_every_body_primitive():
    """A marker on the skin must not be buried in another primitive (else no MOCAP camera sees it)."""
    s, p = _pose("M01", t=np.array([0.0]))
    bp = body.primitives(s, p)
    M = body.markers(s, p)[0]
    for k, m in enumerate(M):
        for a, b, r in [(c[:3], c[3:6], c[6]) for c in bp.caps[0]]:
            t = np.clip(np.dot(m - a, b - a) / np.dot(b - a, b - a), 0, 1)
            assert np.linalg.norm(m - (a + t * (b - a))) > r + 0.003, body.MARKERS_26.names[k]
        for e in bp.ells[0]:
            R, sx = e[3:12].reshape(3, 3), e[12:15]
            q = (R.T @ (m - e[:3])) / sx
            assert np.linalg.norm(q) > 1.0, body.MARKERS_26.names[k]


def test_subject_record_roundtrip_via_json():
    import json

    from labsim.subject import Subject

    s = get_subject("S5")
    d = json.loads(json.dumps(s.to_dict()))
    for k in ("shirt_rgb", "trousers_rgb", "skin_rgb", "hair_rgb"):
        d[k] = tuple(d[k])
    assert Subject(**d) == s


def test_clothes_widen_what_the_kinect_sees_not_the_markers():
    """Clothed primitives (what the Kinect renders) are the skin ones plus CLOTHING_* scaled by height; the
    markers and joints (MOCAP) do not depend on them, and stay outside the skin body."""
    s, p = _pose("M01", t=np.array([0.0]))
    skin, cl = body.primitives(s, p), body.primitives(s, p, clothed=True)
    sc = s.height / 1.75
    for j, c in enumerate(body.CAPSULES):
        assert np.isclose(cl.caps[0, j, 6] - skin.caps[0, j, 6], sc * body.CLOTHING_CAPS.get(c[2], 0.0))
    assert np.array_equal(cl.caps[..., :6], skin.caps[..., :6]) and np.array_equal(
        cl.ells[..., :12], skin.ells[..., :12]
    )
    assert np.allclose(cl.ells[0, :, 12:] - skin.ells[0, :, 12:], sc * np.asarray(body.CLOTHING_ELLS))
    assert (cl.caps[0, :, 6] >= skin.caps[0, :, 6]).all() and cl.caps[0, :, 6].sum() > skin.caps[0, :, 6].sum()
