"""The face on the virtual subject's head: only the head's colour pixels change, depth does not."""

import numpy as np

from labsim.face import face_factor, face_hook
from labsim.world import TrialWorld


def test_face_factor_front_features_only():
    eye, brow, mouth, cheek = (-0.40, -0.9, 0.18), (0.42, -0.9, 0.40), (0.0, -0.85, -0.52), (-0.7, -0.6, -0.2)
    L = np.array([eye, brow, mouth, cheek, (eye[0], 0.9, eye[2])])  # the last: the same spot at the back
    f = face_factor(L)
    assert f[0].max() < 0.2 and f[1].max() < 0.3 and f[2][1] < 0.3 < f[2][0]  # dark eye, brow; red mouth
    assert np.all(f[3] == 1.0) and np.all(f[4] == 1.0)


def test_face_changes_only_head_pixels_and_no_depth():
    w = TrialWorld("S1", "M01", seed=2, seconds=0.2)
    n = w.n_background + 3
    prims = w.body_prims_camera(float(w._motion_time(w.rig.exposure_ns(n))))
    plain = w.rig.frame(n, prims, "trial")
    w.rig._last_n, w.rig.colour.gain = None, None
    face = w.rig.frame(n, prims, "trial", colour_hook=face_hook(prims.ells[0], w.rig.rays))
    assert np.array_equal(plain.depth, face.depth)
    diff = np.abs(plain.rgb.astype(int) - face.rgb.astype(int)).max(axis=2) > 12
    assert 15 < diff.sum() < 800  # eyes, brows, nose, mouth of a head ~35 px wide at 3 m
    v, u = np.nonzero(diff)
    # all within the projected head: centre of the head ellipsoid ± its largest semi-axis
    c = prims.ells[0][:3]
    r = float(prims.ells[0][12:15].max())
    K = w.optics
    uc, vc = K.fx * c[0] / c[2] + K.cx, K.fy * c[1] / c[2] + K.cy
    rad = K.fx * r / c[2] * 1.3 + 3
    assert np.all(np.abs(u - uc) < rad) and np.all(np.abs(v - vc) < rad)
