"""Which MOCAP export belongs to a session: one rule for every room (calibration, postproc).

A session folder holds the MOCAP system's own file as copied in, ``mocap.trc`` or
``mocap.c3d``. If exactly one is there it is used. If both are there kinlab does not guess
(they may be two exports of the same take, or of different takes): it refuses and asks for
``--mocap FILE``. If neither is there, it asks for ``--mocap FILE`` too.
"""

from __future__ import annotations

from pathlib import Path

from capture.errors import MocapFileError
from capture.mocapfile import FORMATS
from capture.sessionfiles import MOCAP_STEM

CANDIDATES = tuple(f"{MOCAP_STEM}{ext}" for ext in FORMATS)  # ("mocap.trc", "mocap.c3d")


def find_session_mocap(session_dir: str | Path, option: str = "--mocap") -> Path:
    """The MOCAP export in ``session_dir``: its only ``mocap.trc``/``mocap.c3d``.

    Raises MocapFileError (naming the folder and ``option``) when there is none or both.
    """
    d = Path(session_dir)
    found = [d / n for n in CANDIDATES if (d / n).is_file()]
    if len(found) == 1:
        return found[0]
    if not found:
        raise MocapFileError(
            f"{d}: no {' or '.join(CANDIDATES)} in the session folder; pass the MOCAP export with {option} FILE"
        )
    raise MocapFileError(
        f"{d}: both {' and '.join(p.name for p in found)} are in the session folder; "
        f"kinlab does not guess which is the take's export: pass it with {option} FILE"
    )
