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
