"""One lens projection (calibration/camera.py ``project_points``) for every room.

Oracle: OpenCV's ``cv2.projectPoints`` (an independent implementation of the same plumb-bob
model). Points on or behind the camera plane give NaN in calibration, postproc and tracker alike
(the tracker once clamped z to 1e-6 and returned huge finite pixels there).
"""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from calibration.camera import CameraModel, project_points

K = np.array([[525.0, 0.0, 319.5], [0.0, 526.0, 239.5], [0.0, 0.0, 1.0]])
DIST = np.array([0.21, -0.53, 0.0012, -0.0021, 0.37])


@pytest.mark.parametrize("dist", [None, np.zeros(5), DIST, DIST[:4]])
def test_matches_opencv_in_front_of_the_camera(rng, dist):
    P = np.column_stack([rng.uniform(-1.5, 1.5, 500), rng.uniform(-1.2, 1.2, 500), rng.uniform(0.4, 5.0, 500)])
    d = np.zeros(5) if dist is None else np.r_[dist, np.zeros(5 - len(dist))]
    ref, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, d)
    np.testing.assert_allclose(project_points(P, K, dist), ref.reshape(-1, 2), rtol=1e-12, atol=1e-9)


def test_shape_kept_and_behind_the_camera_is_nan():
    P = np.array([[[0.1, 0.2, 2.0], [0.1, 0.2, 0.0]], [[0.1, 0.2, -2.0], [np.nan, 0.0, 1.0]]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        uv = project_points(P, K, DIST)
    assert uv.shape == (2, 2, 2)
    assert np.isfinite(uv[0, 0]).all() and np.isnan(uv[0, 1]).all() and np.isnan(uv[1, 0]).all()
    assert np.isnan(uv[1, 1]).any()


def test_every_room_uses_the_same_projection():
    from postproc.calib_io import Calibration
    from tracker.detect import project

    P = np.array([[0.3, -0.2, 2.5], [1.0, 0.5, 1.2], [0.2, 0.1, 0.0], [0.2, 0.1, -1.0]])
    cam = CameraModel.from_arrays(K, DIST, 640, 480)
    cal = Calibration(K, DIST, 640, 480, np.eye(3), np.zeros(3))
    a, b, c = cam.project(P), cal.project(P * 1000.0), project(P, K, DIST)
    np.testing.assert_array_equal(np.isnan(a), [[False, False], [False, False], [True, True], [True, True]])
    for x in (b, c):
        np.testing.assert_allclose(x, a, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(a))


def test_tracker_pixels_of_points_behind_the_camera_are_outside():
    from tracker.cues import Observation, _pixels

    depth = np.full((480, 640), 2000, np.uint16)
    obs = Observation(
        depth=depth.astype(float) / 1000.0, m1=np.zeros((480, 640)), step=1, endpoints=np.zeros((5, 3)), K=K, dist=DIST
    )
    pts = np.array([[[0.0, 0.0, 2.0], [0.0, 0.0, -2.0], [0.0, 0.0, 0.0], [5.0, 0.0, 1e-12]]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no NaN-to-int cast warning
        u, v, inside = _pixels(pts, obs)
    assert inside.tolist() == [[True, False, False, False]]
    assert (u[0, 0], v[0, 0]) == (320, 240)
