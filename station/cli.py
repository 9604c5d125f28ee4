"""``kinlab station``, ``kinlab check``, ``kinlab qc``, ``kinlab ls``, ``kinlab protocol`` (docs/recording.md).

Module-level imports stay light so ``kinlab --help`` is fast.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import typer


def _protocol(path: Path | None):
    from station.protocol import default_protocol, load_protocol

    return load_protocol(path) if path is not None else default_protocol()


def _is_fd(stream, fd: int) -> bool:  # noqa: ANN001 — a text stream (a test's capture has no descriptor)
    try:
        return stream.fileno() == fd
    except (AttributeError, OSError, ValueError):
        return False


def register(app: typer.Typer) -> None:
    from capture.preview import register_addon
    from station.livetrack import factory as live_tracker

    register_addon("track", live_tracker)  # `kinlab record --preview … --track` (capture never imports the tracker)

    @app.command("check")
    def check_cmd(
        protocol: Path | None = typer.Argument(
            None, help="Protocol file (default: the thesis protocol, device openni)."
        ),
        device: str | None = typer.Option(None, "--device", "-d", help="Check this device instead of the protocol's."),
        fast: bool = typer.Option(False, "--fast", help="Only the file checks (output, disk, calibration, subject)."),
        window: float = typer.Option(1.0, "--window", help="Seconds of frames to measure the sensor's rate on."),
        timeout: float = typer.Option(10.0, "--timeout", help="No frame for this long = the sensor does not stream."),
        as_json: bool = typer.Option(False, "--json", help="Machine-readable output."),
    ) -> None:
        """Pre-trial checks: sensor streaming at its rate, registration, MOCAP link, disk, calibration, subject.

        Exit status 0 when nothing failed (warnings allowed), 1 when a check failed.
        """
        import json

        from station import checks
        from station.errors import StationError

        if window <= 0 or timeout <= 0:
            raise StationError(f"--window {window} / --timeout {timeout}: must be > 0")
        p = _protocol(protocol)
        json_out = sys.stdout
        if as_json and _is_fd(sys.stdout, 1):  # the JSON alone on stdout: native drivers print there
            # (libfreenect's OpenNI2 driver "OpenNI2-FreenectDriver: Using libfreenect ...", fakenect at the
            # dump's end, also at exit), so file descriptor 1 becomes stderr for everything else here
            sys.stdout.flush()
            json_out = os.fdopen(os.dup(1), "w")
            os.dup2(2, 1)
        res = checks.fast_checks(p) if fast else checks.all_checks(p, device=device, window_s=window, timeout_s=timeout)
        failed = any(r.status == "fail" for r in res)
        if as_json:
            print(json.dumps({"ok": not failed, "checks": [r.to_dict() for r in res]}, indent=1), file=json_out)
            json_out.flush()
        else:
            from rich.console import Console

            Console().print(checks.render_table(res, f"pre-trial checks: {p.source or 'default protocol'}"))
            print("all checks passed" if not failed else "a check FAILED: see 'what to do'")
        sys.exit(1 if failed else 0)

    @app.command("qc")
    def qc_cmd(
        session: Path = typer.Argument(..., help="Session folder (or its capture.mcap)."),
        as_json: bool = typer.Option(False, "--json", help="Machine-readable output."),
        mocap_rate: float | None = typer.Option(
            None, "--mocap-rate", help="MOCAP rate, Hz (default: from the session)."
        ),
        write: bool = typer.Option(True, "--write/--no-write", help="Write qc.json beside the capture."),
    ) -> None:
        """Quick QC of a recorded trial (seconds): frames, MOCAP reports, person in view, verdict."""
        import json

        from capture.jsonsafe import json_safe
        from station.qc import format_report, quick_qc, write_report

        rep = quick_qc(session, mocap_rate_hz=mocap_rate)
        if write:
            write_report(rep, rep.session)
        print(json.dumps(json_safe(rep.to_dict()), indent=1) if as_json else format_report(rep))

    @app.command("ls")
    def ls_cmd(
        root: Path = typer.Argument(..., help="Folder holding session folders."),
        as_json: bool = typer.Option(False, "--json", help="Machine-readable output."),
    ) -> None:
        """Sessions under ROOT, newest first: subject, motion, trial, duration, drops, QC, stages done."""
        import json

        from station.ls import list_sessions, render

        rows = list_sessions(root)
        if as_json:
            print(json.dumps([r.to_dict() for r in rows], indent=1))
        else:
            from rich.console import Console

            Console().print(render(rows, str(root)))

    proto = typer.Typer(help="Protocol files of the recording station.", no_args_is_help=True)

    @proto.command("init")
    def init_cmd(
        path: Path = typer.Argument(..., help="New protocol file."),
        subject: str = typer.Option("S1", help="Subject id."),
        device: str = typer.Option("openni", help="Device spec (as kinlab record --device)."),
        mocap: str = typer.Option("none", help="MOCAP link: none | serial:PORT."),
        output: str = typer.Option("sessions", help="Output root (relative to the protocol file)."),
    ) -> None:
        """Write the thesis protocol (M01-M22, three trials each) to PATH, to edit."""
        from station.errors import StationError
        from station.protocol import default_protocol_text, parse_protocol

        if path.exists():
            raise StationError(f"{path} exists; kinlab does not overwrite it: choose a new file name")
        text = default_protocol_text(subject=subject, device=device, mocap=mocap, output=output)
        parse_protocol(text, str(path), path.resolve().parent)  # the options are valid
        path.write_text(text)
        print(f"kinlab protocol init: {path}: {subject}, 22 motions x 3 trials", file=sys.stderr)

    @proto.command("show")
    def show_cmd(path: Path = typer.Argument(..., help="Protocol file.")) -> None:
        """Validate a protocol file and list its trials in recording order."""
        p = _protocol(path)
        plan = p.plan()
        print(f"{path}: subject {p.subject}, {len(plan)} trials, output {p.output}, device {p.device}, mocap {p.mocap}")
        for t in plan:
            print(f"  {t.session_name(p.subject):<14} {t.instruction[:60]}")

    app.add_typer(proto, name="protocol")

    @app.command("station")
    def station_cmd(
        protocol: Path = typer.Argument(..., help="Protocol file (kinlab protocol init makes one)."),
        checks: bool = typer.Option(True, "--checks/--no-checks", help="Run the pre-trial checks."),
        window: float = typer.Option(1.0, "--window", help="Seconds of frames for the sensor rate check."),
    ) -> None:
        """The guided protocol run: next motion, start/stop, quick QC, redo, note, skip, resume."""
        from station.app import Station
        from station.protocol import load_protocol

        p = load_protocol(protocol)
        code = Station(p, run_checks=checks, check_window_s=window).run()
        sys.exit(code)
