"""Helpers for capture tests: run the kinlab CLI in-process or as a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    """Run ``kinlab ARGS`` in this process; returns (exit code, stdout, stderr)."""
    from kinlab.__main__ import main

    code = 0
    try:
        main([str(a) for a in args])
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


def popen_cli(args: list[str], **kw) -> subprocess.Popen:
    """Start ``python -m kinlab ARGS`` as a subprocess (for signals)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen(
        [sys.executable, "-m", "kinlab", *map(str, args)],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


@pytest.fixture
def oni12(test_data) -> Path:
    return test_data / "oni" / "kinect_room_12frames.oni"


def sigkill_when_ready(script: str) -> None:
    """Run ``python -c SCRIPT`` and SIGKILL it as soon as it prints "ready" (a writer killed mid-write)."""
    import signal

    with subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True) as proc:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
