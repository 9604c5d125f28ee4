"""Ray casting: the bbox-windowed numba kernel agrees with the brute-force numpy oracle; planes and boxes exact."""

import numpy as np

from labsim import body, raycast, scene
from labsim.motions import ScriptedMotion
from labsim.optics import DEFAULT_T_WORLD_CAMERA, Optics
from labsim.subject import get_subject


def _small():
    o = Optics(fx=131.2, fy=131.3, cx=79.6, cy=60.5, width=160, height=120)
    return o, o.rays()


def _buffers(o):
    return (
        np.full((o.height, o.width), np.inf, np.float32),
        np.full((o.height, o.width), -1, np.int16),
        np.zeros((o.height, o.width, 3), np.float32),
    )


def test_body_matches_oracle():
    o, rays = _small()
    s = get_subject("S5")
    m = ScriptedMotion("M18", s, np.random.default_rng(3))
    for t in (0.0, 3.0, 6.5):
        bp = body.primitives(s, m.pose(np.array([t])))
        caps, ells = scene.to_camera(DEFAULT_T_WORLD_CAMERA, caps=bp.caps[0], ells=bp.ells[0])
        p = raycast.CamPrims(
            caps,
            bp.cap_mat.astype(np.int32),
            ells,
            bp.ell_mat.astype(np.int32),
            np.zeros((0, 15)),
            np.zeros(0, np.int32),
            np.zeros((0, 4)),
            np.zeros(0, np.int32),
        )
        z, mat, nrm = _buffers(o)
        raycast.render(rays, o, p, z, mat, nrm)
        slow = raycast.render_slow(rays, p)
        assert np.array_equal(np.isfinite(z), np.isfinite(slow))
        f = np.isfinite(slow)
        assert f.sum() > 200
        assert np.abs(z[f] - slow[f]).max() < 1e-4
        assert np.allclose(np.linalg.norm(nrm[f], axis=1), 1.0, atol=1e-3)


def test_plane_and_box_exact():
    o, rays = _small()
    # wall 3 m in front, a 1 m cube centred 2 m away
    p = raycast.CamPrims(
        np.zeros((0, 7)),
        np.zeros(0, np.int32),
        np.zeros((0, 15)),
        np.zeros(0, np.int32),
        np.array([[0, 0, 2.0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0.5, 0.5, 0.5]]),
        np.array([1], np.int32),
        np.array([[0, 0, 1.0, 3.0]]),
        np.array([2], np.int32),
    )
    z, mat, nrm = _buffers(o)
    raycast.render(rays, o, p, z, mat, nrm)
    assert z[60, 80] == np.float32(1.5) and mat[60, 80] == 1
    assert np.allclose(nrm[60, 80], [0, 0, -1])
    assert z[2, 2] == np.float32(3.0) and mat[2, 2] == 2
