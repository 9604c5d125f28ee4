"""``kinlab dataset run`` on a simulated dataset: wall time with 1 and 2 workers, engine overhead.

Issue 12 targets (on the 2-core machine): speed-up 1 → 2 workers ≥ 1.8×; the engine's overhead per
session < 2 % of the work. The dataset (``--sessions`` trials of ``--seconds`` s, S1–S5 × M1… × T1,
``kinlab sim dataset`` + an ideal calibration from the first trial's truth) is made once into
``--data`` and kept. For each configuration the stage outputs and records are removed, then:

- ``seq``: the stages called in one process, session after session (dataset.stages.run_stage, which
  calls postproc.groundtruth.run / tracker.track_session.run — no Dask at all);
- ``dask-1``, ``dask-2``: ``run_dataset`` on a LocalCluster of 1 / 2 single-threaded workers
  (cluster start included in the wall time, and printed apart).

Overhead (dask-1): (wall − cluster start − time spent inside the stage functions) / sessions, against the
stage time per session: planning, scheduling, hashing, provenance records, worker imports; with ``seq`` also
(dask-1 wall − cluster start − seq wall) / sessions. ``--data`` is made once and kept (sessions of ``--seconds``).
Prints machine and load (``os.getloadavg``) before and after each configuration.

    .venv/bin/python bench/dataset_batch.py --data /tmp/kinlab_bench_ds [--sessions 20] [--seconds 2]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "dataset"))


def _rusage() -> tuple[float, float]:
    """CPU s (user + system) of this process, and of its reaped children (the worker processes)."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime, b.ru_utime + b.ru_stime


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def _clean(root: Path) -> None:
    from dataset import stages as stg

    for d in root.iterdir():
        if (d / "capture.mcap").exists() and d.name.startswith("S"):
            shutil.rmtree(d / stg.RECORD_DIR, ignore_errors=True)
            for n in ("groundtruth.mcap", "subject.yaml", "tracking.mcap"):
                (d / n).unlink(missing_ok=True)
            shutil.rmtree(d / "report", ignore_errors=True)


def make(root: Path, n: int, seconds: float) -> list[str]:
    from dataset_helpers import calibration_yaml, run_cli

    names = []
    subjects = ["S1", "S2", "S3", "S4", "S5"]
    k = 0
    for m in range(1, 23):
        for s in subjects:
            if k >= n:
                break
            name = f"{s}_M{m:02d}_T1"
            if not (root / name / "capture.mcap").exists():
                code, _, err = run_cli(
                    [
                        "sim",
                        "trial",
                        str(root / name),
                        "--subject",
                        s,
                        "--motion",
                        f"M{m}",
                        "--seconds",
                        str(seconds),
                        "--background",
                        "0.5",
                        "--seed",
                        "0",
                    ]
                )
                assert code == 0, err[-2000:]
            names.append(name)
            k += 1
    cal = root / "calibration" / "calibration.yaml"
    if not cal.exists():
        calibration_yaml(cal, truth_json=root / names[0] / "truth" / "truth.json")
    return names


def _one_session(root: str, name: str, inputs: dict) -> tuple[float, float]:
    """procs-N: one session's stages in a plain worker process (no Dask). Returns (stage s, CPU s)."""
    from dataset import stages as stg

    st_s = cpu_s = 0.0
    for st in stg.STAGES:
        task = stg.StageTask(root, name, st, "calibration/calibration.yaml", inputs[st], False, stg.version())
        r = stg.run_stage(task)
        st_s, cpu_s = st_s + r.stage_s, cpu_s + r.cpu_s
    return st_s, cpu_s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--sessions", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument(
        "--configs",
        default="dask-1,dask-2",
        help="any of seq, procs-2, dask-1, dask-2 (seq: no Dask at all; procs-2: the same stages in a plain "
        "2-process pool without Dask, the machine's own ceiling for 2 parallel sessions)",
    )
    a = ap.parse_args()
    from dataset import stages as stg
    from dataset.catalog import scan
    from dataset.engine import RunOptions, run_dataset

    a.data.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    names = make(a.data, a.sessions, a.seconds)
    print(
        f"machine: {platform.node()}, {os.cpu_count()} cores (shared); dataset {a.data}: {len(names)} sessions of "
        f"{a.seconds:g} s (made/checked in {time.perf_counter() - t:.0f} s)"
    )
    res = {}
    for cfg in a.configs.split(","):
        _clean(a.data)
        l0 = _load()
        u0 = _rusage()
        if cfg == "seq":
            sc = scan(a.data, progress=False)
            t = time.perf_counter()
            stage_s = cpu_s = 0.0
            for name in names:
                for st in stg.STAGES:
                    task = stg.StageTask(
                        str(a.data.resolve()),
                        name,
                        st,
                        "calibration/calibration.yaml",
                        sc.sessions[name]["stages"][st]["inputs"],
                        False,
                        stg.version(),
                    )
                    r = stg.run_stage(task)
                    assert r.status == "done" or r.kind == "input", r.message
                    stage_s += r.stage_s
                    cpu_s += r.cpu_s
            wall = time.perf_counter() - t
            res[cfg] = {
                "wall": wall,
                "stage_s": stage_s,
                "cpu_s": cpu_s,
                "start": 0.0,
                "stop": 0.0,
                "scan": 0.0,
                "inner": 0.0,
            }
        elif cfg.startswith("procs-"):
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            sc = scan(a.data, progress=False)
            root = str(a.data.resolve())
            t = time.perf_counter()
            with ProcessPoolExecutor(int(cfg.split("-")[1]), mp_context=mp.get_context("spawn")) as ex:
                outs = list(
                    ex.map(
                        _one_session,
                        [root] * len(names),
                        names,
                        [{st: sc.sessions[nm]["stages"][st]["inputs"] for st in stg.STAGES} for nm in names],
                    )
                )
            wall = time.perf_counter() - t
            res[cfg] = {
                "wall": wall,
                "stage_s": sum(o[0] for o in outs),
                "cpu_s": sum(o[1] for o in outs),
                "start": 0.0,
                "stop": 0.0,
                "scan": 0.0,
                "inner": 0.0,
            }
        else:
            w = int(cfg.split("-")[1])
            t = time.perf_counter()
            s = run_dataset(a.data, RunOptions(workers=w, video=False, progress=False))
            wall = time.perf_counter() - t
            bad = [f for f in s["failed"] if f["kind"] != "input"]
            assert not bad, bad
            if s["failed"]:  # the stage rejected its input (e.g. a 1 s trial where a bone was never seen)
                print(
                    f"{cfg}: {len(s['failed'])} stage(s) rejected their input (same in every configuration): "
                    + "; ".join(f"{f['session']} {f['stage']}" for f in s["failed"])
                )
            inner = sum(x["wall_s"] - x["stage_s"] for x in s["tasks"])
            res[cfg] = {
                "wall": wall,
                "stage_s": sum(x["stage_s"] for x in s["tasks"]),
                "cpu_s": sum(x.get("cpu_s", 0.0) for x in s["tasks"]),
                "start": s["cluster_start_s"],
                "stop": s["cluster_stop_s"],
                "scan": s["scan_s"],
                "inner": inner,
            }
        r = res[cfg]
        u1 = _rusage()
        r["cpu_main"], r["cpu_children"] = u1[0] - u0[0], u1[1] - u0[1]
        print(
            f"{cfg:7s} wall {r['wall']:7.1f} s  (cluster start {r['start']:4.1f} s, sum of stage times "
            f"{r['stage_s']:7.1f} s (CPU {r['cpu_s']:7.1f} s), in-worker bookkeeping {r['inner']:.2f} s)  load before {l0}, after {_load()}"
        )
        if cfg != "seq":
            print(
                f"{'':7s} CPU outside the stage functions: this process (scheduler, nannies, client / pool parent) "
                f"{r['cpu_main']:.1f} s, the worker processes {r['cpu_children'] - r['cpu_s']:.1f} s "
                f"(of {r['cpu_children']:.1f} s in all)"
            )
    n = len(names)
    if "dask-1" in res and "dask-2" in res:
        print(
            f"speed-up 1 -> 2 workers: {res['dask-1']['wall'] / res['dask-2']['wall']:.2f}x (wall); "
            f"excluding cluster start {(res['dask-1']['wall'] - res['dask-1']['start']) / (res['dask-2']['wall'] - res['dask-2']['start']):.2f}x; target >= 1.8x"
        )
    if "seq" in res and "procs-2" in res:
        print(
            f"without Dask, 2 plain processes vs 1 (seq): {res['seq']['wall'] / res['procs-2']['wall']:.2f}x "
            f"(CPU time inside the stages {res['procs-2']['cpu_s'] / max(res['seq']['cpu_s'], 1e-9):.2f}x of seq's): "
            "the ceiling this machine gives two parallel sessions"
        )
    if "dask-1" in res:
        r = res["dask-1"]
        work = r["stage_s"] / n
        over = (r["wall"] - r["start"] - r["stop"] - r["stage_s"]) / n
        allin = (r["wall"] - r["stage_s"]) / n
        print(
            f"engine overhead per session (1 worker: wall - cluster start and stop - time inside the stage "
            f"functions; the catalog scans before and after, dispatch and in-worker bookkeeping count): "
            f"{over:.3f} s against {work:.2f} s of stage work per session ({100 * over / work:.2f} %; target < 2 %); "
            f"once per run: cluster start {r['start']:.2f} s, stop {r['stop']:.2f} s (all in, spread over these "
            f"{n} sessions: {allin:.3f} s, {100 * allin / work:.2f} %); scans {r['scan']:.2f} s, "
            f"in-worker bookkeeping {1000 * r['inner'] / n:.0f} ms per session"
        )
    if "seq" in res and "dask-1" in res:
        work = res["seq"]["wall"] / n
        over = (res["dask-1"]["wall"] - res["dask-1"]["start"] - res["seq"]["wall"]) / n
        print(
            f"engine overhead per session: {over:+.2f} s against {work:.2f} s of work per session "
            f"({100 * over / work:+.1f} %; target < 2 %); in-worker bookkeeping "
            f"{1000 * res['dask-1']['inner'] / (2 * n):.0f} ms per stage; cluster start {res['dask-1']['start']:.1f} s "
            f"once per run"
        )


if __name__ == "__main__":
    main()
