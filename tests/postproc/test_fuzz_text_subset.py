"""A fast seeded subset of bench/fuzz_text.py in the test suite: mutated TRC, C3D and board files through
the CLI in-process — every outcome is a clean ``kinlab: error:`` (exit 2) or an exit 0 that the target's
independent check accepts; the mutated file is never modified."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from postproc_helpers import run_cli

BENCH = Path(__file__).resolve().parents[2] / "bench"


@pytest.fixture(scope="module")
def fuzz_text():
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    import fuzz_text as ft

    return ft


@pytest.mark.parametrize("name,n", [("trc.info", 20), ("c3d.info", 15), ("board.print", 15)])
def test_fuzz_subset(fuzz_text, tmp_path: Path, name: str, n: int) -> None:
    import fuzz

    t = fuzz_text.TARGETS[name]
    seeds = t.seeds(tmp_path / "seeds")
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([7, sum(map(ord, name))]).spawn(n)]
    outcomes = []
    for i, rng in enumerate(rngs):
        sf = seeds[int(rng.integers(0, len(seeds)))]
        data = sf.read_bytes()
        data, what = fuzz_text.mutate_text(data, rng) if t.kind == "text" else fuzz.mutate(data, rng, t.kind)
        cdir = tmp_path / f"case{i:03d}"
        cdir.mkdir()
        f = cdir / sf.name
        f.write_bytes(data)
        (cdir / ".seed").write_text(str(sf))
        before = hashlib.sha256(data).hexdigest()
        code, out, err = run_cli(t.argv(f, cdir))  # an unhandled exception fails the test with its traceback
        assert hashlib.sha256(f.read_bytes()).hexdigest() == before, f"{what}: the input was modified"
        assert "Traceback" not in err, f"{what}: {err}"
        if code == 0:
            bad = t.check(subprocess.CompletedProcess([], 0, out, err), f)
            assert bad is None, f"{what}: silent wrong result: {bad}"
            outcomes.append("ok")
        else:
            assert code == 2 and any(ln.startswith("kinlab: error:") for ln in err.splitlines()), f"{what}: {err}"
            outcomes.append("clean")
    assert "clean" in outcomes  # the mutations do reach the readers' checks
