"""``kinlab mocap ...`` and ``kinlab postproc ...`` commands (imports kept light: heavy ones inside)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

mocap_app = typer.Typer(
    help="Inspect, clean and self-test MOCAP marker files (TRC, C3D).", no_args_is_help=True, add_completion=False
)


def _echo_json(obj: object) -> None:
    typer.echo(json.dumps(obj, indent=2, sort_keys=False))


@mocap_app.command("info")
def info(
    file: Path = typer.Argument(..., help="A .trc or .c3d file."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Frames, rate, markers, units, axes and per-marker availability of a MOCAP file."""
    from postproc.mocapfile import read_mocap
    from postproc.quality import availability_summary

    d = read_mocap(file)  # prints the file's notes (contradictions) as warnings on stderr
    summ = availability_summary(d)
    out = {
        "file": str(file),
        "format": d.source_format,
        "frames": d.n_frames,
        "markers": d.n_markers,
        "rate_hz": d.rate_hz,
        "first_frame": d.first_frame,
        "duration_s": round(d.duration_s, 4),
        "units_in_file": d.source_units,
        "units": "mm",
        "up_axis": d.up_axis,
        "up_axis_source": d.up_axis_source,
        "percent_present": round(summ["percent_present"], 2),
        "notes": list(d.notes),
        "per_marker": summ["per_marker"],
    }
    if as_json:
        _echo_json(out)
        return
    from rich.console import Console
    from rich.table import Table

    con = Console()
    con.print(
        f"[bold]{file}[/bold]  {d.source_format.upper()}  {d.n_frames} frames x {d.n_markers} markers "
        f"@ {d.rate_hz:g} Hz (first frame {d.first_frame}, {d.duration_s:.2f} s), units {d.source_units} -> mm, "
        f"up {d.up_axis} ({d.up_axis_source}); {out['percent_present']:.1f} % samples present"
    )
    tab = Table("marker", "% present", "gaps", "longest gap (frames)")
    for m in summ["per_marker"]:
        tab.add_row(m["marker"], f"{m['percent_present']:.1f}", str(m["gaps"]), str(m["longest_gap_frames"]))
    con.print(tab)


@mocap_app.command("clean")
def clean_cmd(
    file: Path = typer.Argument(..., help="A .trc or .c3d file (never modified)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output .trc or .c3d (must differ from the input)."),
    markerset: Path | None = typer.Option(None, "--markerset", help="Marker-set YAML (joint: markers)."),
    max_gap_s: float = typer.Option(1.0, "--max-gap", help="Longest gap (s) filled; longer ones stay missing."),
    as_json: bool = typer.Option(False, "--json", help="Print the cleaning report as JSON."),
) -> None:
    """Reject phantoms/spikes/swaps, fill gaps, write a cleaned copy (+ OUT.status.json provenance)."""
    import dataclasses

    from postproc.clean import CleanParams, clean
    from postproc.errors import PostprocError
    from postproc.gapfill import FillParams
    from postproc.markerset import load_markerset
    from postproc.mocapfile import read_mocap, write_mocap
    from postproc.quality import quality_report

    if out.suffix.lower() not in (".trc", ".c3d"):
        raise PostprocError(f"{out}: output must end in .trc or .c3d")
    if out.resolve() == file.resolve():
        raise PostprocError(f"{out}: refusing to overwrite the input file; choose another output name")
    if out.exists():
        raise PostprocError(f"{out} already exists; choose a new output name (kinlab never overwrites)")
    d = read_mocap(file)
    ms = load_markerset(markerset) if markerset else None
    params = CleanParams(fill=dataclasses.replace(FillParams(), max_gap_s=max_gap_s))
    cr = clean(d, ms, params)
    write_mocap(cr.data, out)
    prov = out.with_suffix(out.suffix + ".status.json")
    from postproc.status import NAMES

    q = quality_report(cr, ms)
    prov.write_text(
        json.dumps(
            {
                "input": str(file),
                "output": str(out),
                "report": cr.report,
                "quality": q,
                "status_codes": NAMES,
                "markers": list(cr.data.labels),
                "swaps": [list(x) for x in cr.swaps],
                "phantom_columns": list(cr.phantom_columns),
                "status": cr.status.T.tolist(),
            }
        )
    )
    if as_json:
        _echo_json({"output": str(out), "provenance": str(prov), "report": cr.report, "score": q["score"]})
    else:
        r = cr.report
        typer.echo(
            f"{out}: {r['markers']} markers x {r['frames']} frames; phantom columns removed "
            f"{r['phantom_columns']}, swaps repaired {r['swaps_repaired']}, rejected {r['rejected_spike']} "
            f"spike + {r['rejected_distance']} distance samples ({r['rejected_percent']} %), filled "
            f"{r['filled']}, left missing {r['left_missing']}; score {q['score']}; provenance {prov}"
        )


@mocap_app.command("selftest")
def selftest_cmd(
    file: Path = typer.Argument(..., help="A .trc or .c3d file."),
    gaps: int = typer.Option(40, "--gaps", help="Gaps cut per gap length."),
    seed: int = typer.Option(0, "--seed"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Cut synthetic gaps (0.05–1 s) into your measured samples and report fill RMSE (mm) per method."""
    import numpy as np

    from postproc.mocapfile import read_mocap
    from postproc.selftest import DEFAULT_GAPS_S, format_table, selftest_gaps, summarize

    d = read_mocap(file)
    from rich.console import Console
    from rich.progress import Progress

    with Progress(console=Console(stderr=True), transient=True) as p:
        task = p.add_task("cutting and filling gaps", total=gaps * len(DEFAULT_GAPS_S))
        per_gap = selftest_gaps(d, np.random.default_rng(seed), n_gaps=gaps, progress=lambda: p.advance(task))
    rows = summarize(per_gap)
    if as_json:
        import dataclasses

        _echo_json(
            {
                "rows": [dict(dataclasses.asdict(r), accepted_share=r.coverage) for r in rows],
                "gaps": [dataclasses.asdict(g) for g in per_gap],
            }
        )
        return
    typer.echo(
        format_table(
            rows,
            f"{file}: gap-fill self-test ({d.n_frames} frames x {d.n_markers} markers "
            f"@ {d.rate_hz:g} Hz, seed {seed}); RMSE mm on the gaps every method filled",
        )
    )


@mocap_app.command("best")
def best_cmd(
    files: list[Path] = typer.Argument(..., help="Two or more trials of one motion (.trc/.c3d)."),
    markerset: Path | None = typer.Option(None, "--markerset"),
) -> None:
    """Score several trials by MOCAP quality after cleaning and name the best (thesis §6.4.3)."""
    from postproc.clean import clean, is_unlabelled
    from postproc.markerset import choose_markerset, load_markerset
    from postproc.mocapfile import read_mocap
    from postproc.quality import trial_score

    ms_user = load_markerset(markerset) if markerset else None
    scores = []
    for f in files:
        d = read_mocap(f)
        try:
            ms = choose_markerset(tuple(n for n in d.labels if not is_unlabelled(n)), str(f), ms_user)
        except Exception:
            ms = None
        scores.append((trial_score(clean(d, ms), ms), f))
    for s, f in sorted(scores, key=lambda x: -x[0]):
        typer.echo(f"{s:8.2f}  {f}")
    typer.echo(f"best: {max(scores, key=lambda x: x[0])[1]}")


def postproc_cmd(
    session: Path = typer.Argument(..., help="Session folder (with capture.mcap)."),
    mocap: Path | None = typer.Option(None, "--mocap", help="MOCAP file (default: mocap.c3d/trc in SESSION)."),
    calibration: Path | None = typer.Option(None, "--calibration", help="calibration.yaml"),
    markerset: Path | None = typer.Option(None, "--markerset", help="Marker-set YAML."),
    latency: Path | None = typer.Option(
        None,
        "--latency",
        help="latency.yaml of a sync gesture (`kinlab calibrate latency`; default: the calibration's).",
    ),
    no_refine: bool = typer.Option(False, "--no-refine", help="Skip the depth-consistency refinement."),
    no_long_fill: bool = typer.Option(
        False,
        "--no-long-fill",
        help="Leave gaps longer than the cleaning's "
        "limit unfilled (default: PCA over the whole trial on trials ≥ 20 s, "
        "where checked).",
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing groundtruth.mcap."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Build groundtruth.mcap (cleaned markers, joints in the camera frame at Kinect times), subject.yaml,
    report/quality.json and report/marker_availability.png."""
    from postproc.groundtruth import Options, json_safe, run

    rep = run(
        session,
        Options(
            mocap=mocap,
            calibration=calibration,
            markerset=markerset,
            refine=not no_refine,
            latency=latency,
            long_fill=not no_long_fill,
            force=force,
            progress=not as_json,
        ),
    )
    if as_json:
        typer.echo(json.dumps(json_safe(rep), indent=2, allow_nan=False, default=str))
        return
    c = rep["clock"]["final"]
    ref = rep["refinement"]
    typer.echo(
        f"{rep['groundtruth']}: {rep['kinect']['frames']} Kinect frames, joints flags {rep['kinect']['joint_flags']}"
    )
    env = rep["clock"]["lower_envelope"]
    typer.echo(
        f"clock ({c['method']}): offset {c['offset_ns'] / 1e9:.6f} s, drift {c['drift_ppm']:.2f} ppm from "
        f"{c['n_events']} events; lower envelope {(env['offset_ns'] - c['offset_ns']) / 1e6:+.3f} ms, "
        f"first-frame method {(rep['clock']['first_frame_host_ns_firstframe'] - c['offset_ns']) / 1e6:+.3f} ms"
    )
    lat = rep.get("latency") or {}
    if lat:
        typer.echo(
            f"Kinect stamp latency applied: {lat['applied_ms']:+.3f} ms ({lat['source']}; {lat.get('verdict', '')})"
        )
    if ref:
        typer.echo(f"per-trial check: {ref['offset_ms']:+.3f} ms ± {ref['sigma_ms']:.3f} ms ({ref['frames']} frames)")
    typer.echo(
        f"quality score {rep['quality']['score']}, measured {rep['quality']['percent_measured']} %, "
        f"{rep['cleaning']['phantom_columns']} phantom columns, {rep['cleaning']['swaps_repaired']} swaps; "
        f"report {Path(rep['availability_png']).parent / 'quality.json'}"
    )


def register(app: typer.Typer) -> None:
    """Add ``mocap`` (sub-app) and ``postproc`` to the kinlab console."""
    app.add_typer(mocap_app, name="mocap")
    app.command("postproc")(postproc_cmd)
