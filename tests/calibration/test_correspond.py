"""Marker correspondence on the thesis layout: shuffled, phantoms, one missing, ambiguity, too few / many."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.board import board_from_dict
from calibration.correspond import match_markers
from calibration.errors import CorrespondenceError
from labsim.board import Board


@pytest.fixture(scope="module")
def board():
    return board_from_dict(Board().to_dict(), "thesis")


def _observe(board, rng, missing=(), phantoms=0, noise=0.3, seed=0):
    L = board.marker_points
    R = Rotation.random(random_state=seed).as_matrix()
    t = rng.uniform(-1000, 1000, 3)
    W = L @ R.T + t + rng.normal(0, noise, size=L.shape)
    keep = [i for i, n in enumerate(board.marker_names) if n not in missing]
    pts = [W[i] for i in keep]
    labels = [board.marker_names[i] for i in keep]
    for _ in range(phantoms):  # near the board, a reflection off the frame or a ghost next to a marker
        k = rng.integers(len(W))
        d = rng.normal(size=3)
        pts.append(W[k] + d / np.linalg.norm(d) * rng.uniform(20, 60))
        labels.append(None)
    order = rng.permutation(len(pts))
    return np.asarray(pts)[order], [labels[o] for o in order], R, t


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_labels_recovered_with_phantom_and_missing(board, rng, seed):
    P, labels, R, t = _observe(board, rng, missing=("R07",), phantoms=2, seed=seed)
    c = match_markers(board.marker_points, board.marker_names, P, asymmetric="A", square_mm=board.square_mm)
    for li, pi in zip(c.layout_index, c.point_index):
        assert labels[pi] == board.marker_names[li]
    assert c.missing == ("R07",)
    assert len(c.extra) == 2
    assert np.degrees(np.arccos((np.trace(c.R @ R.T) - 1) / 2)) < 0.2


def test_asymmetric_marker_missing_is_ambiguous(board, rng):
    P, _, _, _ = _observe(board, rng, missing=("A",))
    with pytest.raises(CorrespondenceError, match="ambiguous.*asymmetric marker 'A' is not seen"):
        match_markers(
            board.marker_points, board.marker_names, P, asymmetric="A", square_mm=board.square_mm, where="placement 1"
        )


def test_too_few_and_too_many(board, rng):
    P, _, _, _ = _observe(board, rng, missing=tuple(f"R{i:02d}" for i in range(1, 11)))
    with pytest.raises(CorrespondenceError, match=r"placement 2: only 23 MOCAP points but the board has 33"):
        match_markers(board.marker_points, board.marker_names, P, asymmetric="A", where="placement 2")
    P, _, _, _ = _observe(board, rng, phantoms=12)
    with pytest.raises(CorrespondenceError, match=r"45 MOCAP points .* clear other reflective objects"):
        match_markers(board.marker_points, board.marker_names, P, asymmetric="A")


def test_wrong_square_size_does_not_fit(board, rng):
    P, _, _, _ = _observe(board, rng)
    wrong = board_from_dict({**Board(square_mm=70.0).to_dict()}, "wrong")
    with pytest.raises(CorrespondenceError, match="do not fit the board layout.*square_mm"):
        match_markers(wrong.marker_points, wrong.marker_names, P, asymmetric="A", square_mm=70.0)
