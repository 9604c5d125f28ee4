"""Skeleton model (§6.2): vectorised FK against the 4×4 loop, geometry, limits, subject file."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from tracker import skeleton as sk


def _random_states(rng, n):
    lim = sk.LIMITS.copy()
    lim[0:3] = [(-0.5, 0.5), (-0.5, 0.5), (1.5, 3.5)]
    return rng.uniform(lim[:, 0], lim[:, 1], size=(n, sk.D))


def test_fk_matches_slow_homogeneous_loop(rng):
    dims = sk.default_dims(1.7)
    X = _random_states(rng, 40)
    P = sk.forward_kinematics(X, dims)
    assert P.shape == (40, 19, 3)
    for i in range(40):
        np.testing.assert_allclose(P[i], sk.forward_kinematics_slow(X[i], dims), atol=1e-12)
    np.testing.assert_allclose(sk.forward_kinematics_np(X, dims), P, atol=1e-12)  # numpy path = numba path


def test_fk_keeps_bone_lengths(rng):
    dims = sk.default_dims(1.8)
    P = sk.forward_kinematics(_random_states(rng, 25), dims)
    for b, (_, a, c, _, _) in enumerate(sk.BONES):
        L = np.linalg.norm(P[:, sk.PT[c]] - P[:, sk.PT[a]], axis=1)
        np.testing.assert_allclose(L, dims.lengths[b], rtol=1e-12)


def test_rest_pose_faces_camera():
    dims = sk.default_dims(1.75)
    P = sk.forward_kinematics(sk.rest_state(tz=2.5)[None], dims)[0]
    y = {n: P[sk.PT[n], 1] for n in sk.POINTS}
    assert y["H"] < y["N"] < y["P"] < y["RK"] < y["RA"]  # y points down
    assert P[sk.PT["RS"], 0] < 0 < P[sk.PT["LS"], 0]  # subject's right is the image's left
    assert P[sk.PT["RFt"], 2] < P[sk.PT["RA"], 2]  # feet point toward the camera
    # elbow flexion brings the forearm toward the camera, knee flexion takes the shank back
    x = sk.rest_state()
    x[sk.DOF["relb_x"]] = -1.5
    x[sk.DOF["rknee_x"]] = 1.5
    Q = sk.forward_kinematics(x[None], dims)[0]
    assert Q[sk.PT["RW"], 2] < Q[sk.PT["RE"], 2] - 0.1
    assert Q[sk.PT["RA"], 2] > Q[sk.PT["RK"], 2] + 0.1
    # forward bend of the back brings the neck toward the camera
    x = sk.rest_state()
    x[sk.DOF["back_x"]] = 0.8
    assert sk.forward_kinematics(x[None], dims)[0, sk.PT["N"], 2] < 2.5 - 0.2


def test_eval_joints_are_the_fourteen():
    assert sk.EVAL_JOINTS == ("H", "N", "RS", "LS", "RE", "LE", "RW", "LW", "RH", "LH", "RK", "LK", "RA", "LA")
    assert len(sk.BONES) == 18 and sk.D == 28


def test_reflect_mirrors_back_by_the_overshoot():
    lim = np.array([[0.0, 1.0], [-2.0, 2.0]])
    x = np.array([[1.2, -2.5], [-0.3, 0.5], [5.0, 9.0]])
    y = sk.reflect(x, lim)
    np.testing.assert_allclose(y[0], [0.8, -1.5])
    np.testing.assert_allclose(y[1], [0.3, 0.5])
    assert np.all((y >= lim[:, 0]) & (y <= lim[:, 1]))


def test_bodydims_yaml_round_trip(tmp_path):
    d = sk.default_dims(1.66)
    p = tmp_path / "subject.yaml"
    p.write_text(yaml.safe_dump(d.to_yaml_doc()))
    d2 = sk.BodyDims.from_yaml(p)
    np.testing.assert_allclose(d2.lengths, d.lengths, atol=1e-6)
    np.testing.assert_allclose(d2.suppression, d.suppression, atol=1e-6)
    assert d2.subject == d.subject


def test_reads_postproc_subject_layout(tmp_path):
    """The layout postproc writes: 14 bones with length/spread/n, suppression value/spread/n (mm)."""
    bones = {
        "P-RH": 95,
        "P-LH": 96,
        "P-N": 500,
        "N-H": 230,
        "N-RS": 180,
        "N-LS": 181,
        "RS-RE": 300,
        "RE-RW": 250,
        "LS-LE": 301,
        "LE-LW": 249,
        "RH-RK": 420,
        "RK-RA": 410,
        "LH-LK": 421,
        "LK-LA": 409,
    }
    doc = {
        "kinlab_subject": 1,
        "subject": "S3",
        "units": "mm",
        "joints": list(sk.EVAL_JOINTS),
        "bones": {k: {"length": v, "spread": 2.0, "n": 300} for k, v in bones.items()},
        "depth_suppression": {j: {"value": 40.0, "spread": 1.0, "n": 300} for j in sk.EVAL_JOINTS},
    }
    p = tmp_path / "S3.yaml"
    p.write_text(yaml.safe_dump(doc))
    d = sk.BodyDims.from_yaml(p)
    assert d.subject == "S3"
    assert d.length["RS-RE"] == pytest.approx(0.300)
    assert d.length["RW-RHd"] == sk.DEFAULT_EXTRA["RW-RHd"]
    assert d.suppression[sk.PT["H"]] == pytest.approx(0.040)


def test_absurd_bone_length_names_the_bone(tmp_path):
    d = sk.default_dims().to_yaml_doc()
    d["bones"]["RK-RA"]["length"] = 4100.0  # 4.1 m shank (cm typed as mm)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(sk.SubjectFileError, match=r"RK-RA.*4100 mm"):
        sk.BodyDims.from_yaml(p)


def test_bone_samples_cover_each_bone():
    dims = sk.default_dims()
    s = sk.bone_samples(dims, (6, 7), step=0.05)
    P = sk.forward_kinematics(sk.rest_state()[None], dims)
    pts = sk.sample_points(P, s)
    assert pts.shape == (1, s.bone.size, 3)
    np.testing.assert_allclose(pts[0, 0], P[0, sk.PT["RS"]])
    np.testing.assert_allclose(pts[0, -1], P[0, sk.PT["RW"]])


def test_one_sided_bone_takes_the_other_side_and_says_so(tmp_path):
    d = sk.default_dims().to_yaml_doc()
    d["bones"]["LH-LK"]["length"] = None  # postproc could not measure the left thigh
    d["depth_suppression"]["RE"]["value"] = None
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(d))
    b = sk.BodyDims.from_yaml(p)
    assert b.length["LH-LK"] == b.length["RH-RK"]
    assert any("LH-LK" in n and "RH-RK" in n for n in b.notes) and any("RE" in n for n in b.notes)
    d["bones"]["RH-RK"]["length"] = None  # both sides missing: stop, and say what to do
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(sk.SubjectFileError, match=r"RH-RK has no length.*so was LH-LK.*--subject"):
        sk.BodyDims.from_yaml(p)


def test_subject_file_cut_after_a_section_key_is_refused(tmp_path):
    """A subject.yaml cut right after 'depth_suppression:' (found by bench/fuzz_text.py subject.track):
    the empty section must not silently become the default suppression."""
    text = yaml.safe_dump(sk.default_dims().to_yaml_doc(), sort_keys=False)
    cut = text[: text.index("depth_suppression:") + len("depth_suppression:")] + "\n"
    p = tmp_path / "subject.yaml"
    p.write_text(cut)
    with pytest.raises(sk.SubjectFileError, match=r"'depth_suppression' is present but empty"):
        sk.BodyDims.from_yaml(p)
    full = tmp_path / "full.yaml"
    full.write_text(text)
    sk.BodyDims.from_yaml(full)  # the whole file still reads


def test_subject_file_cut_inside_the_bones_is_said_loudly(tmp_path):
    """A subject.yaml cut inside 'bones' (found by bench/fuzz_text.py subject.track, truncated at byte 816 of
    postproc's file): the last bones and the whole depth_suppression section are gone, which the tracker
    fills in (the other side's bone, the default suppression) — not silently: the warning names what the
    file lacks. A complete file gives no such warning."""
    text = yaml.safe_dump(sk.default_dims().to_yaml_doc(), sort_keys=False)
    cut = text[: text.index("  LK-LA:")]
    p = tmp_path / "subject.yaml"
    p.write_text(cut)
    dims = sk.BodyDims.from_yaml(p)
    w = [x for x in dims.warnings if "lacks" in x]
    assert len(w) == 1 and "bones LK-LA" in w[0] and "depth_suppression section" in w[0], dims.warnings
    assert "kinlab postproc" in w[0]
    doc = yaml.safe_load(text)
    del doc["depth_suppression"]["RW"]
    p.write_text(yaml.safe_dump(doc))
    w = [x for x in sk.BodyDims.from_yaml(p).warnings if "lacks" in x]
    assert len(w) == 1 and "depth_suppression of RW" in w[0], w
    full = tmp_path / "full.yaml"
    full.write_text(text)
    assert not [x for x in sk.BodyDims.from_yaml(full).warnings if "lacks" in x]
