"""The static scene estimated from a sequence without a background clip (tracker/staticbg.py):
a static object beside a moving person is removed, a person who stands or sits still is not
(synthetic segmented depth with Kinect-like noise, seeded), and ``kinlab track`` on an imported
session reports what it removed."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tracker import staticbg as sb

H, W = 240, 320


def _person(d: np.ndarray, m: np.ndarray, dx: int, z: float, arm: int = 0) -> None:
    """Paint a crude front-facing person (head, torso, legs, right arm held ``arm`` px lower) at
    column offset ``dx`` and depth ``z`` mm into ``d``; ``m`` marks its pixels."""
    parts = [
        (40, 60, 152, 168, z),  # head
        (60, 140, 138, 182, z - 20),  # torso
        (140, 220, 142, 157, z),  # legs
        (140, 220, 163, 178, z),
        (65 + arm, 73 + arm, 182, 215, z - 30),  # right arm, out to the side
        (65, 120, 128, 138, z - 10),  # left arm, hanging
    ]
    for r0, r1, c0, c1, zz in parts:
        d[r0:r1, c0 + dx : c1 + dx] = zz
        m[r0:r1, c0 + dx : c1 + dx] = True


def _sequence(T, person_at, rng, box=True, arm=None):
    """(T, H, W) uint16 segmented depth and (T, H, W) person masks; ``person_at(t)`` -> (dx, z)."""
    D = np.zeros((T, H, W), np.float64)
    M = np.zeros((T, H, W), bool)
    for t in range(T):
        d = D[t]
        if box:  # a chair-like box behind and beside the right leg, joined to it in the image
            d[150:215, 170:215] = 3050.0
        dx, z = person_at(t)
        _person(d, M[t], dx, z, 0 if arm is None else arm(t))
    noise = rng.integers(-1, 2, D.shape) * 13.0  # Kinect-like depth jitter (±½ quantisation step)
    D = np.where(D > 0, D + noise, 0)
    flick = rng.random(D.shape) < 0.02  # segmentation drop-outs
    D[flick] = 0
    return D.astype(np.uint16), M


def _removed(D, segmented=True):
    scene = sb.estimate(D, segmented)
    return scene, np.stack([sb.static_pixels(d, scene) for d in D])


def test_static_object_beside_a_moving_person_is_removed_and_the_person_is_not():
    rng = np.random.default_rng(0)
    T = 40
    D, M = _sequence(T, lambda t: (int(12 * np.sin(2 * np.pi * t / T)), 2800.0 - 4 * t), rng)
    scene, R = _removed(D)
    box = np.zeros((H, W), bool)
    box[150:215, 170:215] = True
    shown = (D > 0) & box[None] & ~M
    assert np.count_nonzero(R & M) == 0  # no pixel of the person, ever
    assert np.count_nonzero(R & shown) >= 0.8 * np.count_nonzero(shown)  # the box, in most frames


def test_person_standing_still_while_an_arm_moves_loses_nothing():
    rng = np.random.default_rng(1)
    T = 40
    D, M = _sequence(T, lambda t: (0, 2800.0), rng, box=False, arm=lambda t: int(30 * abs(np.sin(np.pi * t / 20))))
    _, R = _removed(D)
    assert np.count_nonzero(R) == 0


def test_person_who_sits_still_for_most_of_the_sequence_then_moves_loses_nothing():
    """Still for 70 % of the frames (no motion at all: a still person is not a static object),
    then stepping sideways and toward the camera; a chair stays where it was."""
    rng = np.random.default_rng(2)
    T = 40
    D, M = _sequence(T, lambda t: (0, 2900.0) if t < 28 else (6 * (t - 27), 2900.0 - 15 * (t - 27)), rng)
    _, R = _removed(D)
    assert np.count_nonzero(R & M) == 0


def test_still_person_and_nothing_else_on_unsegmented_depth_loses_nothing():
    rng = np.random.default_rng(3)
    D, M = _sequence(30, lambda t: (0, 2800.0), rng, box=False)
    D = np.where(D > 0, D, 4000).astype(np.uint16)  # a wall behind
    _, R = _removed(D, segmented=False)
    assert np.count_nonzero(R & M) == 0


def test_cleaned_frames_and_counts():
    from capture.records import Frame

    rng = np.random.default_rng(0)
    T = 40
    D, M = _sequence(T, lambda t: (int(12 * np.sin(2 * np.pi * t / T)), 2800.0 - 4 * t), rng)
    frames = [Frame("/depth", t, t, t, "16UC1", D[t], "depth") for t in range(T)]
    scene = sb.from_frames(frames, T, True)
    counts: list[int] = []
    out = list(sb.cleaned(frames, scene, counts))
    assert len(out) == T and len(counts) == T and sum(counts) > 0
    for f, g, k in zip(frames, out, counts, strict=True):
        assert np.count_nonzero((f.image > 0) & (g.image == 0)) == k
        assert np.array_equal(g.image[g.image > 0], f.image[g.image > 0])  # only zeroed, nothing else changed
    assert list(sb.cleaned(frames, None)) == frames
    assert sb.from_frames(frames[:1], 1, True) is None


@pytest.fixture(scope="module")
def box_session(tmp_path_factory):
    """The swaying person beside a box (test above) imported as a segmented PNG folder with joints."""
    import cv2

    tmp = tmp_path_factory.mktemp("box")
    rng = np.random.default_rng(0)
    T = 24
    D, _ = _sequence(T, lambda t: (int(12 * np.sin(2 * np.pi * t / T)), 2800.0 - 4 * t), rng)
    (tmp / "depth").mkdir()
    for i in range(T):
        cv2.imwrite(str(tmp / "depth" / f"{i:04d}.png"), D[i])
    fx = 285.0
    (tmp / "cam.yaml").write_text(f"fx: {fx}\nfy: {fx}\ncx: 160\ncy: 120\nwidth: {W}\nheight: {H}\n")
    out = tmp / "S9_M01_T1"
    r = subprocess.run(
        [sys.executable, "-m", "kinlab", "import", "png", str(tmp / "depth"), "-o", str(out)]
        + ["--intrinsics", str(tmp / "cam.yaml"), "--segmented", "--subject", "S9", "--motion", "M01"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    return out


def test_inputs_estimate_the_static_scene_of_an_imported_session(box_session):
    import yaml

    from tracker import inputs
    from tracker import skeleton as sk

    subj = box_session.parent / "subject.yaml"
    subj.write_text(yaml.safe_dump(sk.default_dims(1.75).to_yaml_doc()))
    inp = inputs.load(box_session, subject=subj, static_background=True)
    assert inp.background is None and inp.segmented and inp.static_scene is not None
    assert inp.static_scene.n_candidates > 0
    assert inputs.load(box_session, subject=subj).static_scene is None  # opt-in


def test_kinlab_track_static_background_reports_what_it_removed(box_session):
    import yaml

    from tracker import skeleton as sk

    subj = box_session.parent / "subject.yaml"
    subj.write_text(yaml.safe_dump(sk.default_dims(1.75).to_yaml_doc()))
    run = [sys.executable, "-m", "kinlab", "track", str(box_session), "--subject", str(subj), "--init", "auto"]
    r = subprocess.run(
        [*run, "--no-video", "--force", "--json", "--static-background"], capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr
    sb_doc = json.loads(r.stdout)["static_background"]
    assert sb_doc["static_pixels"] > 0 and sb_doc["removed_px_mean"] > 0 and sb_doc["frames_with_removal"] > 0
    r = subprocess.run([*run, "--no-video", "--force", "--json"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["static_background"] is None  # opt-in
