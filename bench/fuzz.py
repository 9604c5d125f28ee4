"""Seeded mutation fuzzer of kinlab's readers, through the CLI (issue 11, item 6).

Each target makes valid seed inputs (real sessions of the virtual lab, the real .oni), mutates one
file per case (truncation, bit flips, zeroed regions, byte insertions, overwritten bytes; biased
toward the file's head and tail, where the structure lives) and runs ``.venv/bin/kinlab …`` on it
in a subprocess. Outcomes:

  ok          exit 0 and the target's correctness check passed (or the target has none)
  clean       exit 2 with ``kinlab: error:`` and no traceback
  wrong       exit 0 but the check found a silent wrong result
  unhandled   a traceback on stderr, or an exit code other than 0/2
  hang        no exit within the target's timeout (killed)
  native      killed by a signal (a crash of native code: the OpenNI2 runtime, a codec)
  contained   (counted among clean) the error says kinlab caught a native crash in its child process
  modified    the mutated input (or a companion file) changed on disk (counted beside the outcome)

    .venv/bin/python bench/fuzz.py --targets capture.info,capture.repair --n 1000 --seed 0 --jobs 2

Text targets (TRC, C3D, YAML, ASF/AMC) live in ``bench/fuzz_text.py`` (same :class:`Target` shape),
merged into :data:`TARGETS` when that file exists. The seeds may read the virtual lab's ``truth/``
(to build an ideal calibration): this is a benchmark, not a stage.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
KINLAB = REPO / ".venv" / "bin" / "kinlab"
if not KINLAB.exists():  # a venv elsewhere: the console script beside this interpreter
    KINLAB = Path(sys.executable).with_name("kinlab")
OUTCOMES = ("ok", "clean", "wrong", "unhandled", "hang", "native")
CONTAINED = "runtime crashed (SIG"  #: in a clean error: a native crash that kinlab caught in a child process


@dataclass(frozen=True)
class Target:
    """One reader reached through one CLI command."""

    name: str
    #: makes (once) and returns the valid input files in a work dir; each case mutates one of them
    seeds: Callable[[Path], list[Path]]
    #: (mutated file, work dir) -> kinlab argv (without "kinlab"); may place companion files beside the file
    argv: Callable[[Path, Path], list[str]]
    kind: str = "binary"  #: "binary" or "text"
    #: exit-0 correctness check: (completed process, mutated file) -> None if right, else what is wrong
    check: Callable[[subprocess.CompletedProcess, Path], str | None] | None = None
    timeout_s: float = 120.0
    #: files beside the mutated one whose sha256 must not change (companions placed by argv)
    guarded: Callable[[Path], list[Path]] = field(default=lambda p: [])


# --------------------------------------------------------------------------- mutations


def mutate(data: bytes, rng: np.random.Generator, kind: str = "binary") -> tuple[bytes, str]:
    """One random mutation of ``data``; returns (mutated bytes, description)."""
    if kind == "text":  # line-, number- and encoding-level mutations (bench/fuzz_text.py)
        from fuzz_text import mutate_text

        return mutate_text(data, rng)
    n = len(data)
    if n == 0:
        return bytes(rng.integers(0, 256, 16, dtype=np.uint8)), "random 16 bytes"

    def pos() -> int:  # a third uniform, a third in the head, a third in the tail (headers, summary, footer)
        r = rng.random()
        if r < 1 / 3:
            return int(rng.integers(0, n))
        if r < 2 / 3:
            return int(rng.integers(0, min(n, 4096)))
        return int(rng.integers(max(0, n - 8192), n))

    op = rng.choice(
        ["truncate", "flip", "flips", "zero", "insert", "overwrite", "delete"],
        p=[0.15, 0.2, 0.15, 0.15, 0.1, 0.15, 0.1],
    )
    b = bytearray(data)
    if op == "truncate":
        cut = int(rng.integers(0, n)) if rng.random() < 0.5 else pos()
        return bytes(b[:cut]), f"truncate at {cut}"
    if op == "flip":
        p = pos()
        bit = int(rng.integers(0, 8))
        b[p] ^= 1 << bit
        return bytes(b), f"flip bit {bit} at {p}"
    if op == "flips":
        ps = [pos() for _ in range(int(rng.integers(2, 9)))]
        for p in ps:
            b[p] ^= int(rng.integers(1, 256))
        return bytes(b), f"flip bytes at {ps}"
    if op == "zero":
        p, k = pos(), int(rng.choice([1, 4, 8, 64, 512, 4096, 65536]))
        b[p : p + k] = bytes(len(b[p : p + k]))
        return bytes(b), f"zero {k} bytes at {p}"
    if op == "insert":
        p, k = pos(), int(rng.integers(1, 17))
        b[p:p] = bytes(rng.integers(0, 256, k, dtype=np.uint8))
        return bytes(b), f"insert {k} bytes at {p}"
    if op == "delete":
        p, k = pos(), int(rng.integers(1, 65))
        del b[p : p + k]
        return bytes(b), f"delete {k} bytes at {p}"
    p, k = pos(), int(rng.integers(1, 9))  # overwrite with extreme integers
    val = rng.choice([b"\xff" * 8, b"\x7f" + b"\xff" * 7, b"\x00" * 7 + b"\x80", bytes(8)])
    b[p : p + k] = val[:k]
    return bytes(b), f"overwrite {k} bytes at {p} with {val[:k].hex()}"


# --------------------------------------------------------------------------- running


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""


def run_case(t: Target, seed_file: Path, case_dir: Path, rng: np.random.Generator) -> dict:
    """Mutate ``seed_file`` into ``case_dir`` and run the target on it; returns the case record."""
    case_dir.mkdir(parents=True, exist_ok=True)
    data, what = mutate(seed_file.read_bytes(), rng, t.kind)
    f = case_dir / seed_file.name
    f.write_bytes(data)
    (case_dir / ".seed").write_text(str(seed_file))
    argv = t.argv(f, case_dir)
    guarded = [f, *t.guarded(f)]
    before = {str(g): _sha(g) for g in guarded}
    env = dict(os.environ, PYTHONPATH=str(REPO), COLUMNS="200", TERM="dumb")
    env.pop("KINLAB_DEBUG", None)
    t0 = time.perf_counter()
    try:
        cp = subprocess.run(
            [str(KINLAB), *argv],
            cwd=case_dir,
            env=env,
            capture_output=True,
            text=True,
            errors="replace",
            timeout=t.timeout_s,
        )
        rc, err = cp.returncode, cp.stderr
        hung = False
    except subprocess.TimeoutExpired as exc:
        cp, rc, hung = None, None, True
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
    wall = time.perf_counter() - t0
    modified = [g for g, h in before.items() if _sha(Path(g)) != h]
    note = ""
    if hung:
        outcome = "hang"
    elif rc < 0:
        outcome = "native"
        note = f"signal {-rc}"
    elif "Traceback (most recent call last)" in err or rc not in (0, 2):
        outcome = "unhandled"
        note = err.strip().splitlines()[-1][:300] if err.strip() else f"exit {rc}"
    elif rc == 2:
        outcome = "clean" if "kinlab: error:" in err else "unhandled"
        note = next((ln for ln in err.splitlines() if "kinlab: error:" in ln), err[-300:])[:300]
    else:
        bad = t.check(cp, f) if t.check is not None else None
        outcome = "wrong" if bad else "ok"
        note = bad or ""
    return {
        "target": t.name,
        "seed": seed_file.name,
        "mutation": what,
        "outcome": outcome,
        "rc": rc,
        "modified": modified,
        "note": note,
        "wall_s": round(wall, 2),
        "argv": argv,
    }


def fuzz(
    targets: list[Target],
    n: int,
    seed: int,
    jobs: int,
    work: Path,
    keep: bool = False,
    log: Path | None = None,
    progress: bool = True,
) -> dict[str, dict]:
    """Run ``n`` cases per target; returns {target: {outcome counts, inputs, modified, examples}}."""
    results: dict[str, dict] = {}
    for ti, t in enumerate(targets):
        tdir = work / t.name
        seeds = t.seeds(work / "seeds")
        if not seeds:
            raise SystemExit(f"fuzz: target {t.name} has no seed inputs")
        ss = np.random.SeedSequence([seed, ti, sum(map(ord, t.name))])
        rngs = [np.random.default_rng(s) for s in ss.spawn(n)]

        def one(i: int, t=t, seeds=seeds, rngs=rngs, tdir=tdir) -> dict:
            rng = rngs[i]
            sf = seeds[int(rng.integers(0, len(seeds)))]
            cdir = tdir / f"case{i:05d}"
            try:
                return run_case(t, sf, cdir, rng)
            finally:
                if not keep:
                    shutil.rmtree(cdir, ignore_errors=True)

        counts: Counter = Counter()
        examples: dict[str, list] = {}
        n_mod = 0
        n_contained = 0  # clean errors that say a native crash (in a child of kinlab) was contained
        t0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            for k, rec in enumerate(pool.map(one, range(n)), 1):
                counts[rec["outcome"]] += 1
                n_mod += bool(rec["modified"])
                n_contained += rec["outcome"] == "clean" and CONTAINED in str(rec["note"])
                if rec["outcome"] not in ("ok", "clean") or rec["modified"]:
                    examples.setdefault(rec["outcome"], []).append(rec)
                if log is not None:
                    with open(log, "a") as fh:
                        fh.write(json.dumps(rec) + "\n")
                if progress and (k % 25 == 0 or k == n):
                    el = time.perf_counter() - t0
                    print(
                        f"  {t.name}: {k}/{n} ({el:.0f} s, ETA {el / k * (n - k):.0f} s) "
                        + " ".join(f"{o} {counts[o]}" for o in OUTCOMES if counts[o]),
                        file=sys.stderr,
                    )
        results[t.name] = {
            "inputs": n,
            **{o: counts[o] for o in OUTCOMES},
            "modified": n_mod,
            "contained": n_contained,
            "wall_s": round(time.perf_counter() - t0, 1),
            "examples": examples,
        }
    return results


def machine() -> str:
    load = os.getloadavg()
    return (
        f"{platform.node()} {platform.machine()}, {os.cpu_count()} cores, load "
        f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, Python {platform.python_version()}"
    )


def format_table(res: dict[str, dict]) -> str:
    head = (
        f"{'target':<22}{'inputs':>7}{'ok':>6}{'clean':>7}{'wrong':>7}{'unhandled':>10}{'hang':>6}{'native':>8}"
        f"{'modified':>9}{'contained':>10}{'wall s':>8}{'cpu s':>8}"
    )
    lines = [head]
    for name, r in res.items():
        lines.append(
            f"{name:<22}{r['inputs']:>7}{r['ok']:>6}{r['clean']:>7}{r['wrong']:>7}{r['unhandled']:>10}"
            f"{r['hang']:>6}{r['native']:>8}{r['modified']:>9}{r.get('contained', 0):>10}{r['wall_s']:>8}"
            f"{r.get('cpu_s', '-'):>8}"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------------- the targets

TARGETS: dict[str, Target] = {}


def _register(t: Target) -> Target:
    TARGETS[t.name] = t
    return t


def _kinlab(argv: list[str], cwd: Path | None = None, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    cp = subprocess.run([str(KINLAB), *map(str, argv)], cwd=cwd, env=env, capture_output=True, text=True)
    if check and cp.returncode != 0:
        raise SystemExit(f"fuzz: seed command kinlab {' '.join(map(str, argv))} failed:\n{cp.stderr[-3000:]}")
    return cp


def _ideal_calibration(truth_json: Path, out: Path) -> None:
    import yaml

    t = json.loads(truth_json.read_text())
    i = t["intrinsics"]
    out.write_text(
        yaml.safe_dump(
            {
                "camera_info": {
                    "image_width": i["width"],
                    "image_height": i["height"],
                    "camera_matrix": {"data": [i["fx"], 0, i["cx"], 0, i["fy"], i["cy"], 0, 0, 1]},
                    "distortion_coefficients": {"data": i["dist_k1_k2_p1_p2_k3"]},
                },
                "T_world_camera": {"matrix": np.array(t["T_world_camera_mm"]).tolist()},
            }
        )
    )


def _rechunk(src: Path, dst: Path, chunk_size: int, compression: str) -> None:
    """The same records as ``src`` in a file with small chunks (more structure per byte to hit)."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    with open(src, "rb") as fh, open(dst, "wb") as out:
        r = make_reader(fh)
        s = r.get_summary()
        w = Writer(out, chunk_size=chunk_size, compression=comp)
        w.start(profile="ros2", library="kinlab fuzz seed")
        smap = {sid: w.register_schema(sc.name, sc.encoding, sc.data) for sid, sc in s.schemas.items()}
        cmap = {
            cid: w.register_channel(ch.topic, ch.message_encoding, smap.get(ch.schema_id, 0), dict(ch.metadata))
            for cid, ch in s.channels.items()
        }
        for m in r.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        for _sc, ch, m in r.iter_messages(log_time_order=False):
            w.add_message(cmap[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()


def _sim_seeds(root: Path) -> dict[str, Path]:
    """A short virtual-lab trial (0.4 s + 0.1 s background), postproc-ed and tracked: the MCAP seeds."""
    d = root / "sim" / "S1_M02_T1"
    done = d / ".fuzz_seed_done"
    if not done.exists():
        shutil.rmtree(d, ignore_errors=True)
        d.parent.mkdir(parents=True, exist_ok=True)
        _kinlab(["sim", "trial", d, "--seconds", "0.4", "--background", "0.1", "--seed", "0"])
        _ideal_calibration(d / "truth" / "truth.json", d / "calibration.yaml")
        _kinlab(["postproc", d, "--calibration", d / "calibration.yaml"])
        _kinlab(["track", d, "--calibration", d / "calibration.yaml", "--no-video", "--json"])
        small = root / "sim" / "rechunked"
        small.mkdir(exist_ok=True)
        _rechunk(d / "capture.mcap", small / "capture.mcap", 256 * 1024, "lz4")
        for name in ("groundtruth.mcap", "tracking.mcap"):
            _rechunk(d / name, small / name, 16 * 1024, "zstd")
        done.write_text("ok")
    return {"dir": d, "small": root / "sim" / "rechunked"}


def _facts(path: Path) -> dict:
    """Independent slow path: the mcap library itself, CRCs checked, every message (topic, log time, sequence,
    sha of data)."""
    from mcap.reader import make_reader

    out = {"ok": True, "messages": set(), "count": Counter()}
    try:
        with open(path, "rb") as fh:
            r = make_reader(fh, validate_crcs=True)
            for _sc, ch, m in r.iter_messages(log_time_order=False):
                out["messages"].add((ch.topic, m.log_time, m.sequence, hashlib.sha1(m.data).hexdigest()))
                out["count"][ch.topic] += 1
    except Exception as exc:  # noqa: BLE001 — the oracle's own verdict
        out["ok"] = False
        out["error"] = f"{type(exc).__name__}: {exc}"
    return out


_SEED_FACTS: dict[str, dict] = {}


def _seed_facts(seed_file: Path) -> dict:
    k = str(seed_file)
    if k not in _SEED_FACTS:
        _SEED_FACTS[k] = _facts(seed_file)
    return _SEED_FACTS[k]


def _link(src: Path, dst: Path) -> None:
    if not dst.exists():
        os.symlink(src, dst)


def _capture_seeds(root: Path) -> list[Path]:
    s = _sim_seeds(root)
    return [s["dir"] / "capture.mcap", s["small"] / "capture.mcap"]


def _gt_seeds(root: Path) -> list[Path]:
    s = _sim_seeds(root)
    return [s["dir"] / "groundtruth.mcap", s["small"] / "groundtruth.mcap"]


def _gt_eval_seeds(root: Path) -> list[Path]:
    """The groundtruth.mcap seeds, and the scores of ``kinlab evaluate`` on the intact trial (the reference)."""
    ref = root / "sim" / "evaluate_ref.json"
    if not ref.is_file():
        ref.write_text(_kinlab(["evaluate", _sim_seeds(root)["dir"], "--json"]).stdout)
    return _gt_seeds(root)


def _trk_seeds(root: Path) -> list[Path]:
    s = _sim_seeds(root)
    return [s["dir"] / "tracking.mcap", s["small"] / "tracking.mcap"]


def _companions(f: Path, names: list[str]) -> None:
    """Link the seed session's other files beside the mutated one (the seed's folder is the sim trial)."""
    sim = f.parent.parents[1] / "seeds" / "sim" / "S1_M02_T1"
    for n in names:
        _link(sim / n, f.parent / n)


def _work_root(f: Path) -> Path:
    return f.parent.parents[1]


# -- checks


def _info_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    try:
        s = json.loads(cp.stdout)
    except ValueError:
        return "info --json printed no JSON"
    if not s.get("complete"):
        return None  # says incomplete/damaged: never wrong to be careful (unless nothing changed: rare)
    facts = _facts(f)
    if not facts["ok"]:
        return f"info calls the file complete, the mcap library finds it damaged ({facts['error'][:120]})"
    counts = {t: v["count"] for t, v in s["topics"].items()}
    if counts != {t: c for t, c in facts["count"].items()}:
        return f"info's counts {counts} differ from the file's {dict(facts['count'])}"
    return None


def _repair_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    out = f.parent / "fixed.mcap"
    if not out.is_file():
        return "repair exited 0 without an output"
    got = _facts(out)
    if not got["ok"]:
        return f"the repaired file is not a valid MCAP: {got['error'][:120]}"
    seed = _seed_facts(Path((f.parent / ".seed").read_text()))
    extra = got["messages"] - seed["messages"]
    if extra:
        return f"the repaired file holds {len(extra)} messages that are not in the original (garbage)"
    lost = len(seed["messages"]) - len(got["messages"])
    if lost > 0 and "LOST" not in cp.stderr and "no summary" not in cp.stderr:
        return f"{lost} messages lost without saying so"
    return None


def _quiet_loss(cp: subprocess.CompletedProcess, seed_frames: int, frames: int, what: str) -> str | None:
    if frames < seed_frames and "WARNING" not in cp.stderr:
        return f"{what}: {frames} of {seed_frames} frames, no warning"
    return None


def _postproc_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    try:
        rep = json.loads(cp.stdout)
    except ValueError:
        return "postproc --json printed no JSON"
    seed = _seed_facts(Path((f.parent / ".seed").read_text()))
    return _quiet_loss(cp, seed["count"].get("/kinect/depth/image_raw", 0), rep["kinect"]["frames"], "postproc")


def _track_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    try:
        doc = json.loads(cp.stdout)
    except ValueError:
        return "track --json printed no JSON"
    if f.name == "capture.mcap":
        seed = _seed_facts(Path((f.parent / ".seed").read_text()))
        return _quiet_loss(cp, seed["count"].get("/kinect/depth/image_raw", 0), doc["frames"], "track")
    ref = json.loads((_work_root(f) / "seeds" / "sim" / "S1_M02_T1" / "report" / "metrics.json").read_text())
    if doc["n_gt_missing"] > ref["n_gt_missing"] and "WARNING" not in cp.stderr:
        return (
            f"scored against less ground truth ({doc['n_gt_missing']} joint samples missing, "
            f"{ref['n_gt_missing']} with the intact file) without a warning"
        )
    return None


def _evaluate_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    try:
        json.loads(cp.stdout)
    except ValueError:
        return "evaluate --json printed no JSON"
    facts = _facts(f)
    seed = _seed_facts(Path((f.parent / ".seed").read_text()))
    if not facts["ok"] and "WARNING" not in cp.stderr:
        return f"scored a damaged tracking.mcap without a warning ({facts['error'][:80]})"
    if facts["ok"] and facts["messages"] == seed["messages"]:
        return None
    if "WARNING" not in cp.stderr and facts["count"].get("/tracker/joints", 0) < seed["count"].get("/tracker/joints"):
        return "scored fewer tracked frames than the file was written with, no warning"
    return None


def _gt_evaluate_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    """Exit 0 on a mutated groundtruth.mcap: the scores equal those of the intact file, or a warning said why not."""
    try:
        got = json.loads(cp.stdout)["sessions"][0]
    except (ValueError, KeyError, IndexError):
        return "evaluate --json printed no session"
    ref = json.loads((_work_root(f) / "seeds" / "sim" / "evaluate_ref.json").read_text())["sessions"][0]
    keys = ("oae", "n_scored", "n_gt_missing", "n_untracked", "oae_still")
    if all(got.get(k) == ref.get(k) for k in keys) or "WARNING" in cp.stderr:
        return None
    facts = _facts(f)
    return (
        "scores differ from the intact file's without a warning ("
        + ", ".join(f"{k} {got.get(k)} vs {ref.get(k)}" for k in keys if got.get(k) != ref.get(k))
        + f"; the mcap library: {'valid' if facts['ok'] else facts.get('error', '')[:80]})"
    )


def _argv_info(f: Path, w: Path) -> list[str]:
    return ["info", str(f), "--json"]


def _argv_repair(f: Path, w: Path) -> list[str]:
    return ["repair", str(f), "-o", str(f.parent / "fixed.mcap")]


def _argv_postproc(f: Path, w: Path) -> list[str]:
    _companions(f, ["mocap.trc", "calibration.yaml"])
    return ["postproc", str(f.parent), "--calibration", str(f.parent / "calibration.yaml"), "--json"]


def _argv_track_capture(f: Path, w: Path) -> list[str]:
    _companions(f, ["groundtruth.mcap", "subject.yaml", "calibration.yaml"])
    return ["track", str(f.parent), "--calibration", str(f.parent / "calibration.yaml"), "--no-video", "--json"]


def _argv_track_gt(f: Path, w: Path) -> list[str]:
    _companions(f, ["capture.mcap", "subject.yaml", "calibration.yaml"])
    return ["track", str(f.parent), "--calibration", str(f.parent / "calibration.yaml"), "--no-video", "--json"]


def _argv_evaluate(f: Path, w: Path) -> list[str]:
    _companions(f, ["capture.mcap", "groundtruth.mcap"])
    return ["evaluate", str(f.parent), "--json"]


def _argv_evaluate_gt(f: Path, w: Path) -> list[str]:
    _companions(f, ["capture.mcap", "tracking.mcap"])
    return ["evaluate", str(f.parent), "--json"]


def _guard(names: list[str]) -> Callable[[Path], list[Path]]:
    return lambda f: [f.parent / n for n in names]


def _mcap_target(name: str, seeds, argv, check, guard: list[str], timeout: float = 180.0) -> Target:
    return _register(
        Target(name=name, seeds=seeds, argv=argv, kind="binary", check=check, timeout_s=timeout, guarded=_guard(guard))
    )


_mcap_target("capture.info", _capture_seeds, _argv_info, _info_check, [], 60)
_mcap_target("capture.repair", _capture_seeds, _argv_repair, _repair_check, [], 60)
_mcap_target("capture.postproc", _capture_seeds, _argv_postproc, _postproc_check, ["mocap.trc", "calibration.yaml"])
_mcap_target(
    "capture.track",
    _capture_seeds,
    _argv_track_capture,
    _track_check,
    ["groundtruth.mcap", "subject.yaml", "calibration.yaml"],
)
_mcap_target(
    "groundtruth.track", _gt_seeds, _argv_track_gt, _track_check, ["capture.mcap", "subject.yaml", "calibration.yaml"]
)
_mcap_target(
    "groundtruth.evaluate", _gt_eval_seeds, _argv_evaluate_gt, _gt_evaluate_check, ["capture.mcap", "tracking.mcap"], 60
)
_mcap_target("tracking.evaluate", _trk_seeds, _argv_evaluate, _evaluate_check, ["capture.mcap", "groundtruth.mcap"], 60)


# -- the .oni through the real OpenNI2 runtime


def _oni_seeds(root: Path) -> list[Path]:
    for cand in (
        REPO / "tests" / "data" / "oni" / "kinect_room_12frames.oni",
        REPO.parent / "shared" / "data" / "oni" / "kinect_room_12frames.oni",
    ):
        if cand.is_file():
            return [cand]
    return []


def _argv_oni(f: Path, w: Path) -> list[str]:
    return ["record", str(f.parent / "rec"), "--device", f"openni:{f}", "--playback", "fast", "--no-status"]


def _oni_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    cap = f.parent / "rec" / "capture.mcap"
    if not cap.is_file():
        return "record exited 0 without a capture"
    facts = _facts(cap)
    if not facts["ok"]:
        return f"the recorded capture is not a valid MCAP: {facts['error'][:100]}"
    n = facts["count"].get("/kinect/depth/image_raw", 0)
    if n > 12:
        return f"{n} depth frames recorded from a 12-frame .oni"
    return None


_register(Target(name="oni.record", seeds=_oni_seeds, argv=_argv_oni, kind="binary", check=_oni_check, timeout_s=60.0))


def _merge_text_targets() -> None:
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    try:
        import fuzz_text  # H4's text targets (TRC, C3D, YAML, ASF/AMC), same Target shape
    except ModuleNotFoundError as exc:
        if exc.name != "fuzz_text":
            raise
        return
    TARGETS.update(getattr(fuzz_text, "TARGETS", {}))


_merge_text_targets()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--targets", default="all", help=f"comma-separated: {', '.join(TARGETS)} (or all)")
    ap.add_argument("--n", type=int, default=100, help="inputs per target")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--work", type=Path, default=Path(os.environ.get("TMPDIR", "/tmp")) / "kinlab_fuzz")
    ap.add_argument("--keep", action="store_true", help="keep every case folder")
    ap.add_argument("--log", type=Path, default=None, help="append one JSON line per case")
    ap.add_argument("--json", type=Path, default=None, help="write the results (with examples) here")
    a = ap.parse_args(argv)
    names = list(TARGETS) if a.targets == "all" else [s.strip() for s in a.targets.split(",") if s.strip()]
    unknown = [s for s in names if s not in TARGETS]
    if unknown:
        ap.error(f"unknown targets {unknown}; known: {', '.join(TARGETS)}")
    a.work.mkdir(parents=True, exist_ok=True)
    print(f"fuzz: {machine()}; seed {a.seed}, {a.n} inputs per target, {a.jobs} jobs, work {a.work}", file=sys.stderr)
    res = fuzz([TARGETS[s] for s in names], a.n, a.seed, a.jobs, a.work, keep=a.keep, log=a.log)
    print(format_table(res))
    print(f"machine after: {machine()}")
    for name, r in res.items():
        for outcome, ex in r["examples"].items():
            for e in ex[:3]:
                print(f"  {name} {outcome}: {e['mutation']} -> {e['note'][:200]}")
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    bad = sum(r["unhandled"] + r["hang"] + r["wrong"] + r["modified"] for r in res.values())
    return 1 if bad else 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    raise SystemExit(main())
