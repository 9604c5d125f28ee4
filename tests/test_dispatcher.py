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


@pytest.mark.parametrize(
    "args, needle",
    [
        (["no-such-command"], "No such command"),
        (["sim", "trial"], "Missing argument"),
        (["sim", "trial", "/tmp/x", "--seconds", "abc"], "--seconds"),
    ],
)
def test_usage_errors_exit_2_without_traceback(args, needle):
    r = kinlab(*args)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr


def test_room_error_is_one_line_and_exit_2(tmp_path):
    r = kinlab("info", str(tmp_path / "missing"))
    assert r.returncode == 2
    assert r.stderr.startswith("kinlab: error: ") and "Traceback" not in r.stderr


def test_an_unwrapped_os_error_is_a_clean_message(tmp_path, capsys):
    import os

    import pytest

    from kinlab.__main__ import main

    if os.geteuid() == 0:  # root writes into a read-only folder: use a path under a file instead
        target = tmp_path / "afile"
        target.write_text("x")
        out = target / "sub" / "out"
    else:
        out = tmp_path / "ro" / "out"
        (tmp_path / "ro").mkdir(mode=0o500)
    with pytest.raises(SystemExit) as e:
        main(["sim", "trial", str(out), "--subject", "S1", "--motion", "M02", "--seconds", "1"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "kinlab: error:" in err and "Traceback" not in err
