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


def test_kinlab_modules_import_without_a_cycle():
    """__main__ -> app -> demo -> pipeline_demo, never back: the demo gets the app it runs through as an argument."""
    import ast
    from pathlib import Path

    pkg = Path(__file__).resolve().parents[1] / "kinlab"
    edges = {}
    for p in pkg.glob("*.py"):
        mods = set()
        for n in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(n, ast.ImportFrom) and n.module == "kinlab":
                mods |= {a.name for a in n.names}
            elif isinstance(n, ast.ImportFrom) and (n.module or "").startswith("kinlab."):
                mods.add(n.module.split(".")[1])
            elif isinstance(n, ast.Import):
                mods |= {a.name.split(".")[1] for a in n.names if a.name.startswith("kinlab.")}
        edges[p.stem] = mods
    assert "__main__" not in set().union(*edges.values()), edges

    def reaches(a, b, seen=()):
        return any(m == b or (m not in seen and reaches(m, b, (*seen, m))) for m in edges.get(a, ()))

    assert not [m for m in edges if reaches(m, m)], edges
