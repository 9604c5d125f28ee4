"""Shared fixtures: where the real third-party data lives, seeded RNGs.

Real third-party files live in two places:

- ``tests/data/`` (fixture ``test_data``): carried in the repository, licence allows it
  (``tests/data/SOURCES.md``: origin, licence, sha256). Tests use these.
- ``../shared/data/`` (fixture ``shared_file``; or ``KINLAB_SHARED_DATA``): the lab's folder,
  only for files the repository may not carry (``UNCARRIED``). Absent, such a test skips with
  the licence reason; under ``CI=true`` (or ``KINLAB_REQUIRE_SHARED_DATA=1``) it fails instead,
  because there the folder is expected (``KINLAB_REQUIRE_SHARED_DATA=0`` opts out).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
TEST_DATA = REPO / "tests" / "data"

# files of ../shared/data a test reads but the repository may not carry: why not
UNCARRIED = {
    "oni/empty_no_frames.oni": "no licence stated by its origin (bloyot/Kinect-Gesture-Recognition)",
    "utd_mhad/": "UTD-MHAD: research use only, no redistribution licence",
}


def _shared_data_dir() -> Path:
    env = os.environ.get("KINLAB_SHARED_DATA")
    if env:
        return Path(env)
    return REPO.parent / "shared" / "data"


def _shared_data_required() -> bool:
    """Whether an absent ../shared/data is a failure (CI) rather than a skip (a user's clone)."""
    flag = os.environ.get("KINLAB_REQUIRE_SHARED_DATA")
    if flag is not None:
        return flag.strip().lower() in ("1", "true", "yes")
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


def _missing_shared(path: Path, why: str) -> None:
    msg = (
        f"not carried in tests/data ({why}) and {path} is absent (set KINLAB_SHARED_DATA to the lab's real data folder)"
    )
    if _shared_data_required():
        pytest.fail(f"CI expects the real data folder {_shared_data_dir()}: {msg}", pytrace=False)
    pytest.skip(msg)


@pytest.fixture(scope="session")
def test_data() -> Path:
    """The real third-party files carried in the repository (tests/data, see its SOURCES.md)."""
    return TEST_DATA


@pytest.fixture(scope="session")
def shared_file():
    """``shared_file("oni/empty_no_frames.oni") -> Path`` in ../shared/data, for a file listed in
    ``UNCARRIED``; skips with the licence reason if absent (fails under CI)."""

    def get(rel: str) -> Path:
        why = next((w for k, w in UNCARRIED.items() if rel == k or (k.endswith("/") and rel.startswith(k))), None)
        if why is None:
            raise AssertionError(
                f"{rel}: not listed in tests/conftest.py UNCARRIED; carry it in tests/data "
                "if its licence allows (tests/data/SOURCES.md), else list it with the reason"
            )
        p = _shared_data_dir() / rel
        if not p.exists():
            _missing_shared(p, why)
        return p

    return get


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The read-only real data folder (../shared/data), for data the repository may not carry.

    Prefer ``test_data`` (carried) or ``shared_file`` (names the licence reason). Skips if the
    folder is absent (fails under CI)."""
    d = _shared_data_dir()
    if not d.is_dir():
        _missing_shared(d, "not every file there may be redistributed")
    return d


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def cut_copy(tmp_path: Path):
    """``cut_copy(trial, parts=50) -> session``: a copy of a trial folder (its ``mocap.trc``) whose
    ``capture.mcap`` is cut to its first 1/``parts`` of bytes — the header and the first records,
    as a recorder killed early or a copy cut short leaves it."""
    import shutil

    def make(trial: Path, parts: int = 50) -> Path:
        s = tmp_path / trial.name
        s.mkdir()
        shutil.copy(trial / "mocap.trc", s / "mocap.trc")
        data = (trial / "capture.mcap").read_bytes()
        (s / "capture.mcap").write_bytes(data[: len(data) // parts])
        return s

    return make
