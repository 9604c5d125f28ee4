"""Loading the tracker's trained models shipped as ``.npz`` files (the body-part forest of
:mod:`tracker.parts_forest`, thesis §5.2; the hand scorer of :mod:`tracker.hands`).

One place for the two rules both loaders follow: a file that cannot be read as the model (missing, not a
zip, a missing or malformed array) is a :class:`TrackerError` that names the file and the script that
regenerates it; a model trained for other names (classes, features) than this code expects is refused.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from tracker.errors import TrackerError

M = TypeVar("M")


def load_npz(path: Path, what: str, script: str, build: Callable[[Any], M]) -> M:
    """``build(z)`` on the open ``np.load`` archive of ``path``.

    what : the model in messages ("body-part forest"); script : the training script that regenerates it.
    A missing array, a malformed value (``build``'s ``ValueError``) or an unreadable file becomes
    ``TrackerError("{what} {path}: cannot be read (...); regenerate it with `.venv/bin/python {script}`")``.
    """
    try:
        with open(path, "rb") as fh, np.load(fh) as z:
            return build(z)
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise TrackerError(
            f"{what} {path}: cannot be read ({exc}); regenerate it with `.venv/bin/python {script}`"
        ) from None


def check_names(path: Path, what: str, kind: str, got: tuple[str, ...], expected: tuple[str, ...]) -> None:
    """Refuse a model whose ``kind`` ("classes", "features") are not the ones this code was written for."""
    if got != expected:
        raise TrackerError(f"{what} {path}: {kind} {got}, expected {expected}; regenerate it")
