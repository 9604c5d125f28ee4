"""Frames in which the subject leaves the image: the tracker keeps going and marks them (issue 6)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import render  # noqa: E402
import synth  # noqa: E402

from capture.records import Frame  # noqa: E402
from tracker import inputs, runner  # noqa: E402
from tracker import pf as pfm  # noqa: E402
from tracker import skeleton as sk  # noqa: E402

DIMS = sk.default_dims()


def test_outside_image_and_border_pixels():
    K = render.K
    P = np.array([[0.0, 0.0, 2.0], [2.0, 0.0, 2.0], [0.0, 0.0, -1.0], [-0.5, 0.45, 1.0], [-0.62, 0.0, 1.0]])
    # centre in; 2 m right at 2 m (u = 844) out; behind the camera out; v = 476 in; u = -6 out
    np.testing.assert_array_equal(runner.outside_image(P, K, (480, 640)), [False, True, True, False, True])
    d = np.zeros((480, 640), np.uint16)
    d[200:260, 300:340] = 2000
    assert runner.border_pixels(d) == 0
    d[100:130, 630:640] = 2000  # touches the right border over 30 rows (a 2-pixel band)
    assert runner.border_pixels(d) == 30 * 2
    d[0, :] = 1
    d[-1, 5] = 1
    assert runner.border_pixels(d) == 30 * 2 + 640 + 1  # each border pixel once


def test_subject_walking_out_of_the_image_is_tracked_on_and_marked():
    T = 22
    X = synth.arms_and_step(T)
    X[:, sk.DOF["tx"]] += np.maximum(0, np.arange(T) - 4) * 0.09  # walks right from frame 5, 9 cm/frame
    P = sk.forward_kinematics(X, DIMS)
    frames = [
        Frame(
            "depth",
            100 + t,
            t * 33_333_333,
            t * 33_333_333,
            "16UC1",
            render.render(P[t], noise_mm=2.0, rng=np.random.default_rng(t)),
        )
        for t in range(T)
    ]
    gt = {100 + t: P[t, sk.EVAL_INDEX] for t in range(T)}
    inp = inputs.Inputs(Path("."), render.K, np.zeros(5), DIMS, render.background(), gt, T, "test", "test")
    cfg = pfm.PFConfig(particles=(120, 40, 40, 20, 20, 40, 40, 20, 20))
    res = runner.track(inp, frames, runner.TrackOptions(pf=cfg, seed=1))
    true_out = np.array([runner.outside_image(P[t, sk.EVAL_INDEX], render.K, (480, 640)).any() for t in range(T)])
    assert true_out[-1] and not true_out[:6].any()  # the scene: in view, then a hand leaves the image
    touches = np.array([runner.border_pixels(f.image < 3900) >= runner.BORDER_PX for f in frames])
    # 3: re-initialised from the detections after a collapse (frames 10–11 with seed 1 and these
    # small particle counts) — possible since the detector identifies the five parts on its own
    assert set(np.unique(res.status)) <= {0, 3, 4}
    assert (res.status[touches] == 4).all()  # the body touches the image border: marked
    assert (res.status[true_out] == 4).all()  # every frame with a joint outside the image is marked
    calm = ~(touches | true_out)
    calm[6:] = False  # before the walk has carried it near the border: in view, not marked
    assert calm.sum() >= 4 and (res.status[calm] == 0).all()
    assert np.isfinite(res.joints).all()  # and tracked on (an estimate in every frame)
    assert res.out_of_view.shape == (T, 14)
    assert res.out_of_view[res.status == 0].sum() == 0


def test_view_window_is_the_part_with_depth():
    d = np.zeros((480, 640), np.uint16)
    d[41:478, 15:601] = 3000  # the Kinect's registered depth: no data in bands along the edges
    w = runner.view_window(d)
    assert w == (41, 477, 15, 600)
    fg = np.zeros_like(d)
    fg[200:240, 590:601] = 2000  # the body reaches the right edge of the window, not of the image
    assert runner.border_pixels(fg) == 0 and runner.border_pixels(fg, w) == 40 * 2
    P = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 2.0]])
    P[1, 0] = (605 - render.K[0, 2]) / render.K[0, 0] * 2.0  # column 605: in the image, outside the window
    np.testing.assert_array_equal(runner.outside_image(P, render.K, (480, 640), w), [False, True])
    assert runner.view_window(np.zeros((4, 5))) == (0, 3, 0, 4)
