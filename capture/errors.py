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
