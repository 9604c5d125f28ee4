"""``kinlab mocap ...`` and ``kinlab postproc ...`` commands (imports kept light: heavy ones inside)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

mocap_app = typer.Typer(help="Inspect, clean and self-test MOCAP marker files (TRC, C3D).",
                        no_args_is_help=True, add_completion=False)


def _echo_json(obj: object) -> None:
    typer.echo(json.dumps(obj, indent=2, sort_keys=False))


@mocap_app.command("info")
def info(file: Path = typer.Argument(..., help="A .trc or .c3d file."),
         as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table.")) -> None:
    """Frames, rate, markers, units, axes and per-marker availability of a MOCAP file."""
    from postproc.mocapfile import read_mocap
    from postproc.quality import availability_summary

    d = read_mocap(file)
    summ = availability_summary(d)
    out = {
        "file": str(file), "format": d.source_format, "frames": d.n_frames, "markers": d.n_markers,
        "rate_hz": d.rate_hz, "first_frame": d.first_frame, "duration_s": round(d.duration_s, 4),
        "units_in_file": d.source_units, "units": "mm", "up_axis": d.up_axis, "up_axis_source": d.up_axis_source,
        "percent_present": round(summ["percent_present"], 2), "notes": list(d.notes),
        "per_marker": summ["per_marker"],
    }
    if as_json:
        _echo_json(out)
        return
    from rich.console import Console
    from rich.table import Table

    con = Console()
    con.print(f"[bold]{file}[/bold]  {d.source_format.upper()}  {d.n_frames} frames x {d.n_markers} markers "
              f"@ {d.rate_hz:g} Hz (first frame {d.first_frame}, {d.duration_s:.2f} s), units {d.source_units} -> mm, "
              f"up {d.up_axis} ({d.up_axis_source}); {out['percent_present']:.1f} % samples present")
    for n in d.notes:
        con.print(f"note: {n}")
    tab = Table("marker", "% present", "gaps", "longest gap (frames)")
    for m in summ["per_marker"]:
        tab.add_row(m["marker"], f"{m['percent_present']:.1f}", str(m["gaps"]), str(m["longest_gap_frames"]))
    con.print(tab)


def register(app: typer.Typer) -> None:
    """Add ``mocap`` (sub-app) and ``postproc`` to the kinlab console."""
    app.add_typer(mocap_app, name="mocap")
