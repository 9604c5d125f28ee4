"""The 22 thesis motions: valid, start at the initial pose, feet on the floor, per-subject/trial variation."""

import numpy as np
import pytest

from labsim import body
from labsim.errors import LabsimError
from labsim.motions import MOTION_NAMES, ScriptedMotion, normalise_motion_name
from labsim.subject import get_subject


def test_table_6_2_has_22_motions():
    assert len(MOTION_NAMES) == 22 and MOTION_NAMES[0] == "M01" and MOTION_NAMES[-1] == "M22"
    assert normalise_motion_name("m2") == normalise_motion_name("M02") == "M02"


def test_the_virtual_lab_motion_titles_are_the_thesis_table():
    """labsim imports third-party libraries only, so it keeps its own copy of Table 6.2's titles;
    the owner is tracker.thesis (the station and the release README use it)."""
    from labsim.motions import MOTION_TITLES
    from tracker.thesis import TABLE_6_2

    assert {f"M{int(k[1:])}": v for k, v in MOTION_TITLES.items()} == TABLE_6_2


@pytest.mark.parametrize("name", MOTION_NAMES)
def test_motion_valid(name):
    s = get_subject("S3")
    m = ScriptedMotion(name, s, np.random.default_rng(1))
    assert 5.0 < m.duration_s < 40.0
    t = np.linspace(0, m.duration_s, 300)
    p = m.pose(t)
    assert np.isfinite(p.P).all()
    J = body.joints(s, p)
    # starts and ends in the initial pose (joint heights as in any other motion's start)
    ref = ScriptedMotion("M01", s, np.random.default_rng(1)).pose(np.array([0.0]))
    j0 = body.joints(s, ref)[0]
    assert np.abs(J[0, :, 2] - j0[:, 2]).max() < 0.03
    assert np.abs(J[-1] - J[0]).max() < 0.03
    # it moves: some joint travels > 15 cm from its start
    assert np.linalg.norm(J - J[:1], axis=2).max() > 0.15
    feet = p.P[:, [body.IDX[n] for n in ("rtoe", "rheel", "ltoe", "lheel")], 2].min(axis=1)
    if name not in ("M14", "M16"):
        assert np.allclose(feet, s.foot_r)
    else:
        assert feet.max() > s.foot_r + 0.03  # airborne at some point
    assert m.needs_chair == (name in ("M20", "M21"))


def test_m02_hands_touch_m01_not():
    s = get_subject("S1")
    d = {}
    for name in ("M01", "M02"):
        m = ScriptedMotion(name, s, np.random.default_rng(0))
        p = m.pose(np.linspace(0, m.duration_s, 800))
        d[name] = np.linalg.norm(p.node("rwri") - p.node("lwri"), axis=1).min()
    assert d["M02"] < 0.12 < d["M01"]


def test_sitting_lands_on_chair_seat():
    s = get_subject("S4")
    m = ScriptedMotion("M20", s, np.random.default_rng(0))
    p = m.pose(np.linspace(0, m.duration_s, 600))
    hip = 0.5 * (p.node("rhip") + p.node("lhip"))
    lowest = hip[:, 2].argmin()
    # thighs rest on the seat (thigh radius above it) and the hips are over the seat
    assert abs(hip[lowest, 2] - s.thigh_r - m.chair["seat_top"]) < 0.03
    assert np.linalg.norm(hip[lowest, :2] - np.array(m.chair["centre"])) < m.chair["seat_d"] / 2


def test_variation_subject_and_trial():
    s1, s2 = get_subject("S1"), get_subject("S2")
    a = ScriptedMotion("M03", s1, np.random.default_rng(0))
    b = ScriptedMotion("M03", s1, np.random.default_rng(1))
    c = ScriptedMotion("M03", s2, np.random.default_rng(0))
    assert a.duration_s != b.duration_s and a.duration_s != c.duration_s
    t = np.linspace(0, 8, 100)
    assert np.abs(a.pose(t).P - b.pose(t).P).max() > 0.02
    a2 = ScriptedMotion("M03", s1, np.random.default_rng(0))
    assert np.array_equal(a.pose(t).P, a2.pose(t).P)


def test_unknown_motion():
    with pytest.raises(LabsimError, match="unknown motion 'M23'"):
        normalise_motion_name("M23")
    with pytest.raises(LabsimError, match="unknown motion 'dance'"):
        ScriptedMotion("dance", get_subject("S1"), np.random.default_rng(0))
