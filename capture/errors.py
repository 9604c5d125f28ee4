"""Root exception of the ``capture`` room: every bad-input or fault error raised here derives from it.

The message must say what was wrong, where (file, frame, marker, parameter) and what to do.
The ``kinlab`` dispatcher prints it on one line and exits with status 2.
"""


class CaptureError(Exception):
    """Base class of all errors raised by ``capture``."""


class MocapFileError(CaptureError):
    """A MOCAP file (TRC, C3D) is malformed, truncated or of an unsupported kind."""


class UnitsError(MocapFileError):
    """A MOCAP file declares units kinlab does not know."""


# --------------------------------------------------------------------------- session files
# (capture.sessionwriter, capture.sessionreader, capture.repair)


class SessionExistsError(CaptureError):
    """The output file already exists; kinlab never overwrites a recording."""


class SessionNotFoundError(CaptureError):
    """No such session directory or MCAP file."""


class SessionCorruptError(CaptureError):
    """The file is not an MCAP file, or nothing in it can be read."""


class SessionDamagedError(SessionCorruptError):
    """Part of the file cannot be read (a damaged chunk or message); ``kinlab repair`` keeps the rest."""

    def __init__(self, message: str, damages: list | None = None) -> None:
        super().__init__(message)
        self.damages = list(damages or [])


class DiskFullError(CaptureError):
    """The disk filled up while writing; the file is readable up to its last complete chunk."""
