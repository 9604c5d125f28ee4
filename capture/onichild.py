"""``kinlab record --device openni:FILE.oni`` (and a live ``openni`` sensor) runs the recording in a child process.

The OpenNI2 runtime can crash (SIGSEGV) on a damaged ``.oni``, and whether it does depends on the
timing of its playback thread: a first read of the file (``probe_recording``) can pass and the
recording's own read crash. In a child that is a clear :class:`CaptureError` naming the file (exit 2)
instead of a core dump; the partial capture the crashed child left is removed (its source, the
``.oni``, is unchanged), so no later stage takes it for a recording. The child's output is relayed
line by line (status line, messages); its own errors come back as the same one-line message.
``KINLAB_ONI_CHILD=1`` marks the child (it records in-process; the probe is not needed there).
"""

from __future__ import annotations

import codecs
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from capture.errors import CaptureError
from capture.sessionfiles import CAPTURE as CAPTURE_FILE

CHILD_ENV = "KINLAB_ONI_CHILD"
_ROOMS = {"labsim", "capture", "calibration", "postproc", "tracker", "station", "dataset"}  #: kinlab's rooms
STATUS_TTY_ENV = "KINLAB_STATUS_TTY"  #: set for the child when our stderr is a terminal (capture/statusline.py)
_CODE = "import sys; from capture.onichild import child_main; child_main(sys.argv[1], sys.argv[2])"


def oni_playback_path(device: str) -> Path | None:
    """The recording's path when ``device`` is ``openni:FILE.oni`` (or ``openni:`` an existing file), else None."""
    prefix, _, rest = device.partition(":")
    if prefix.strip() != "openni" or not rest:
        return None
    return Path(rest) if rest.lower().endswith(".oni") or Path(rest).is_file() else None


def openni_source(device: str) -> Path | str | None:
    """What a ``--device`` records through the OpenNI2 runtime: the .oni's path (:func:`oni_playback_path`),
    the device spec for a live sensor (``openni`` / ``openni:URI``), else None (no native runtime)."""
    oni = oni_playback_path(device)
    if oni is not None:
        return oni
    return device.strip() if device.partition(":")[0].strip() == "openni" else None


def supervised() -> bool:
    """True in the child (record in-process there)."""
    return os.environ.get(CHILD_ENV) == "1"


def _relay(fd: int, out) -> None:  # noqa: ANN001 — a text stream
    dec = codecs.getincrementaldecoder("utf-8")(errors="replace")
    while True:
        try:
            b = os.read(fd, 65536)
        except OSError:
            break
        if not b:
            break
        out.write(dec.decode(b))
        out.flush()
    rest = dec.decode(b"", final=True)
    if rest:
        out.write(rest)
        out.flush()


def record_in_child(oni: Path | str, out_dir: Path, record_kwargs: dict) -> None:
    """Run ``capture.cli._record(out_dir, **record_kwargs)`` in a child Python and take on its outcome.

    ``oni``: the .oni played back, or the spec of a live OpenNI2 sensor (a str, e.g. ``"openni"``).
    A child killed by a signal is ``CaptureError`` naming ``oni`` and the signal (a playback's partial
    capture is removed: the file is still there to record again; a live sensor's is kept, unclosed, for
    ``kinlab repair``: those frames cannot be recorded again); its ``CaptureError``
    (or OSError) is re-raised here with the same message; SIGINT (Ctrl-C, or the station's stop key, which
    signals this process only) is passed on to the child and stops its recording as without a child.
    """
    out_file = out_dir / CAPTURE_FILE
    had_dir, had_file = out_dir.exists(), out_file.exists()
    root = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ, **{CHILD_ENV: "1", "KINLAB_ONI_PROBE": "0"})
    if sys.stderr.isatty():  # the child's stderr is a pipe to us: draw its status line as on our terminal
        env[STATUS_TTY_ENV] = "1"
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    kw = {"out_dir": str(out_dir), **record_kwargs}
    with tempfile.TemporaryDirectory(prefix="kinlab-oni-") as td:
        status = Path(td) / "status.json"
        p = subprocess.Popen(
            [sys.executable, "-c", _CODE, json.dumps(kw), str(status)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        child_out, child_err = p.stdout, p.stderr
        if child_out is None or child_err is None:  # stdout=PIPE, stderr=PIPE above
            raise CaptureError("the .oni playback child has no output pipes")
        relays = [
            threading.Thread(target=_relay, args=(child_out.fileno(), sys.stdout), daemon=True),
            threading.Thread(target=_relay, args=(child_err.fileno(), sys.stderr), daemon=True),
        ]
        for t in relays:
            t.start()
        main = threading.current_thread() is threading.main_thread()
        old = {}
        if main:  # SIGINT / SIGTERM are passed on: the child stops its recording, we wait for it
            # (a terminal's Ctrl-C reaches the child twice, from the terminal and from here: the recorder's
            # stop is idempotent; the station signals only this process, so without this the child recorded on)
            old[signal.SIGINT] = signal.signal(signal.SIGINT, lambda s, f: p.send_signal(signal.SIGINT))
            old[signal.SIGTERM] = signal.signal(signal.SIGTERM, lambda s, f: p.terminate())
        try:
            rc = p.wait()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            for t in relays:
                t.join(timeout=5.0)
            child_out.close()
            child_err.close()
        doc = json.loads(status.read_text()) if status.is_file() else {}
    if rc < 0 and doc.get("done"):
        print(
            f"kinlab record: warning: the OpenNI2 runtime crashed ({_signame(rc)}) after the recording was closed;"
            f" {out_file} is complete",
            file=sys.stderr,
        )
        return
    if rc < 0 and not isinstance(oni, Path):  # a live sensor: keep what was recorded
        if out_file.exists() and not had_file:
            raise CaptureError(
                f"recording from device '{oni}': the OpenNI2 runtime crashed ({_signame(rc)}) during the recording;"
                f" {out_file} holds the frames written before the crash but was not closed (every later stage"
                f" calls it incomplete): `kinlab repair {out_dir} -o NEW_FOLDER` makes a complete copy of them."
                " Check the sensor (and its driver) and record the trial again"
            )
        if not had_dir and out_dir.is_dir() and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise CaptureError(
            f"recording from device '{oni}': the OpenNI2 runtime crashed ({_signame(rc)}) before the recording"
            " began; nothing was recorded. Check the sensor (and its driver) and try again"
        )
    if rc < 0:
        removed = ""
        if out_file.exists() and not had_file:
            out_file.unlink()
            removed = f" the partial {out_file} it left was removed;"
        if not had_dir and out_dir.is_dir() and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise CaptureError(
            f"recording {oni}: the OpenNI2 runtime crashed ({_signame(rc)}) while playing it back;{removed}"
            " nothing was recorded. The .oni is unchanged. Record it again: the runtime also crashes now and then"
            " on an intact file at --playback real on a busy machine; if it crashes every time (or at"
            " --playback fast), the file is damaged or truncated: re-export or copy the recording again"
        )
    if rc == 0:
        return
    if rc == 130:
        raise KeyboardInterrupt
    if doc.get("error"):
        raise CaptureError(doc["error"])
    raise SystemExit(rc)  # a traceback of the child was relayed above


def _signame(rc: int) -> str:
    try:
        return signal.Signals(-rc).name
    except ValueError:
        return f"signal {-rc}"


def child_main(kwargs_json: str, status_path: str) -> None:
    """Child side: record, write ``{"done": true}`` or ``{"error": MESSAGE}``; exits without interpreter
    teardown (the runtime is known to crash at exit after a playback)."""
    code = 1
    status = Path(status_path)
    try:
        kw = json.loads(kwargs_json)
        out_dir = Path(kw.pop("out_dir"))
        from capture.cli import _record

        try:
            _record(out_dir, **kw)
            status.write_text(json.dumps({"done": True}))
            code = 0
        except OSError as exc:  # as the dispatcher says it
            where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
            status.write_text(
                json.dumps(
                    {"error": f"{exc.strerror or exc}{where}; check the disk, the folder's permissions and the path"}
                )
            )
            code = 2
        except Exception as exc:
            # a room's own error (the --track add-on's is the station's): its message, as the dispatcher says it
            if not isinstance(exc, CaptureError) and type(exc).__module__.partition(".")[0] not in _ROOMS:
                raise
            status.write_text(json.dumps({"error": str(exc)}))
            code = 2
        except KeyboardInterrupt:
            code = 130
    except BaseException:  # noqa: BLE001 — relayed to the user as it would have been without a child
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)
