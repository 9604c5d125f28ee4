"""Root exception of the ``postproc`` room: every bad-input or fault error raised here derives from it.

The message must say what was wrong, where (file, frame, marker, parameter) and what to do.
The ``kinlab`` dispatcher prints it on one line and exits with status 2.
"""

from capture.errors import MocapFileError, UnitsError  # noqa: F401  (raised by the shared readers)


class PostprocError(Exception):
    """Base class of all errors raised by ``postproc``."""


class MarkerSetError(PostprocError):
    """The marker set lacks markers needed for the joints, or a marker-set file is invalid."""


class SyncError(PostprocError):
    """The capture's MOCAP sync events are missing or cannot be fitted."""


class ClockFitError(SyncError):
    """A clock fit came out absurd (drift, offset or residuals outside physical bounds)."""


class CoverageError(PostprocError):
    """The MOCAP recording does not cover the Kinect trial."""
