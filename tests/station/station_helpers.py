"""Helpers for station tests: the CLI in-process / as a subprocess, protocol files, a terminal driver."""

from __future__ import annotations

import datetime as _dt
import os
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|\x1b[()][AB0-9]|\x1b[=>]")


def run_cli(args, capsys) -> tuple[int, str, str]:
    """``kinlab ARGS`` in this process; (exit code, stdout, stderr)."""
    from kinlab.__main__ import main

    code = 0
    try:
        main([str(a) for a in args])
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


def run_sub(args, timeout=120) -> subprocess.CompletedProcess:
    """``python -m kinlab ARGS`` in a child process (OpenNI2 runtime: one device per process)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [PY, "-m", "kinlab", *map(str, args)], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout
    )


def sim_device(seconds: float = 0.4, background: float = 0.2, subject: str = "{subject}") -> str:
    return f"sim:subject={subject},motion={{motion}},trial={{trial}},seconds={seconds:g},background={background:g}"


def write_protocol(path: Path, **kw) -> Path:
    """A protocol file; keyword values are written as YAML (motions as a flow list)."""
    import yaml

    d = {"subject": "S1", "device": sim_device(), "background_s": 0.2, "output": "out", "motions": ["M02"], "trials": 1}
    d.update(kw)
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


def write_calibration(path: Path, date: _dt.datetime | None = None) -> Path:
    """A calibration.yaml in the layout of `kinlab calibrate extrinsics` (camera_info + T_world_camera + date)."""
    import yaml

    from calibration.camera import CameraModel, camera_info_dict

    d = camera_info_dict(CameraModel(640, 480, 525.0, 525.0, 319.5, 239.5))
    d.update(
        {
            "kinlab_calibration": 1,
            "date": (date or _dt.datetime.now(_dt.timezone.utc)).replace(microsecond=0).isoformat(),
            "method": "rigid",
            "board_id": "test",
            "T_world_camera": {"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 2500], [0, 0, 0, 1]]},
            "residuals": {"marker_rms_mm": 3.2},
        }
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(d))
    return path


class Terminal:
    """A program on a pseudo-terminal: keys sent, screen text read (ANSI stripped)."""

    def __init__(self, argv: list[str], cwd: Path, cols: int = 100, rows: int = 40) -> None:
        import fcntl
        import pty
        import struct
        import termios

        env = dict(os.environ, PYTHONPATH=str(REPO), TERM="xterm", COLUMNS=str(cols), LINES=str(rows))
        pid, fd = pty.fork()
        if pid == 0:  # child
            os.chdir(cwd)
            os.execve(PY, [PY, "-m", "kinlab", *argv], env)
        fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        self.pid, self.fd = pid, fd
        self.text = ""
        self.pos = 0
        self.rc: int | None = None

    def _pump(self, timeout: float) -> bool:
        import select

        r, _, _ = select.select([self.fd], [], [], timeout)
        if not r:
            return True
        try:
            data = os.read(self.fd, 65536)
        except OSError:
            return False
        if not data:
            return False
        self.text += ANSI.sub("", data.decode(errors="replace")).replace("\r", "")
        return True

    def expect(self, pattern: str, timeout: float = 60.0) -> re.Match:
        """Wait until ``pattern`` (regex) appears after the last match; returns the match."""
        rx = re.compile(pattern)
        t_end = time.monotonic() + timeout
        while True:
            m = rx.search(self.text, self.pos)
            if m:
                self.pos = m.end()
                return m
            if time.monotonic() > t_end or not self._pump(0.2):
                m = rx.search(self.text, self.pos)
                if m:
                    self.pos = m.end()
                    return m
                raise AssertionError(f"screen never showed {pattern!r}; last screen:\n{self.text[-3000:]}")

    def send(self, keys: str) -> None:
        os.write(self.fd, keys.encode())

    def wait(self, timeout: float = 30.0) -> int:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            self._pump(0.1)
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.rc = os.waitstatus_to_exitcode(status)
                return self.rc
        raise AssertionError(f"program did not exit; last screen:\n{self.text[-2000:]}")

    def kill(self) -> None:
        import signal

        os.kill(self.pid, signal.SIGKILL)
        os.waitpid(self.pid, 0)
        try:
            os.close(self.fd)
        except OSError:
            pass

    def close(self) -> None:
        try:
            os.kill(self.pid, 9)
            os.waitpid(self.pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
        try:
            os.close(self.fd)
        except OSError:
            pass


def recorder_pids(session: Path) -> list[int]:
    """pids of running `kinlab record` processes writing ``session``."""
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            cmd = (p / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"record" in cmd and str(session).encode() in cmd:
            out.append(int(p.name))
    return out


# -- steps of the station's screen that several tests drive the same way


def failed_take(term: Terminal, motion: str, session: str, timeout: float = 120.0) -> str:
    """The operator starts trial 1 of ``motion`` and the take fails: the station offers the same trial again
    under the same name and says why; returns the ``NOT RECORDED:`` message."""
    term.expect(rf"NEXT  {motion} trial 1 .*-> {session}\n", timeout=90)
    term.expect(r"\[space\] start")
    term.send(" ")
    term.expect(rf"NEXT  {motion} trial 1 .*-> {session}\n", timeout=timeout)  # the same trial again, same name
    return term.expect(r"NOT RECORDED: ([^\n]*)\n", timeout=60).group(1)


def quit_station(term: Terminal) -> None:
    """At the next trial's prompt the operator quits (q); the station keeps its state and exits 0."""
    term.expect(r"\[space\] start")
    term.send("q")
    term.expect(r"station stopped; the state is in the output folder")
    assert term.wait() == 0


def accept_and_complete(term: Terminal, accepted: int = 1) -> None:
    """The operator accepts the take on screen (Enter); it was the protocol's last: the station says so, exits 0."""
    term.expect(r"\[enter\] accept")
    term.send("\r")
    term.expect(rf"PROTOCOL COMPLETE: {accepted} trials accepted", timeout=60)
    assert term.wait() == 0


def nothing_recorded(root: Path, session: str) -> list[dict]:
    """After a failed take: no session folder a later stage could take for a recording, and the station's
    journal has the take and its failed 'recorded' entry only; returns the journal's events."""
    import json

    assert not (root / session).exists()
    evs = [json.loads(x) for x in (root / "station.jsonl").read_text().splitlines()]
    assert [e["ev"] for e in evs] == ["take", "recorded"] and evs[1]["created"] is False, evs
    return evs
