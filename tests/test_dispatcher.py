"""The thin `kinlab` dispatcher: every room's commands, clean errors, no tracebacks for bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest


def kinlab(*args):
    return subprocess.run([sys.executable, "-m", "kinlab", *args], capture_output=True, text=True, timeout=120)


def test_help_lists_the_rooms_commands():
    r = kinlab("--help")
    assert r.returncode == 0
    for cmd in ("record", "info", "repair", "sim", "demo"):
        assert cmd in r.stdout


@pytest.mark.parametrize("args, needle", [
    (["no-such-command"], "No such command"),
    (["sim", "trial"], "Missing argument"),
    (["sim", "trial", "/tmp/x", "--seconds", "abc"], "--seconds"),
])
def test_usage_errors_exit_2_without_traceback(args, needle):
    r = kinlab(*args)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr


def test_room_error_is_one_line_and_exit_2(tmp_path):
    r = kinlab("info", str(tmp_path / "missing"))
    assert r.returncode == 2
    assert r.stderr.startswith("kinlab: error: ") and "Traceback" not in r.stderr
