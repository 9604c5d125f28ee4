"""``kinlab record``, ``kinlab info``, ``kinlab repair`` (docs/capture.md).

Module-level imports stay light so ``kinlab --help`` is fast.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from capture.errors import CaptureError
from capture.sessionfiles import CAPTURE as CAPTURE_FILE


def _record(
    out_dir: Path,
    device: str,
    seconds: float | None,
    fps: float | None,
    subject: str,
    motion: str,
    trial: str,
    operator: str,
    buffer_mb: float,
    compression: str,
    mocap: str,
    background: float,
    policy: str,
    playback: str,
    stall_timeout: float,
    status: bool,
    preview: str | None = None,
    preview_rate: float = 5.0,
    track: bool = False,
    track_ref: str = "",
) -> None:
    from capture.devices import open_device
    from capture.errors import DiskFullError
    from capture.mocaplink import open_mocap_link
    from capture.recorder import Recorder, RecordingIncomplete, RecordOptions

    out_file = out_dir / CAPTURE_FILE
    if out_dir.exists() and not out_dir.is_dir():
        raise CaptureError(f"output {out_dir} is a file, not a folder: give a new session folder")
    if out_file.exists():
        raise CaptureError(
            f"{out_dir} already holds a capture ({out_file}); kinlab never overwrites a recording:"
            " choose a new session folder"
        )
    opts = RecordOptions(
        seconds=seconds,
        background_s=background,
        buffer_mb=buffer_mb,
        policy=policy,
        compression=compression,
        stall_timeout_s=stall_timeout,
        status=status,
        session=tuple(
            (k, v) for k, v in (("subject", subject), ("motion", motion), ("trial", trial), ("operator", operator)) if v
        ),
    )
    opts.validate()
    track_factory = _track_factory(track, preview, track_ref)
    dev_opts: dict = {"playback": playback}
    if fps is not None:
        if fps <= 0:
            raise CaptureError(f"--fps {fps}: must be > 0")
        dev_opts["fps"] = fps
    dev = open_device(device, **dev_opts)
    link = open_mocap_link(mocap)
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    pv = None
    if preview is not None:
        from capture.preview import Preview

        try:
            pv = Preview(preview, rate_hz=preview_rate)
            if track_factory is not None:
                pv.addons.append(track_factory(pv))
            pv.start()
        except BaseException:
            if created and out_dir.is_dir() and not any(out_dir.iterdir()):
                out_dir.rmdir()
            raise
        print(
            f"kinlab record: live preview on ws://{pv.host}:{pv.port} (Foxglove: Open connection, Foxglove WebSocket)",
            file=sys.stderr,
            flush=True,
        )
    rec = Recorder(
        dev,
        out_file,
        link=link,
        options=opts,
        device_spec=device,
        mocap_spec=mocap or "none",
        tap=None if pv is None else pv.offer,
    )
    if pv is not None:
        pv.sample = rec.sample
        pv.camera = lambda: rec.device_info
    try:
        result = rec.run()
    except BaseException:
        if created and out_dir.is_dir() and not any(out_dir.iterdir()):
            out_dir.rmdir()  # nothing was recorded: leave no empty session folder behind
        raise
    finally:
        if pv is not None:
            st = pv.stats()
            pv.stop()
            print(
                f"kinlab record: preview sent {st['sent']} images, latency (frame received -> sent)"
                f" median {st['latency_ms_median']:.1f} ms, p95 {st['latency_ms_p95']:.1f} ms",
                file=sys.stderr,
            )
            for a in pv.addons:
                print(f"kinlab record: {a.summary()}", file=sys.stderr)
    w = result.frames_written
    print(
        f"kinlab record: {out_file}: {result.stop_reason}; depth {w.get('depth', 0)} colour {w.get('color', 0)}"
        f" frames (background {w.get('background_depth', 0)}+{w.get('background_color', 0)}),"
        f" dropped {result.dropped}, late {result.late}, pairs {result.pairing['pairs']},"
        f" MOCAP sync events {result.sync_events}, {result.bytes_written / 1e6:.1f} MB",
        file=sys.stderr,
    )
    if result.mocap_lost:
        print(
            f"kinlab record: warning: the MOCAP link was lost during the trial ({result.mocap_lost});"
            " the Kinect recording continued, sync events stop there",
            file=sys.stderr,
        )
    if result.stop_reason == "disk_full":
        raise DiskFullError(result.stop_text)
    if result.stop_reason in ("device_stopped", "device_stalled"):
        raise RecordingIncomplete(
            f"recording stopped early: {result.stop_text}. The session {out_file} was closed cleanly and is"
            f" readable ({w.get('depth', 0)} depth, {w.get('color', 0)} colour frames); check the sensor and record"
            " the trial again"
        )
    if result.stop_reason in ("write_error", "grab_error"):
        raise CaptureError(f"recording failed: {result.stop_text}; what was written is in {out_file}")


def _track_factory(track: bool, preview: str | None, ref: str):
    """The live tracker's factory for ``--track`` (registered by the station room; capture never imports it)."""
    if not track:
        return None
    if preview is None:
        raise CaptureError("--track shows the tracker's live skeleton in the preview: add --preview HOST:PORT")
    from capture.preview import ADDONS, load_addon_ref

    if ref:
        return load_addon_ref(ref)
    if "track" not in ADDONS:
        raise CaptureError(
            "--track: the live tracker is not available in this program (the station room registers it;"
            " run `kinlab record`)"
        )
    return ADDONS["track"]


def register(app: typer.Typer) -> None:
    @app.command("record")
    def record(
        out_dir: Path = typer.Argument(..., help="New session folder; capture.mcap is written there."),
        device: str = typer.Option(
            ...,
            "--device",
            "-d",
            help="openni | openni:URI | openni:FILE.oni | pattern[:k=v,..] | replay:SESSION | sim...",
        ),
        seconds: float | None = typer.Option(None, "--seconds", help="Trial length (default: until Ctrl-C)."),
        fps: float | None = typer.Option(None, "--fps", help="Frame rate of pattern/sim devices."),
        subject: str = typer.Option("", "--subject", help="Subject id, e.g. S1."),
        motion: str = typer.Option("", "--motion", help="Motion id, e.g. M02."),
        trial: str = typer.Option("", "--trial", help="Trial number."),
        operator: str = typer.Option("", "--operator", help="Who recorded."),
        buffer_mb: float = typer.Option(
            192.0, "--buffer-mb", help="Bounded frame buffer (MB); 192 ≈ 4 s of 640x480 depth+colour at 30 Hz."
        ),
        compression: str = typer.Option("zstd", "--compression", help="zstd (level 1) | zstd:LEVEL | lz4 | none."),
        mocap: str = typer.Option("none", "--mocap", help="MOCAP link: none | serial:PORT."),
        background: float = typer.Option(0.0, "--background", help="Seconds of empty-scene background clip first."),
        policy: str = typer.Option("block", "--policy", help="Buffer full: block (count late) | drop-oldest."),
        playback: str = typer.Option("real", "--playback", help=".oni playback: real (original timing) | fast."),
        stall_timeout: float = typer.Option(2.0, "--stall-timeout", help="No frame for this long = device stopped."),
        status: bool = typer.Option(True, "--status/--no-status", help="Live status line on stderr."),
        preview: str | None = typer.Option(
            None,
            "--preview",
            help="Serve a live preview to Foxglove (WebSocket) on HOST:PORT, e.g. 127.0.0.1:8765 (docs/recording.md).",
        ),
        preview_rate: float = typer.Option(5.0, "--preview-rate", help="Preview images per second per stream."),
        track: bool = typer.Option(
            False,
            "--track",
            help="With --preview: also show the tracker's live skeleton (automatic initialisation; docs/recording.md).",
        ),
    ) -> None:
        """Record a Kinect trial (depth + colour, MOCAP sync events) into OUT_DIR/capture.mcap."""
        from capture.onichild import openni_source, record_in_child, supervised

        oni = openni_source(device)  # an .oni or a live sensor: through the native OpenNI2 runtime
        if oni is not None and not supervised():  # a crash of the native runtime must not end kinlab
            kw = dict(seconds=seconds, fps=fps, subject=subject, motion=motion, trial=trial, operator=operator)
            kw.update(buffer_mb=buffer_mb, compression=compression, mocap=mocap, background=background)
            kw.update(policy=policy, playback=playback, stall_timeout=stall_timeout, status=status)
            from capture.preview import ADDONS, addon_ref

            ref = addon_ref("track") if track and "track" in ADDONS else ""
            kw.update(preview=preview, preview_rate=preview_rate, track=track, track_ref=ref)
            record_in_child(oni, out_dir, dict(device=device, **kw))
            return
        _record(
            out_dir,
            device,
            seconds,
            fps,
            subject,
            motion,
            trial,
            operator,
            buffer_mb,
            compression,
            mocap,
            background,
            policy,
            playback,
            stall_timeout,
            status,
            preview,
            preview_rate,
            track,
        )

    @app.command("info")
    def info(
        session: Path = typer.Argument(..., help="Session folder or .mcap file."),
        as_json: bool = typer.Option(False, "--json", help="Machine-readable output."),
        frames: bool = typer.Option(False, "--frames", help="List every frame's index and timestamps."),
    ) -> None:
        """Topics, counts, duration, measured fps, drops, pairing and metadata of a session."""
        import json

        from capture.info import format_text, summarise

        s = summarise(session, with_frames=frames)
        if as_json:
            from capture.jsonsafe import json_safe

            print(json.dumps(json_safe(s), indent=1))
        else:
            print(format_text(s))

    @app.command("repair")
    def repair_cmd(
        source: Path = typer.Argument(..., help="Crashed session folder or .mcap file (never modified)."),
        out: Path = typer.Option(..., "-o", "--out", help="New .mcap file, or a new session folder."),
    ) -> None:
        """Rewrite a crashed capture into a complete, indexed file; the original is never touched."""
        from capture.repair import repair

        if out.suffix == ".mcap":
            dst = out
        else:
            if out.exists() and not out.is_dir():
                raise CaptureError(f"output {out} is a file: give a new .mcap file or a new session folder")
            dst = out / CAPTURE_FILE
            if dst.exists():
                raise CaptureError(f"{dst} already exists; kinlab never overwrites a recording: choose a new output")
            out.mkdir(parents=True, exist_ok=True)
        rep = repair(source, dst)
        if rep.lossless:
            state = "source was complete" if rep.was_complete else "source had no summary, every complete chunk kept"
        else:
            lost = "an unknown number of" if rep.messages_lost is None else str(rep.messages_lost)
            state = f"{lost} messages LOST in {len(rep.damaged)} unreadable ranges"
        print(
            f"kinlab repair: {rep.source} -> {rep.output}: {rep.messages} messages kept ({state}),"
            f" {rep.bytes_unreadable} unreadable bytes; metadata {rep.metadata}, attachments {rep.attachments}",
            file=sys.stderr,
        )
        for t, n in sorted(rep.topics.items()):
            print(f"  {t:<40} {n:7d}", file=sys.stderr)
        for t, n in rep.lost_topics:
            print(f"  lost: {t:<34} {n:7d}", file=sys.stderr)
        for d in rep.damaged[:10]:
            print(f"  unreadable: {d}", file=sys.stderr)
        if not rep.lossless:
            print(
                f"kinlab repair: warning: {rep.output} is readable but NOT the whole recording; the loss is recorded"
                " in its 'repair' metadata and every later stage will warn about it",
                file=sys.stderr,
            )

    from capture import cli_import  # `kinlab import …` (light: its heavy imports are inside the commands)

    cli_import.register(app)
