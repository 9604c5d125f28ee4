"""One owner per contract: topic names live in capture/topics.py, session file names in
capture/sessionfiles.py, the 14 joints in capture/jointset.py; other modules import them.

A string literal in a room's code equal to a topic name or a session file name is a copy of
the contract (it silently drifts when the owner changes). Prose is fine: docstrings, comments
and ``help=``/``metavar=`` texts of CLI options. labsim is left of capture and keeps its own
copies (it may not import capture).
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROOMS = ("capture", "calibration", "postproc", "tracker", "station", "dataset", "kinlab")
OWNERS = {"capture/topics.py", "capture/sessionfiles.py", "capture/jointset.py"}
PROSE_KEYWORDS = {"help", "metavar"}


def _contract_values() -> dict[str, str]:
    from capture import jointset, sessionfiles, topics

    vals = {
        v: f"capture.topics.{k}"
        for k, v in vars(topics).items()
        if k.isupper() and isinstance(v, str) and v.startswith("/")
    }
    vals.update(
        {
            v: f"capture.sessionfiles.{k}"
            for k, v in vars(sessionfiles).items()
            if k.isupper() and isinstance(v, str) and "." in v
        }
    )
    vals[repr(jointset.JOINTS)] = "capture.jointset.JOINTS"
    return vals


def copies(source: str, vals: dict[str, str]) -> list[tuple[int, str, str]]:
    """(line, literal, owner) of every copy of a contract value in ``source``."""
    tree = ast.parse(source)
    prose: set[int] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.keyword) and n.arg in PROSE_KEYWORDS:
            prose |= {id(c) for c in ast.walk(n.value)}
        elif isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant):  # docstrings
            prose.add(id(n.value))
    out = []
    for n in ast.walk(tree):
        if id(n) in prose:
            continue
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in vals:
            out.append((n.lineno, n.value, vals[n.value]))
        elif isinstance(n, ast.Tuple) and len(n.elts) == 14 and all(isinstance(e, ast.Constant) for e in n.elts):
            t = repr(tuple(e.value for e in n.elts))
            if t in vals:
                out.append((n.lineno, "the 14-joint tuple", vals[t]))
    return out


def test_contracts_are_imported_not_copied():
    vals = _contract_values()
    bad = []
    for room in ROOMS:
        for p in sorted((REPO / room).rglob("*.py")) if (REPO / room).is_dir() else []:
            rel = p.relative_to(REPO).as_posix()
            if rel not in OWNERS:
                bad += [
                    f"{rel}:{ln}: {lit!r} (use {owner})"
                    for ln, lit, owner in copies(p.read_text(encoding="utf-8"), vals)
                ]
    assert not bad, "contract values copied instead of imported from their owner:\n" + "\n".join(bad)


def test_detector_catches_copies():
    vals = _contract_values()
    src = (
        '"""Writes groundtruth.mcap."""\nimport typer\n'
        'T = "/groundtruth/joints"\n'
        'def f(c=typer.Option(None, help="calibration.yaml")):\n'
        '    return c / "tracking.mcap"\n'
        'J = ("H", "N", "RS", "LS", "RE", "LE", "RW", "LW", "RH", "LH", "RK", "LK", "RA", "LA")\n'
        'ok = f"{d}/groundtruth.mcap.tmp"\n'
    )
    assert sorted(c[0] for c in copies(src, vals)) == [3, 5, 6]
