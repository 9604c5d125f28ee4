"""Which folders under a dataset root are sessions, calibrations, or neither (and why).

A session is a folder holding ``capture.mcap`` (shared/ARCHITECTURE.md, "A session on disk").
A calibration is a ``calibration.yaml`` anywhere under the root (usually in a calibration run's
folder, beside its ``intrinsics/`` and ``extrinsics/`` sessions). Any other folder that holds no
session below it is *skipped* with a reason, shown by ``kinlab dataset status``. Folders named
``truth`` (the virtual lab's hidden ground truth), ``report`` and hidden folders are not looked into.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from capture.sessionfiles import CALIBRATION_YAML, CAPTURE

CATALOG_FILE = "kinlab.sqlite"
OVERRIDES_FILE = "overrides.yaml"
IGNORED_DIRS = frozenset({"truth", "report", "__pycache__"})
MAX_DEPTH = 4


@dataclass(frozen=True)
class Layout:
    """sessions, calibrations: folder / file paths relative to the root (posix strings), sorted;
    skipped: (relative folder, reason) pairs."""

    sessions: tuple[str, ...]
    calibrations: tuple[str, ...]
    skipped: tuple[tuple[str, str], ...]


def _why_not(d: Path, names: set[str]) -> str:
    mocap = sorted(n for n in names if n.lower() in ("mocap.trc", "mocap.c3d"))
    if mocap:
        return f"has {mocap[0]} but no {CAPTURE}: a MOCAP export without its Kinect recording?"
    if any(n.endswith(".mcap.part") or n == CAPTURE + ".part" for n in names):
        return f"only a partial {CAPTURE}.part (a recording that never finished); `kinlab repair` it first"
    return f"no {CAPTURE}: not a session folder"


def discover(root: Path) -> Layout:
    """Walk ``root`` (see module docstring)."""
    root = Path(root)
    sessions: list[str] = []
    calibs: list[str] = []
    skipped: list[tuple[str, str]] = []

    def rel(p: Path) -> str:
        return p.relative_to(root).as_posix()

    def walk(d: Path, depth: int) -> bool:
        """True if ``d`` or a folder below it is a session or holds a calibration."""
        try:
            entries = list(os.scandir(d))
        except OSError as exc:
            skipped.append((rel(d), f"cannot be read: {exc.strerror or exc}"))
            return False
        names = {e.name for e in entries if e.is_file()}
        found = False
        if CALIBRATION_YAML in names:
            calibs.append(rel(d / CALIBRATION_YAML))
            found = True
        if CAPTURE in names and d != root:
            sessions.append(rel(d))
            found = True
            return found
        subdirs = sorted(
            e.name
            for e in entries
            if e.is_dir(follow_symlinks=False) and not e.name.startswith(".") and e.name not in IGNORED_DIRS
        )
        if depth < MAX_DEPTH:
            for n in subdirs:
                found = walk(d / n, depth + 1) or found
        if not found and d != root:
            skipped.append((rel(d), _why_not(d, names)))
        return found

    walk(root, 0)
    # a folder whose only content is skipped folders below is reported once, at the top
    sk = sorted(skipped)
    top = [s for s in sk if not any(s[0].startswith(o[0] + "/") for o in sk if o is not s)]
    return Layout(tuple(sorted(sessions)), tuple(sorted(calibs)), tuple(top))
