"""Atomic outputs: every stage writes under a temporary name in the output's folder and renames when complete.

A killed, failed or disk-full stage therefore never leaves a file under the output's real name
(``groundtruth.mcap``, ``tracking.mcap``, ``report/metrics.json``, ``calibration.yaml``, …) that a
later stage would accept: what it leaves is a temporary ``.NAME.PID.tmp`` beside it, which no
stage reads and the next run of the same stage removes (:func:`clean_stale`).

    with atomic_output(sdir / "groundtruth.mcap", force=opt.force) as tmp:
        write_everything_to(tmp)          # raise to abandon: tmp is removed, NAME untouched
    # here NAME is complete, fsync-ed, and its folder entry durable

``force=False`` refuses an existing output before anything is written; ``force=True`` replaces it
only on success (a failed re-run keeps the previous complete output).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
from collections.abc import Iterator
from pathlib import Path

from capture import sessionfiles
from capture.errors import CaptureError

TMP_SUFFIX = ".tmp"
_TMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.tmp$")


class OutputExistsError(CaptureError):
    """The output exists and the stage was not told to replace it (``--force``)."""


class OutputWriteError(CaptureError):
    """The output could not be written (disk full, read-only folder, no permission)."""


def temp_name(path: Path) -> Path:
    """The temporary name of ``path`` for this process: ``.NAME.PID.tmp`` in the same folder."""
    return path.with_name(f".{path.name}.{os.getpid()}{TMP_SUFFIX}")


def is_temp(path: str | os.PathLike) -> bool:
    """Whether ``path`` is one of :func:`temp_name`'s temporaries (never a stage's input)."""
    return _TMP_RE.match(Path(path).name) is not None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(path: Path) -> list[Path]:
    """Remove the temporaries of ``path`` left by processes that no longer run; returns what was removed."""
    removed: list[Path] = []
    folder = path.parent
    if not folder.is_dir():
        return removed
    for p in folder.glob(f".{path.name}.*{TMP_SUFFIX}"):
        m = _TMP_RE.match(p.name)
        if m is None or m.group("name") != path.name:
            continue
        pid = int(m.group("pid"))
        if pid != os.getpid() and _alive(pid):
            continue  # another run is writing it right now
        with contextlib.suppress(OSError):
            p.unlink()
            removed.append(p)
    return removed


def write_error(path: Path, exc: OSError) -> OutputWriteError:
    """A clear message for an OSError met while writing ``path``."""
    why = os.strerror(exc.errno) if exc.errno else str(exc)
    hint = {
        errno.ENOSPC: "free disk space (or write to another disk) and run the stage again",
        errno.EDQUOT: "free disk space (quota) and run the stage again",
        errno.EFBIG: "the file grew past the allowed size; write to another disk",
        errno.EROFS: "the folder is on a read-only file system; give an output folder you can write to",
        errno.EACCES: "no permission to write there; give an output folder you can write to",
        errno.EPERM: "no permission to write there; give an output folder you can write to",
    }.get(exc.errno or 0, "check the output folder and run the stage again")
    return OutputWriteError(f"cannot write {path} ({why}); nothing was written under that name — {hint}")


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


#: a session's raw files: written once by the recorder (or copied in), never replaced by a later stage
RAW_FILES = (sessionfiles.CAPTURE, f"{sessionfiles.MOCAP_STEM}.trc", f"{sessionfiles.MOCAP_STEM}.c3d")


def check_writable(path: Path, *, force: bool = False) -> None:
    """Refuse early (before any work) an output that exists without ``force`` or whose folder cannot be written."""
    path = Path(path)
    if path.name in RAW_FILES and path.exists():
        raise OutputExistsError(f"{path} is a session's raw file; kinlab never rewrites it — give another output")
    if path.exists() and not force:
        raise OutputExistsError(f"{path} already exists; pass --force to replace it")
    if path.exists() and path.is_dir():
        raise OutputWriteError(f"{path} is a folder; give a file name for the output")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, *, force: bool = False, mkdir: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it to ``path``.

    On any exception the temporary is removed and ``path`` is left as it was; an ``OSError``
    (disk full, read-only folder, …) becomes :class:`OutputWriteError` naming ``path``.
    The body may write the temporary itself or hand it to a writer (``SessionWriter``); it must
    have closed it when the body ends.
    """
    path = Path(path)
    check_writable(path, force=force)
    folder = path.parent
    try:
        if mkdir:
            folder.mkdir(parents=True, exist_ok=True)
        if not folder.is_dir():
            raise CaptureError(f"cannot write {path}: its folder {folder} does not exist")
        clean_stale(path)
    except OSError as exc:
        raise write_error(path, exc) from None
    tmp = temp_name(path)
    with contextlib.suppress(OSError):
        tmp.unlink()
    try:  # a read-only or full folder fails now, before the stage's work, not after it
        with open(tmp, "xb"):
            pass
        tmp.unlink()
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise write_error(path, exc) from None
    try:
        yield tmp
        if not tmp.exists():
            raise CaptureError(f"internal: the stage wrote nothing to {tmp} for {path}")
        if path.exists() and not force:  # appeared while we worked (another run)
            raise OutputExistsError(f"{path} appeared while this stage ran; pass --force to replace it")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        _fsync_dir(folder)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise write_error(path, exc) from None
    except CaptureError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        from capture.errors import DiskFullError

        if isinstance(exc, DiskFullError):  # the writer's own message speaks of repairing the temp: not here
            raise write_error(path, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))) from None
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def probe_writable(path: str | os.PathLike) -> None:
    """Fail now (:class:`OutputWriteError`) if ``path``'s folder cannot take a new file: read-only, full."""
    path = Path(path)
    tmp = temp_name(path)
    try:
        with open(tmp, "xb"):
            pass
    except FileExistsError:
        pass
    except OSError as exc:
        raise write_error(path, exc) from None
    with contextlib.suppress(OSError):
        tmp.unlink()


@contextlib.contextmanager
def oserror_names(path: str | os.PathLike) -> Iterator[None]:
    """Turn an OSError raised while writing ``path`` (a plot, a video) into :class:`OutputWriteError`."""
    try:
        yield
    except OSError as exc:
        raise write_error(Path(path), exc) from None


def write_text(path: str | os.PathLike, text: str, *, force: bool = True, mkdir: bool = False) -> Path:
    """Write a whole text file atomically (``force`` replaces an existing one)."""
    path = Path(path)
    with atomic_output(path, force=force, mkdir=mkdir) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
    return path


def write_bytes(path: str | os.PathLike, data: bytes, *, force: bool = True, mkdir: bool = False) -> Path:
    """Write a whole binary file atomically (``force`` replaces an existing one)."""
    path = Path(path)
    with atomic_output(path, force=force, mkdir=mkdir) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return path


__all__ = [
    "atomic_output",
    "oserror_names",
    "probe_writable",
    "write_text",
    "write_bytes",
    "check_writable",
    "clean_stale",
    "is_temp",
    "temp_name",
    "OutputExistsError",
    "OutputWriteError",
]
