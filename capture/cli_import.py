"""``kinlab import utd-mhad …`` and ``kinlab import png …`` (docs/importers.md).

Registered from :func:`capture.cli.register`. Module-level imports stay light.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer


def _warn_reference(name: str, summary: dict) -> None:
    ref = summary.get("reference")
    if ref and ref.get("missing"):
        print(
            f"kinlab import: warning: {name}: {ref['missing']} reference joint-frames flagged missing (flag 2,"
            f" excluded from scores): non-finite {ref['nonfinite']}, zero/behind the camera {ref['invalid']},"
            f" frozen {ref['frozen']} (identical for >= {ref['frozen_frames']} frames);"
            f" {ref['frames_with_missing_14']} frames lack at least one of the 14 joints",
            file=sys.stderr,
        )


def _progress():
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[fps]:>6.0f} frames/s"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )


def import_utd_mhad(
    path: Path, out: Path, force: bool = False, frozen_frames: int = 3, compression: str = "zstd"
) -> list[dict]:
    """Import one UTD-MHAD sequence (PATH a ``*_depth.mat``) or a folder of them; returns session summaries."""
    import time

    from capture.importers import utd_mhad
    from capture.importers.errors import ImportInputError
    from capture.importers.output import DATASET_INDEX, atomic_output, write_session
    from capture.version import version

    path = Path(path)
    if frozen_frames < 1:
        raise ImportInputError(f"--frozen-frames {frozen_frames}: must be at least 1")
    if path.is_file():
        seq = utd_mhad.read_sequence(path, frozen_frames)
        with atomic_output(out, force) as tmp:
            s = write_session(seq, tmp, compression=compression)
        _warn_reference(seq.name, s)
        print(
            f"kinlab import: {path.name} -> {out}: {s['frames']} frames {s['width']}x{s['height']},"
            f" reference {utd_mhad.DATASET} kinect-sdk skeleton",
            file=sys.stderr,
        )
        return [s]
    if not path.is_dir():
        raise ImportInputError(f"{path}: no such file or folder; give a UTD-MHAD *_depth.mat file or a folder of them")
    files = utd_mhad.find_sequences(path)
    summaries: list[dict] = []
    with atomic_output(out, force) as tmp, _progress() as prog:
        task = prog.add_task("importing UTD-MHAD", total=len(files), fps=0.0)
        t0, frames = time.perf_counter(), 0
        for f in files:
            seq = utd_mhad.read_sequence(f, frozen_frames)
            prog.update(task, description=f"importing {seq.name}")
            s = write_session(seq, tmp / seq.name, compression=compression)
            s["source_files"] = seq.provenance["source_files"]
            summaries.append(s)
            frames += s["frames"]
            prog.update(task, advance=1, fps=frames / max(time.perf_counter() - t0, 1e-9))
        (tmp / DATASET_INDEX).write_text(
            json.dumps(
                {
                    "kinlab_import": "utd-mhad",
                    "dataset": utd_mhad.DATASET,
                    "licence": utd_mhad.LICENCE,
                    "source_dir": str(path.resolve()),
                    "software_version": version(),
                    "sessions": summaries,
                },
                indent=1,
            )
            + "\n"
        )
    for s in summaries:
        _warn_reference(s["name"], s)
    n_missing = sum(s.get("reference", {}).get("missing", 0) for s in summaries)
    print(
        f"kinlab import: {path} -> {out}: {len(summaries)} sessions, {sum(s['frames'] for s in summaries)} frames;"
        f" reference joint-frames flagged missing: {n_missing}",
        file=sys.stderr,
    )
    return summaries


def register(app: typer.Typer) -> None:
    imp = typer.Typer(
        help="Import other people's recordings (UTD-MHAD, depth PNG folders) as kinlab sessions.", no_args_is_help=True
    )

    @imp.command("utd-mhad")
    def utd_cmd(
        path: Path = typer.Argument(..., help="A UTD-MHAD a<A>_s<S>_t<T>_depth.mat (skeleton beside it), or a folder."),
        out: Path = typer.Option(..., "-o", "--out", help="New session folder (file) or dataset folder (folder)."),
        force: bool = typer.Option(False, "--force", help="Replace an earlier import's output."),
        frozen_frames: int = typer.Option(
            3, "--frozen-frames", help="A reference joint identical for this many frames is frozen (missing)."
        ),
        compression: str = typer.Option("zstd", "--compression", help="zstd | zstd:LEVEL | lz4 | none."),
    ) -> None:
        """UTD-MHAD depth + Kinect SDK skeleton -> session(s) with groundtruth.mcap (source kinect-sdk)."""
        import_utd_mhad(path, out, force, frozen_frames, compression)

    @imp.command("png")
    def png_cmd(
        depth_dir: Path = typer.Argument(..., help="Folder of 16-bit depth PNGs, numbered consecutively."),
        out: Path = typer.Option(..., "-o", "--out", help="New session folder."),
        intrinsics: Path | None = typer.Option(
            None, "--intrinsics", help="YAML/JSON with fx fy cx cy [dist] (default: Kinect v1 nominal, with a warning)."
        ),
        colour: Path | None = typer.Option(
            None, "--colour", "--color", help="Folder of colour images, same numbering."
        ),
        timestamps: Path | None = typer.Option(
            None, "--timestamps", help="Text file: seconds per frame, or 'seconds name' lines."
        ),
        joints: Path | None = typer.Option(
            None, "--joints", help="Reference joints (.csv or .npz, docs/importers.md)."
        ),
        joints_source: str = typer.Option(
            "reference", "--joints-source", help="Who measured the joints (kinect-sdk, mocap, …)."
        ),
        fps: float = typer.Option(30.0, "--fps", help="Frame rate when there is no timestamps file."),
        depth_scale: float = typer.Option(1000.0, "--depth-scale", help="Depth PNG units per metre (TUM RGB-D: 5000)."),
        segmented: bool = typer.Option(False, "--segmented/--not-segmented", help="Background already removed."),
        subject: str = typer.Option("", "--subject", help="Subject id."),
        motion: str = typer.Option("", "--motion", help="Motion/action id."),
        trial: str = typer.Option("", "--trial", help="Trial number."),
        dataset: str = typer.Option("", "--dataset", help="Dataset name (provenance)."),
        licence: str = typer.Option("", "--licence", help="Licence terms of the data (provenance)."),
        force: bool = typer.Option(False, "--force", help="Replace an earlier import's output."),
        frozen_frames: int = typer.Option(
            3, "--frozen-frames", help="A joint identical for this many frames is frozen."
        ),
        compression: str = typer.Option("zstd", "--compression", help="zstd | zstd:LEVEL | lz4 | none."),
    ) -> None:
        """A folder of 16-bit depth PNGs (+ colour, timestamps, intrinsics, joints) -> one session."""
        from capture.importers import pngfolder
        from capture.importers.errors import ImportInputError
        from capture.importers.output import atomic_output, write_session

        if frozen_frames < 1:
            raise ImportInputError(f"--frozen-frames {frozen_frames}: must be at least 1")
        seq = pngfolder.read_folder(
            depth_dir,
            intrinsics=intrinsics,
            colour_dir=colour,
            timestamps=timestamps,
            joints=joints,
            joints_source=joints_source,
            fps=fps,
            depth_scale=depth_scale,
            segmented=segmented,
            session={"subject": subject, "motion": motion, "trial": trial},
            dataset=dataset,
            licence=licence,
            frozen_frames=frozen_frames,
            warn=lambda msg: print(f"kinlab import: warning: {msg}", file=sys.stderr),
        )
        with atomic_output(out, force) as tmp, _progress() as prog:
            task = prog.add_task(f"importing {depth_dir.name}", total=seq.n_frames, fps=0.0)
            import time

            t0 = time.perf_counter()
            s = write_session(
                seq,
                tmp,
                compression=compression,
                on_frame=lambda i: prog.update(task, advance=1, fps=(i + 1) / max(time.perf_counter() - t0, 1e-9)),
            )
        _warn_reference(out.name, s)
        print(
            f"kinlab import: {depth_dir} -> {out}: {s['frames']} frames {s['width']}x{s['height']}"
            + (f", reference joints ({joints_source})" if joints else ""),
            file=sys.stderr,
        )

    app.add_typer(imp, name="import")
