"""One session's stages in a Dask worker vs in a plain process: is a stage slower inside Dask?

Runs the stages (postproc, track) of the first ``--sessions`` sessions of a dataset made by
``bench/dataset_batch.py`` (it must exist: ``--data`` of that bench), one after the other, in one of:

  main     the main thread of this process
  thread   a second thread of this process (what a Dask worker does: the stage runs off the event loop)
  dask     a kinlab LocalCluster of 1 worker (dataset.engine.start_client)

Each session's stage outputs and records are removed before it runs; one session is run first to
warm imports and numba. Prints the wall time, the stage thread's CPU time and the process CPU time.
``--env K=V`` sets a variable in this process before it starts (e.g. ``MALLOC_TRIM_THRESHOLD_=65536``,
Dask's default before kinlab unset it: with it the ``main`` mode is as slow as ``dask`` was).

    .venv/bin/python bench/dataset_worker.py --data /tmp/kb_ds3 --mode dask [--sessions 6]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def one(root: str, name: str, inputs: dict) -> tuple[float, float, float]:
    """One session's stages from scratch; (wall s, this thread's CPU s, the process's CPU s)."""
    from dataset import stages as stg

    d = Path(root) / name
    shutil.rmtree(d / stg.RECORD_DIR, ignore_errors=True)
    for n in ("groundtruth.mcap", "subject.yaml", "tracking.mcap"):
        (d / n).unlink(missing_ok=True)
    shutil.rmtree(d / "report", ignore_errors=True)
    t, c, p = time.perf_counter(), time.thread_time(), time.process_time()
    for st in stg.STAGES:
        task = stg.StageTask(root, name, st, "calibration/calibration.yaml", inputs[st], False, stg.version())
        r = stg.run_stage(task)
        if r.status != "done":
            raise SystemExit(f"{name} {st}: {r.status} {r.message}")
    return time.perf_counter() - t, time.thread_time() - c, time.process_time() - p


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--mode", choices=("main", "thread", "dask"), required=True)
    ap.add_argument("--sessions", type=int, default=6)
    ap.add_argument("--env", action="append", default=[], help="K=V set in this process first")
    a = ap.parse_args()
    for kv in a.env:
        k, _, v = kv.partition("=")
        os.environ[k] = v
    from dataset import stages as stg
    from dataset.catalog import scan

    root = str(a.data.resolve())
    sc = scan(a.data, progress=False)
    names = sorted(sc.sessions)[: a.sessions]
    inp = {n: {st: sc.sessions[n]["stages"][st]["inputs"] for st in stg.STAGES} for n in names}
    load0 = os.getloadavg()[0]
    rows: list[tuple[float, float, float]] = []
    if a.mode == "dask":
        from dataset.engine import RunOptions, start_client

        client, cluster = start_client(RunOptions(workers=1, video=False, progress=False))
        try:
            client.submit(one, root, names[0], inp[names[0]], pure=False).result()
            rows = [client.submit(one, root, n, inp[n], pure=False).result() for n in names]
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        one(root, names[0], inp[names[0]])
        if a.mode == "main":
            rows = [one(root, n, inp[n]) for n in names]
        else:
            th = threading.Thread(target=lambda: rows.extend(one(root, n, inp[n]) for n in names))
            th.start()
            th.join()
    w, c, p = (sum(r[i] for r in rows) for i in range(3))
    print(
        f"{a.mode:6s} {len(rows)} sessions: wall {w:.2f} s, stage thread CPU {c:.2f} s, process CPU {p:.2f} s "
        f"(per session {', '.join(f'{r[0]:.2f}' for r in rows)}); load {load0:.1f} -> {os.getloadavg()[0]:.1f}"
    )


if __name__ == "__main__":
    main()
