"""``kinlab dataset run``: every missing or out-of-date stage of every session, on Dask distributed.

- A ``LocalCluster`` of N worker processes, one thread each, everything bound to 127.0.0.1 (no
  dashboard unless ``--dashboard``, then on 127.0.0.1 too); or ``--scheduler ADDRESS`` for an existing
  cluster (``tcp://`` or ``tls://`` with Dask's security configuration, docs/dataset.md).
- One Dask task per session: its stages to do, in order (:func:`run_chain` →
  :func:`dataset.stages.run_stage` for each: the same public stage function as the one-session CLI;
  BLAS single-threaded), so a session costs one round trip to the cluster, not one per stage, and its
  track reuses the signatures postproc just recorded for its outputs instead of hashing them again.
  At most one task per worker thread is in flight, so memory stays bounded by the workers' limits and
  the progress knows what is running.
- A failing stage fails its session alone (its later stages are not run); a worker that dies while
  running a session (killed, over its memory limit) gets the session retried once — the stages it
  finished before dying have their records and are not redone — then it is failed; a full disk stops
  the batch cleanly (running sessions finish or fail, nothing new starts).
- Idempotent and resumable: what is done is decided from the provenance records in the session
  folders (a killed run leaves none for unfinished stages), so a second run does nothing.
"""

from __future__ import annotations

import fcntl
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dataset import stages as stg
from dataset.errors import DatasetError, SchedulerError


@dataclass(frozen=True)
class RunOptions:
    stages: tuple[str, ...] = stg.STAGES
    workers: int = 2
    scheduler: str | None = None
    memory: str = "auto"
    video: bool = True
    retry_failed: bool = False
    dashboard: bool = False
    progress: bool = True
    connect_timeout_s: float = 5.0


def _lock(root: Path):
    p = root / ".kinlab-run.lock"
    fh = open(p, "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        who = fh.read().strip()
        fh.close()
        raise DatasetError(
            f"another `kinlab dataset run` is working on {root} ({who or 'pid unknown'}); wait for it "
            "to finish or stop it, then run again"
        ) from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"pid {os.getpid()}\n")
    fh.flush()
    return fh


def start_client(opt: RunOptions):
    """A dask.distributed Client: to ``opt.scheduler``, or to a new loopback-only LocalCluster."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    if opt.scheduler:
        try:
            return Client(opt.scheduler, timeout=f"{opt.connect_timeout_s}s", set_as_default=False), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise SchedulerError(
                f"--scheduler {opt.scheduler}: no Dask scheduler answered within "
                f"{opt.connect_timeout_s:g} s ({str(exc).splitlines()[0][:200]}); check the address "
                "and that `dask scheduler` runs there (tls:// needs Dask's security configuration, "
                "docs/dataset.md); nothing was started"
            ) from None
    if opt.workers < 1:
        raise DatasetError(f"--workers {opt.workers}: need at least 1")
    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    env.update({"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1, "NUMBA_NUM_THREADS": 1})
    # Dask's default MALLOC_TRIM_THRESHOLD_=65536 makes glibc hand freed memory back to the OS at once
    # and turns off its adaptive mmap threshold: every depth-frame-sized array is then a fresh mmap and
    # its page faults (bench/dataset_batch.py: the stages 1.3x slower, in CPU time too). glibc's own
    # adaptive default suits kinlab's frame-by-frame work; a user's own setting is kept.
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        env["MALLOC_TRIM_THRESHOLD_"] = None  # None unsets it (distributed.nanny._get_env_variables)
    with dask.config.set(
        {
            "distributed.scheduler.allowed-failures": 0,
            "distributed.nanny.pre-spawn-environ": env,
            "distributed.worker.daemon": False,
            # Dask's statistical profiler samples every worker thread's stack every 10 ms; on a
            # one-thread worker that holds the GIL against the stage itself (bench/dataset_batch.py:
            # stages 1.46x slower and 1.74x the CPU time of a plain process pool with it on)
            "distributed.worker.profile.enabled": False,
            # Dask's periodic callbacks, each one a wake-up that takes the GIL from the stage (worker)
            # or a core from the workers (scheduler and nannies in this process): a kinlab task runs
            # seconds to minutes, so checking the event loop every 20 ms, the worker's memory every
            # 100 ms and its system metrics every 500 ms buys nothing
            "distributed.admin.tick.interval": "500ms",
            "distributed.admin.tick.limit": "30s",
            "distributed.worker.memory.monitor-interval": "1s",
            "distributed.admin.system-monitor.interval": "2s",
        }
    ):
        try:
            cluster = LocalCluster(
                n_workers=opt.workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                scheduler_port=0,
                dashboard_address="127.0.0.1:8787" if opt.dashboard else None,
                # without a dashboard the scheduler still serves /health and /metrics:
                # on loopback, on a free port
                scheduler_kwargs={
                    "dashboard": opt.dashboard,
                    "dashboard_address": "127.0.0.1:8787" if opt.dashboard else "127.0.0.1:0",
                },
                worker_dashboard_address=None,
                memory_limit=opt.memory,
                silence_logs=logging.ERROR,
            )
        except ValueError as exc:
            raise DatasetError(f"--memory-per-worker {opt.memory}: {exc}") from None
        return Client(cluster, set_as_default=False), cluster


@dataclass
class _Job:
    session: str
    chain: list[str]
    calibration: str
    inputs: dict
    frames: int
    attempts: int = 0


def run_dataset(root: Path, opt: RunOptions) -> dict:
    """Run the batch (module docstring); returns a JSON-able summary."""
    from dataset.catalog import open_catalog, scan

    root = Path(root).resolve()
    bad = [s for s in opt.stages if s not in stg.STAGES]
    if bad or not opt.stages:
        raise DatasetError(f"--stages {','.join(opt.stages)}: choose from {', '.join(stg.STAGES)}")
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder; give the dataset's root folder")
    lock = _lock(root)
    try:
        con = open_catalog(root)
        t_scan = time.perf_counter()
        res = scan(root, con, progress=opt.progress)
        scan_s = time.perf_counter() - t_scan
        jobs, blocked, known_failed = _plan(res, opt)
        t_all = time.perf_counter()
        n_up = sum(
            1 for r in res.sessions.values() for s in opt.stages if r["stages"].get(s, {}).get("state") == "done"
        )
        if not jobs:
            msg = (
                f"nothing to do: {n_up} stage(s) of {sum(r['kind'] == 'trial' for r in res.sessions.values())} "
                "session(s) are up to date"
            )
            if known_failed or blocked:
                msg += (
                    f"; {len(known_failed)} failed before on the same inputs (--retry-failed to retry), "
                    f"{len(blocked)} blocked (see `kinlab dataset status`)"
                )
            _say(msg)
            fails = known_failed + blocked
            _failure_table(fails, opt)
            con.close()
            return {
                "ran": 0,
                "done": 0,
                "failed": fails,
                "up_to_date": n_up,
                "wall_s": 0.0,
                "frames": 0,
                "nothing_to_do": True,
            }
        summ = _execute(root, jobs, opt)
        t_scan = time.perf_counter()
        res2 = scan(root, con, progress=False)
        summ["scan_s"] = scan_s + time.perf_counter() - t_scan  # before and after the run
        con.close()
        summ["failed"] = summ["failed"] + known_failed + blocked
        summ["wall_s"] = time.perf_counter() - t_all
        summ["up_to_date_after"] = sum(
            1 for r in res2.sessions.values() for s in opt.stages if r["stages"].get(s, {}).get("state") == "done"
        )
        _failure_table(summ["failed"], opt)
        fps = summ["frames"] / summ["run_s"] if summ["run_s"] > 0 else 0.0
        _say(
            f"{summ['done']} stage(s) done in {summ['run_s']:.1f} s ({summ['frames']} frames, {fps:.1f} frames/s, "
            f"{summ['workers']} worker thread(s)); {len(summ['failed'])} failed"
            + (f"; STOPPED: {summ['stopped']}" if summ.get("stopped") else "")
        )
        return summ
    finally:
        lock.close()


def _plan(res, opt: RunOptions):
    jobs: list[_Job] = []
    blocked: list[dict] = []
    failed: list[dict] = []
    for rel, row in sorted(res.sessions.items()):
        if row["kind"] != "trial":
            continue
        chain = []
        inputs = {}
        for s in stg.STAGES:
            d = row["stages"][s]
            if s not in opt.stages:
                if d["state"] != "done" and any(t in opt.stages for t in stg.STAGES[stg.STAGES.index(s) + 1 :]):
                    later = [t for t in opt.stages if stg.STAGES.index(t) > stg.STAGES.index(s)]
                    if row["stages"][later[0]]["state"] != "done":
                        blocked.append(
                            {
                                "session": rel,
                                "stage": later[0],
                                "kind": "blocked",
                                "message": f"needs {s} ({d['state']}: {d['reason']}), which is not in --stages",
                            }
                        )
                    break
                continue
            state = d["state"]
            if state == "failed" and opt.retry_failed:
                state = "todo"
            if state == "todo":
                chain.append(s)
                inputs[s] = d["inputs"]
            elif state == "failed":
                failed.append(
                    {
                        "session": rel,
                        "stage": s,
                        "kind": "input",
                        "message": d["reason"] + " (failed before on the same inputs; --retry-failed to retry)",
                    }
                )
                break
            elif state == "blocked":
                blocked.append({"session": rel, "stage": s, "kind": "blocked", "message": d["reason"]})
                break
            elif chain:  # a done stage after one to redo is redone too
                chain.append(s)
                inputs[s] = d["inputs"]
        if chain:
            jobs.append(_Job(rel, chain, row["calibration"], inputs, int(row["depth_frames"] or 0)))
    return jobs, blocked, failed


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def _execute(root: Path, jobs: list[_Job], opt: RunOptions) -> dict:
    from distributed import as_completed

    t_start = time.perf_counter()
    client, cluster = start_client(opt)
    summ: dict = {}
    try:
        t_cluster = time.perf_counter() - t_start
        if opt.scheduler:
            seen = client.run(os.path.isdir, str(root))
            blind = [w for w, ok in seen.items() if not ok]
            if not seen:
                raise SchedulerError(
                    f"--scheduler {opt.scheduler}: the scheduler has no workers; start some "
                    "(`dask worker ADDRESS --nthreads 1`) and run again"
                )
            if blind:
                raise SchedulerError(
                    f"workers {', '.join(blind)} cannot see {root}: the dataset must be on a file "
                    "system shared at the same path by every worker (docs/dataset.md)"
                )
        # exactly one task per worker thread: a task queued behind another on a worker that dies
        # would be charged that death (allowed-failures 0) without having run
        slots = max(1, sum(client.nthreads().values()))
        ver = stg.version()
        queue = list(jobs)
        total_frames = sum(j.frames * len(j.chain) for j in jobs)
        n_sessions = len(jobs)
        running: dict = {}
        ac = as_completed(loop=client.loop)
        done_stages, frames_done, done_sessions = 0, 0, 0
        failed: list[dict] = []
        stopped = ""
        per_task: list[dict] = []

        def submit(job: _Job) -> None:
            tasks = [
                stg.StageTask(str(root), job.session, st, job.calibration, job.inputs.get(st, {}), opt.video, ver)
                for st in job.chain
            ]
            fut = client.submit(
                run_chain,
                [t.to_dict() for t in tasks],
                key=f"{'+'.join(job.chain)}-{job.session}-{job.attempts}-{time.time_ns()}",
                pure=False,
                retries=0,
            )
            running[fut] = job
            ac.add(fut)

        prog = _Progress(opt.progress, total_frames, n_sessions)
        with prog:
            while queue and len(running) < slots:
                submit(queue.pop(0))
            prog.update(done_sessions, len(running), len(failed), frames_done)
            for fut in ac:
                job = running.pop(fut)
                try:
                    results = [stg.StageResult.from_dict(d) for d in fut.result()]
                except Exception as exc:  # noqa: BLE001 - the worker died (KilledWorker) or the link broke
                    job.attempts += 1
                    if job.attempts <= 1 and not stopped:
                        prog.log(
                            f"[yellow]worker died[/] while running {'+'.join(job.chain)} of {job.session} "
                            f"({type(exc).__name__}); retrying once"
                        )
                        queue.insert(0, job)
                    else:
                        for st in job.chain:
                            failed.append(
                                {
                                    "session": job.session,
                                    "stage": st,
                                    "kind": "worker_died",
                                    "message": f"the worker running it died {job.attempts} times "
                                    f"({type(exc).__name__}: {str(exc)[:160]}); killed, or over its "
                                    "memory limit (--memory-per-worker)",
                                }
                            )
                        prog.log(f"[red]failed[/] {job.session} {'+'.join(job.chain)}: worker died twice")
                else:
                    for r in results:
                        per_task.append(r.to_dict())
                        if r.status in ("done", "skipped"):
                            done_stages += r.status == "done"
                            frames_done += r.frames
                            prog.log(
                                f"{r.status} {job.session} {r.stage}: {r.frames} frames, {r.stage_s:.1f} s"
                                if r.status == "done"
                                else f"{job.session} {r.stage}: {r.message}"
                            )
                            continue
                        failed.append({"session": job.session, "stage": r.stage, "kind": r.kind, "message": r.message})
                        prog.log(f"[red]failed[/] {job.session} {r.stage}: {r.message.splitlines()[0][:200]}")
                        for later in job.chain[job.chain.index(r.stage) + 1 :]:
                            failed.append(
                                {
                                    "session": job.session,
                                    "stage": later,
                                    "kind": "not_run",
                                    "message": f"not run: {r.stage} failed",
                                }
                            )
                        if r.kind == "disk_full" and not stopped:
                            stopped = (
                                f"disk full ({r.message.splitlines()[0][:200]}); free space and run again — "
                                "finished stages are kept, nothing half-written counts as finished"
                            )
                            prog.log(f"[red]stopping the batch[/]: {stopped}")
                    if all(r.status in ("done", "skipped") for r in results):
                        done_sessions += 1
                while not stopped and queue and len(running) < slots:
                    submit(queue.pop(0))
                prog.update(done_sessions, len(running), len({f["session"] for f in failed}), frames_done)
        if stopped:
            for job in queue:
                for s in job.chain:
                    failed.append(
                        {
                            "session": job.session,
                            "stage": s,
                            "kind": "not_run",
                            "message": "not started: the batch stopped (disk full)",
                        }
                    )
        run_s = time.perf_counter() - t_start
        summ.update(
            {
                "ran": len(per_task),
                "done": done_stages,
                "failed": failed,
                "frames": frames_done,
                "run_s": run_s,
                "cluster_start_s": t_cluster,
                "workers": slots,
                "stopped": stopped,
                "tasks": per_task,
                "nothing_to_do": False,
            }
        )
    finally:
        t_stop = time.perf_counter()
        client.close()
        if cluster is not None:
            cluster.close()
        summ["cluster_stop_s"] = time.perf_counter() - t_stop
    return summ


def run_chain(tasks: list[dict]) -> list[dict]:
    """The Dask task: one session's stages in order (plain dicts in and out, one result per stage run).

    Stops at the first stage that does not finish (its later stages depend on it). A later stage's
    inputs that an earlier one of the chain just wrote take their signatures from that stage's
    provenance record (:func:`dataset.stages.chained_inputs`), so they are not hashed twice.
    """
    out: list[dict] = []
    prev: stg.StageTask | None = None
    for d in tasks:
        task = stg.StageTask.from_dict(d)
        if prev is not None:
            task = stg.chained_inputs(task, prev)
        r = stg.run_stage(task)
        out.append(r.to_dict())
        if r.status not in ("done", "skipped"):
            break
        prev = task
    return out


def _failure_table(fails: list[dict], opt: RunOptions) -> None:
    if not fails:
        return
    from rich.table import Table

    from dataset.status import console

    con = console(stderr=True)
    tab = Table(
        "session", "stage", "kind", "message", title=f"{len({f['session'] for f in fails})} session(s) not finished"
    )
    for f in fails:
        tab.add_row(f["session"], f["stage"], f["kind"], f["message"].splitlines()[0][:300])
    con.print(tab)


class _Progress:
    """Whole-dataset progress on stderr: sessions done / running / failed, frames/s, ETA."""

    def __init__(self, on: bool, total_frames: int, n_sessions: int) -> None:
        self.on, self.total, self.n = on, total_frames, n_sessions
        self.t0 = time.perf_counter()
        self.p: Any = None  # rich.progress.Progress while on

    def __enter__(self) -> _Progress:
        if self.on:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.p = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.fields[info]}"),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=False,
            )
            self.p.__enter__()
            self.task = self.p.add_task("dataset", total=max(1, self.total), info="")
        return self

    def update(self, done: int, running: int, failed: int, frames: int) -> None:
        if self.p is None:
            return
        el = time.perf_counter() - self.t0
        fps = frames / el if el > 0 and frames else 0.0
        eta = (self.total - frames) / fps if fps > 0 else float("nan")
        eta_s = "ETA -" if eta != eta else f"ETA {int(eta) // 60}:{int(eta) % 60:02d}"
        self.p.update(
            self.task,
            completed=frames,
            info=f"sessions {done}/{self.n} done, {running} running, "
            f"{failed} failed | {frames}/{self.total} frames "
            f"{fps:.1f} frames/s | {eta_s}",
        )

    def log(self, msg: str) -> None:
        if self.p is not None:
            self.p.console.print(msg)

    def __exit__(self, *exc) -> None:
        if self.p is not None:
            self.p.__exit__(*exc)
