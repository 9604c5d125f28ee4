"""A fast seeded subset of bench/fuzz.py in the suite: mutated MCAP files and the real .oni through the CLI.

Every outcome must be a clean ``kinlab: error:`` (exit 2) or a result the target's check accepts: no
traceback, no hang, no silent wrong result, no input modified. The long runs (≥ 1000 inputs per target)
are ``python bench/fuzz.py`` (docs/…: figures in the issue's closing note).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

import fuzz  # noqa: E402

SUBSET = {"capture.info": 10, "capture.repair": 6, "oni.record": 4}


def _pattern_seeds(root: Path) -> list[Path]:
    """A small capture of the pattern device (8 frames, lz4): cheap seeds for the suite's subset."""
    d = root / "pattern"
    if not (d / "capture.mcap").is_file():
        cp = fuzz._kinlab(
            ["record", d, "--device", "pattern:frames=8", "--no-status", "--compression", "lz4"], check=False
        )
        assert cp.returncode == 0, cp.stderr[-2000:]
    return [d / "capture.mcap"]


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.mark.parametrize("name", list(SUBSET))
def test_fuzz_subset(name: str, work: Path) -> None:
    t = fuzz.TARGETS[name]
    if name.startswith("capture."):  # the long runs use a virtual-lab trial; the suite a pattern capture
        t = dataclasses.replace(t, seeds=_pattern_seeds)
    elif not t.seeds(work / "seeds"):
        pytest.fail("the real .oni (tests/data/oni/kinect_room_12frames.oni) is missing")
    res = fuzz.fuzz([t], SUBSET[name], seed=0, jobs=1, work=work, progress=False)[name]
    bad = {o: [(e["mutation"], e["note"]) for e in ex] for o, ex in res["examples"].items()}
    assert res["unhandled"] == 0 and res["hang"] == 0 and res["wrong"] == 0 and res["modified"] == 0, bad
    assert res["ok"] + res["clean"] + res["native"] == SUBSET[name]
    if name != "oni.record":
        assert res["native"] == 0, bad
