"""Bone lengths from depth alone (tracker/bodyfit.py) on bodies rendered with known bones (truth
oracle: the tests' own ray caster, render.py), and its refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import render as rd

from tracker import bodyfit
from tracker import skeleton as sk


def _frames(dims, n=2):
    x = sk.rest_state(tz=2.8)
    x[sk.DOF["rsho_z"]], x[sk.DOF["lsho_z"]] = 0.3, -0.3
    out = []
    for _k in range(n):
        P = sk.forward_kinematics(x[None], dims)[0]
        d = rd.render(P, wall_mm=9000)
        d[d >= 9000] = 0
        out.append(d)
    return out


@pytest.mark.parametrize("height,scale", [(1.60, 1.0), (1.80, 1.12)])
def test_fitted_bones_near_the_rendered_ones(height, scale):
    true = sk.default_dims(height)
    L = list(true.lengths)
    for name in ("RS-RE", "LS-LE", "RE-RW", "LE-LW"):  # longer arms than average: the fit must see them
        i = sk.BONE_NAMES.index(name)
        L[i] *= scale
    true = sk.BodyDims(tuple(L), true.suppression)
    got = bodyfit.fit(_frames(true), rd.K, None)
    err = {b: abs(got.length[b] - true.length[b]) / true.length[b] for b in ("N-RS", "RH-RK", "RK-RA", "P-N")}
    arm = (got.length["RS-RE"] + got.length["RE-RW"]) / (true.length["RS-RE"] + true.length["RE-RW"]) - 1
    assert max(err.values()) < 0.15, err
    assert abs(arm) < 0.10, arm
    assert got.notes and "from depth alone" in got.notes[0]


def test_no_standing_body_is_refused():
    empty = [np.zeros((480, 640), np.uint16)] * 3
    with pytest.raises(bodyfit.BodyFitError, match="show a body"):
        bodyfit.fit(empty, rd.K, None, source="x.mcap")
    small = np.zeros((480, 640), np.uint16)
    small[200:260, 300:340] = 2000  # a 0.23 m tall blob
    with pytest.raises(bodyfit.BodyFitError, match="no standing adult"):
        bodyfit.fit([small] * 3, rd.K, None, source="x.mcap")


def test_joint_convention_maps_only_its_groups():
    """The Kinect SDK convention: factor·anatomical + offset on its four groups (both sides alike), every other
    bone unchanged; the anatomical convention is the fit itself; an unknown one is refused by name."""
    d = sk.default_dims(1.75)
    sdk = bodyfit.CONVENTIONS["kinect-sdk"]
    got = bodyfit.in_convention(d, sdk, "kinect-sdk")
    for g in bodyfit.GROUPS:
        f, o = sdk.get(g[0], (1.0, 0.0))
        for b in g:
            assert np.isclose(got.length[b], f * d.length[b] + o), b
    assert got.length["N-H"] > d.length["N-H"] and got.length["P-N"] < d.length["P-N"]
    assert got.length["RE-RW"] == d.length["RE-RW"] and got.length["LK-LA"] == d.length["LK-LA"]
    assert "kinect-sdk" in got.notes[-1] and got.suppression == d.suppression
    assert bodyfit.in_convention(d, bodyfit.CONVENTIONS["anatomical"]) is d
    with pytest.raises(bodyfit.BodyFitError, match="'martian'"):
        bodyfit.dims_from_session(Path("nowhere"), rd.K, None, convention="martian")


def test_standing_start_skips_a_seated_start_not_raised_arms():
    """A trial that starts seated (UTD-MHAD's sit-to-stand: silhouette and mass centre at ~0.8 of their
    later heights) is fitted from where the subject has risen; one that starts standing is fitted from
    its first frames, also when the arms go above the head for a third of it (the silhouette a fifth
    taller, its mass centre hardly)."""
    rise = np.linspace(0.8, 1.0, 6)
    seated_h = np.r_[np.full(8, 1.33), 1.66 * rise, np.full(20, 1.66)]
    seated_c = np.r_[np.full(8, 0.70), 0.90 * rise, np.full(20, 0.90)]
    assert bodyfit.standing_start(seated_h, seated_c) == 8 + int(np.argmax(rise >= 0.95))
    raised_h = np.r_[np.full(20, 1.77), np.full(10, 2.13)]  # 1.77 / 2.13 = 0.83
    raised_c = np.r_[np.full(20, 0.93), np.full(10, 1.04)]  # 0.89
    assert bodyfit.standing_start(raised_h, raised_c) == 0
    assert bodyfit.standing_start(np.full(30, 1.72), np.full(30, 0.93)) == 0
    assert bodyfit.standing_start(np.r_[np.nan, np.nan, seated_h[2:]], np.r_[np.nan, np.nan, seated_c[2:]]) > 0
    assert bodyfit.standing_start(np.full(2, 1.3), np.full(2, 0.7)) == 0  # too few bodies to tell


def _session(folder: Path, frames) -> Path:
    from capture import topics
    from capture.sessionwriter import SessionWriter

    with SessionWriter(folder / "capture.mcap", fsync=False) as w:
        for i, d in enumerate(frames):
            t = 1_000_000_000 + i * 33_333_333
            w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=t, log_time_ns=t, sequence=i)
    return folder


def _img(x, dims):
    d = rd.render(sk.forward_kinematics(x[None], dims)[0], wall_mm=9000)
    d[d >= 9000] = 0
    return d


def _standing():
    x = sk.rest_state(tz=2.8)
    x[sk.DOF["rsho_z"]], x[sk.DOF["lsho_z"]] = 0.3, -0.3
    return x


def test_a_session_that_starts_seated_is_fitted_where_the_subject_stands(tmp_path):
    """Truth oracle: rendered frames of a known body, first crouched (hips and knees bent: a silhouette
    ~0.3 m shorter), then standing. Fitted on the first frames the bones come out short; fitted where
    the subject stands (what dims_from_session does) they are the rendered ones, and the notes say so."""
    true = sk.default_dims(1.75)
    stand = _standing()
    crouch = stand.copy()
    for hip, knee in (("rhip_x", "rknee_x"), ("lhip_x", "lknee_x")):
        crouch[sk.DOF[hip]] = -1.3
        crouch[sk.DOF[knee]] = 2.2
    crouch[sk.DOF["ty"]] += 0.35  # the pelvis lowered onto the bent legs (image down is +y)
    frames = [_img(crouch, true)] * 12 + [_img(stand, true)] * 15
    got = bodyfit.dims_from_session(_session(tmp_path, frames), rd.K, None, convention="anatomical")
    assert any("stands from depth frame" in n for n in got.notes), got.notes
    err = {b: abs(got.length[b] - true.length[b]) / true.length[b] for b in ("N-RS", "RH-RK", "RK-RA", "P-N")}
    assert max(err.values()) < 0.15, err
    first = bodyfit.fit(frames[:10:3], rd.K, None)  # the first frames, as before: a crouched body
    assert first.length["P-N"] + first.length["RH-RK"] < 0.9 * (true.length["P-N"] + true.length["RH-RK"])


def test_arms_raised_for_a_third_of_the_trial_keep_the_standing_start(tmp_path):
    """A protocol trial (M02: arms raised sideways until the hands touch above the head) starts standing
    and raises the arms for 40 % of its frames: the silhouette is then far taller than the body (more
    than 1/0.85 of it: the stature alone would call the start seated), and the fit still uses the
    first frames."""
    true = sk.default_dims(1.75)
    stand = _standing()
    up = stand.copy()
    up[sk.DOF["rsho_z"]], up[sk.DOF["lsho_z"]] = 2.9, -2.9
    frames = [_img(stand, true)] * 15 + [_img(up, true)] * 10
    m_s, m_u = frames[0] > 0, frames[-1] > 0
    h_s, h_u = bodyfit.stature(m_s, frames[0], rd.K), bodyfit.stature(m_u, frames[-1], rd.K)
    assert h_s < 0.85 * h_u, (h_s, h_u)  # the case the rule must survive
    got = bodyfit.dims_from_session(_session(tmp_path, frames), rd.K, None, convention="anatomical")
    assert not any("stands from depth frame" in n for n in got.notes), got.notes
