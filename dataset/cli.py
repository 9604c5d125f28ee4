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


@app.command("export")
def export_cmd(
    root: Path = typer.Argument(..., help="Dataset root folder."),
    out: Path = typer.Argument(..., help="Release folder to write (must not exist; --force: an empty one)."),
    key: Path = typer.Option(..., "--key", help="Pseudonym key file (subject id -> pseudonym); stays with the lab."),
    select: str = typer.Option("best", "--select", help="best: the selected trial per subject x motion; all."),
    colour: str = typer.Option("blur", "--colour", help="blur (faces pixelated), drop (depth only) or keep."),
    licence: Path | None = typer.Option(None, "--licence", help="Licence text to publish (e.g. CC BY 4.0)."),
    force: bool = typer.Option(False, "--force", help="Write into OUT although it exists (only if it is empty)."),
    add_to_key: bool = typer.Option(
        False, "--add-to-key", help="Create the key file or add new subjects to it (random unused pseudonyms)."
    ),
    face_model: Path | None = typer.Option(
        None, "--face-model", help="YuNet .onnx model for OpenCV's face detector (second opinion)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the export report as JSON."),
) -> None:
    """A de-identified release: faces blurred, pseudonyms, no names/hosts/serials/notes/paths, SHA256SUMS,
    README, licence, trials index (resumable: run it again after an interruption)."""
    from dataset.export import ExportOptions, export

    rep = export(
        root,
        out,
        ExportOptions(
            key=key,
            select=select,
            colour=colour,
            licence=licence,
            force=force,
            add_to_key=add_to_key,
            face_model=face_model,
            progress=not as_json,
        ),
    )
    if as_json:
        typer.echo(json.dumps(rep, indent=1))
        return
    for t in rep["per_trial"]:
        c = t["colour"]
        typer.echo(
            f"{t['trial']}: {', '.join(t['files'])}; colour {c['published']} published ({c['blurred']} blurred), "
            f"{sum(c['dropped'].values())} dropped; {len(t['changes'])} fields removed/rewritten"
        )
        for why, n in sorted(c["dropped"].items()):
            typer.echo(f"  dropped {n} colour frame(s): {why}")
        for note in (t["calibration_note"], t["mocap_note"]):
            if note:
                typer.echo(f"  {note}")
    for e in rep["left_out_sessions"]:
        _say(f"left out {e['session']}: {e['reason']}")
    _say(f"face detector: {rep['face_detector']}")
    typer.echo(f"{out}: {rep['trials']} trial(s); check it with `kinlab dataset verify {out} --key {key}`")


@app.command("verify")
def verify_cmd(
    out: Path = typer.Argument(..., help="Release folder made by `kinlab dataset export`."),
    key: Path | None = typer.Option(None, "--key", help="The lab's pseudonym key: no name in it may appear."),
    allow_faces: bool = typer.Option(False, "--allow-faces", help="A --colour keep release: skip the blur check."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Checksums, every trial opens and decodes, no name or deny-listed field, colour blurred where a head
    is visible; exit 1 with the list of problems."""
    from dataset.verify import verify

    res = verify(out, key, allow_faces, progress=not as_json)
    if as_json:
        typer.echo(json.dumps(res, indent=1))
    else:
        for w in res["warnings"]:
            _say(f"kinlab: warning: {w}")
        for p in res["problems"]:
            typer.echo(f"problem: {p}")
        typer.echo(
            f"{out}: {res['trials']} trial(s), {res['colour_frames']} colour frame(s), "
            f"{res['head_boxes_checked']} head box(es) checked: "
            + ("OK" if not res["problems"] else f"{len(res['problems'])} problem(s)")
        )
    if res["problems"]:
        sys.exit(1)


def register(root_app: typer.Typer) -> None:
    """Add ``dataset`` (sub-app) to the kinlab console."""
    root_app.add_typer(app, name="dataset")
