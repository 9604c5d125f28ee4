"""Root exception of the ``dataset`` room: every bad-input or fault error raised here derives from it.

The message names what was wrong, where (dataset root, session folder, file, address) and what to
do. The ``kinlab`` dispatcher prints it on one line and exits with status 2.
"""


class DatasetError(Exception):
    """Base class of all errors raised by ``dataset``."""


class CatalogError(DatasetError):
    """The catalog file cannot be used (written by a newer kinlab, not a kinlab catalog, locked)."""


class AssignmentError(DatasetError):
    """A calibration cannot be assigned to a session, or the override file is invalid."""


class SchedulerError(DatasetError):
    """The Dask scheduler given with --scheduler does not answer, or the cluster cannot start."""


class SelectionError(DatasetError):
    """Best-of-3 selection: a bad override, or no trials to choose from."""


class KeyFileError(DatasetError):
    """The pseudonym key file is missing, unreadable or ambiguous (two subjects, one pseudonym)."""


class ExportError(DatasetError):
    """A release cannot be written (output folder exists, nothing to export, bad option)."""


class VerifyError(DatasetError):
    """A release cannot be verified at all (not a kinlab release folder)."""
