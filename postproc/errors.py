"""Root exception of the ``postproc`` room: every bad-input or fault error raised here derives from it.

The message must say what was wrong, where (file, frame, marker, parameter) and what to do.
The ``kinlab`` dispatcher prints it on one line and exits with status 2.
"""


class PostprocError(Exception):
    """Base class of all errors raised by ``postproc``."""
