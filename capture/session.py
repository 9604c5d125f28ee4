"""The kinlab session format's public face: one import for scripts that write or read sessions.

docs/session-format.md shows ``from capture.session import SessionWriter, SessionReader, repair``;
this module only hands on the names, each owned by one module:

* :mod:`capture.sessionwriter` — :class:`SessionWriter` (one MCAP file of a session);
* :mod:`capture.sessionreader` — :class:`SessionReader`, :func:`resolve`;
* :mod:`capture.repair` — :func:`repair`, :class:`RepairReport`;
* :mod:`capture.images` — :func:`image_fields`, :func:`image_array`;
* :mod:`capture.compression` — :func:`parse_compression`;
* :mod:`capture.errors` — the session errors; :mod:`capture.sessionfiles` — the file names.

Code of the project imports from the owner.
"""

from capture.compression import parse_compression
from capture.errors import (
    DiskFullError,
    SessionCorruptError,
    SessionDamagedError,
    SessionExistsError,
    SessionNotFoundError,
)
from capture.images import image_array, image_fields
from capture.repair import RepairReport, repair
from capture.sessionfiles import CAPTURE as CAPTURE_FILE
from capture.sessionreader import SessionReader, resolve
from capture.sessionwriter import SessionWriter

__all__ = [
    "SessionWriter",
    "SessionReader",
    "repair",
    "RepairReport",
    "image_fields",
    "image_array",
    "parse_compression",
    "resolve",
    "CAPTURE_FILE",
    "SessionExistsError",
    "SessionNotFoundError",
    "SessionCorruptError",
    "SessionDamagedError",
    "DiskFullError",
]
