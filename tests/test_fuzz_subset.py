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


# --------------------------------------------------------------------------- in-process: the other readers

#: target -> cases; each run in this process (kinlab.__main__.main), seeds cheap enough for the suite
IN_PROCESS = {"groundtruth.evaluate": 6, "tracking.evaluate": 6, "subject.track": 3, "asfamc.sim": 2, "subject.sim": 2}


def _run_cli(args: list[str]) -> tuple[int, str, str]:
    import contextlib
    import io

    from kinlab.__main__ import main

    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = int(exc.code) if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def tracked_seeds(work: Path) -> Path:
    """A small synthetic session (tests/tracker/sessions.py) tracked, where bench/fuzz.py's companions are
    looked up (seeds/sim/S1_M02_T1), with the intact file's evaluate scores (the reference of the check)."""
    sys.path.insert(0, str(REPO / "tests" / "tracker"))
    import sessions

    d = sessions.make(work / "seeds" / "sim" / "S1_M02_T1", T=6)
    code, _, err = _run_cli(["track", d, "--particles", "40", "--no-video", "--json"])
    assert code == 0, err
    code, out, err = _run_cli(["evaluate", d, "--json"])
    assert code == 0, err
    (d.parent / "evaluate_ref.json").write_text(out)
    small = d.parent / "rechunked"
    small.mkdir()
    for n in ("groundtruth.mcap", "tracking.mcap"):
        fuzz._rechunk(d / n, small / n, 1024, "zstd")
    return d


def _seeds_for(name: str, d: Path, work: Path):  # noqa: ANN202
    import shutil

    if name == "groundtruth.evaluate":
        return lambda root: [d / "groundtruth.mcap", d.parent / "rechunked" / "groundtruth.mcap"]
    if name == "tracking.evaluate":
        return lambda root: [d / "tracking.mcap", d.parent / "rechunked" / "tracking.mcap"]
    if name == "subject.track":
        p = work / "seeds" / "trk_subject" / "subject.yaml"
        p.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(d / "subject.yaml", p)
        return lambda root: [p]
    return None  # the target's own seeds (real CMU files of tests/data, the lab's subject file)


@pytest.mark.parametrize("name", list(IN_PROCESS))
def test_fuzz_subset_in_process(name: str, work: Path, tracked_seeds: Path) -> None:
    import hashlib
    import subprocess

    import numpy as np

    t = fuzz.TARGETS[name]
    own = _seeds_for(name, tracked_seeds, work)
    seeds = (own or t.seeds)(work / "seeds")
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([11, sum(map(ord, name))]).spawn(IN_PROCESS[name])]
    outcomes = []
    for i, rng in enumerate(rngs):
        sf = seeds[int(rng.integers(0, len(seeds)))]
        data, what = fuzz.mutate(sf.read_bytes(), rng, t.kind)
        cdir = work / name / f"case{i:03d}"
        cdir.mkdir(parents=True)
        f = cdir / sf.name
        f.write_bytes(data)
        (cdir / ".seed").write_text(str(sf))
        argv = t.argv(f, cdir)
        guarded = [f, *t.guarded(f)]
        before = [hashlib.sha256(g.read_bytes()).hexdigest() for g in guarded]
        code, out, err = _run_cli(argv)  # an unhandled exception fails the test with its traceback
        assert [hashlib.sha256(g.read_bytes()).hexdigest() for g in guarded] == before, f"{what}: input modified"
        assert "Traceback" not in err, f"{what}: {err}"
        if code == 0:
            bad = t.check(subprocess.CompletedProcess(argv, 0, out, err), f) if t.check else None
            assert bad is None, f"{what}: silent wrong result: {bad}"
            outcomes.append("ok")
        else:
            assert code == 2 and any(ln.startswith("kinlab: error:") for ln in err.splitlines()), f"{what}: {err}"
            outcomes.append("clean")
    assert outcomes  # every case reached a verdict
