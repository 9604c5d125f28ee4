"""Fixtures of the dataset room's tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from dataset_helpers import sim_trial


@pytest.fixture(scope="session")
def sim_s1_m02_t1(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`kinlab sim trial` S1 M02 trial 1 (1 s, seed 0, 0.3 s background), simulated once for the room's
    modules that each made the same trial (test_dataset_batch, test_export_sim; ~4.5 s CPU each time).
    Never written to: a module copies it into its own dataset (shutil.copytree) before running stages."""
    return sim_trial(tmp_path_factory.mktemp("sim_once"), "S1_M02_T1", "M02", 1)
