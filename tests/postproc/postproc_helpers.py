"""Helpers for postproc tests: run the real CLI, capture exit code and messages."""

from __future__ import annotations

import contextlib
import io

from kinlab.__main__ import main


def run_cli(args: list[str]) -> tuple[int, str, str]:
    """Run ``kinlab ARGS`` in-process; return (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(args)
        except SystemExit as exc:
            code = int(exc.code) if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return code, out.getvalue(), err.getvalue()
