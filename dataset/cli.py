"""``kinlab dataset …``: scan, status, run, select, report (module-level imports kept light)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

app = typer.Typer(
    help="Many sessions: catalog, batch post-processing and tracking on Dask, best-of-3, reports.",
    no_args_is_help=True,
    add_completion=False,
)


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


@app.command("scan")
def scan_cmd(
    root: Path = typer.Argument(..., help="Dataset root folder (sessions below it)."),
    as_json: bool = typer.Option(False, "--json", help="Print the counts as JSON."),
) -> None:
    """Index every session folder into ROOT/kinlab.sqlite (incremental: size + mtime, then sha256)."""
    from dataset.catalog import scan
    from dataset.status import counts

    res = scan(root, progress=not as_json)
    c = counts(res)
    if as_json:
        typer.echo(json.dumps({**c, "seconds": round(res.seconds, 3), "hashed_bytes": res.hashed_bytes}))
        return
    typer.echo(
        f"{root}: {c['trials']} trials, {c['calibration_sessions']} calibration sessions, "
        f"{c['calibrations']} calibration files, {c['skipped']} folders skipped; stages done "
        f"{c['done']}, to do {c['todo']}, failed {c['failed']}, blocked {c['blocked']}; "
        f"{res.hashed_bytes / 1e6:.1f} MB hashed, {res.seconds:.2f} s"
    )
    for p in res.problems:
        _say(f"kinlab: problem: {p}")


@app.command("status")
def status_cmd(
    root: Path = typer.Argument(..., help="Dataset root folder."),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable status."),
    all_rows: bool = typer.Option(False, "--all", help="List finished sessions too."),
) -> None:
    """What is missing or out of date per session and why (scans first, incrementally)."""
    from dataset.catalog import scan
    from dataset.status import print_status, status_doc

    res = scan(root, progress=not as_json)
    if as_json:
        typer.echo(json.dumps(status_doc(res), indent=1))
        return
    print_status(res, root, all_rows)


@app.command("run")
def run_cmd(
    root: Path = typer.Argument(..., help="Dataset root folder."),
    stages: str = typer.Option("postproc,track", "--stages", help="Comma-separated: postproc, track."),
    workers: int = typer.Option(2, "--workers", help="Local worker processes (one thread each)."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="An existing Dask scheduler (tcp://host:8786, tls://…) instead of a local cluster."
    ),
    memory: str = typer.Option(
        "auto",
        "--memory-per-worker",
        help="Local workers' memory limit (e.g. 4GiB; auto: RAM / workers); a worker "
        "over it is restarted and its session retried once.",
    ),
    video: bool = typer.Option(True, "--video/--no-video", help="track writes report/overlay.mp4 (as `kinlab track`)."),
    retry_failed: bool = typer.Option(
        False, "--retry-failed", help="Also retry stages that failed before on the same inputs."
    ),
    dashboard: bool = typer.Option(False, "--dashboard", help="Serve the Dask dashboard on 127.0.0.1:8787."),
    as_json: bool = typer.Option(False, "--json", help="Print the run's summary as JSON."),
) -> None:
    """Run every missing or out-of-date stage of every session on Dask (idempotent, resumable)."""
    from dataset.engine import RunOptions, run_dataset

    names = tuple(s.strip() for s in stages.split(",") if s.strip())
    summ = run_dataset(
        root,
        RunOptions(
            stages=names,
            workers=workers,
            scheduler=scheduler,
            memory=memory,
            video=video,
            retry_failed=retry_failed,
            dashboard=dashboard,
            progress=not as_json,
        ),
    )
    if as_json:
        typer.echo(json.dumps(summ, indent=1))
    if summ["failed"]:
        sys.exit(1)  # some session is not finished (the table above says why)


@app.command("select")
def select_cmd(
    root: Path = typer.Argument(..., help="Dataset root folder."),
    override: list[str] = typer.Option(
        [],
        "--override",
        help="SUBJECT/MOTION=SESSION (e.g. S1/M2=S1_M02_T3): pick this "
        "trial whatever the scores; SUBJECT/MOTION= removes it.",
    ),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Best of the trials per subject × motion by MOCAP quality (thesis §6.4.3), runner-up and margin."""
    from dataset.selection import print_selection, select

    sel = select(root, override, progress=not as_json)
    if as_json:
        typer.echo(json.dumps(sel, indent=1))
        return
    print_selection(sel)


@app.command("report")
def report_cmd(
    root: Path = typer.Argument(..., help="Dataset root folder."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder (index.html, PNGs, CSVs)."),
    all_trials: bool = typer.Option(
        False,
        "--all-trials",
        help="Table 6.3 over every tracked trial (default: the selected "
        "trial of each subject × motion, as the thesis).",
    ),
) -> None:
    """One static HTML page: Table 6.3 (motions × subjects OAE, thesis beside), JAE, error curves, MOCAP
    quality and drops, calibration residuals per day, missing sessions."""
    from dataset.report import write_report

    p = write_report(root, out, all_trials=all_trials)
    typer.echo(f"{p}")


def register(root_app: typer.Typer) -> None:
    """Add ``dataset`` (sub-app) to the kinlab console."""
    root_app.add_typer(app, name="dataset")
