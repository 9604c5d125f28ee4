"""The ``kinlab`` console script: a thin dispatcher over each room's ``cli`` module.

The commands come from each room's ``cli`` module (:mod:`kinlab.app` builds the
command tree). The dispatcher turns each room's root exception into a
one-line message and exit status 2, so a user never sees a traceback for bad
input. Set ``KINLAB_DEBUG=1`` to get the traceback anyway.
"""

from __future__ import annotations

import importlib
import os
import sys

import typer

from kinlab.app import build_app

# (module, exception class name) of each room's root exception.
ROOT_ERRORS = (
    ("labsim.errors", "LabsimError"),
    ("capture.errors", "CaptureError"),
    ("calibration.errors", "CalibrationError"),
    ("postproc.errors", "PostprocError"),
    ("tracker.errors", "TrackerError"),
    ("station.errors", "StationError"),
    ("dataset.errors", "DatasetError"),
)


def _root_errors() -> tuple[type[BaseException], ...]:
    found = []
    for modname, clsname in ROOT_ERRORS:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError:
            continue
        found.append(getattr(mod, clsname))
    return tuple(found)


def main(argv: list[str] | None = None) -> None:
    errors = _root_errors()
    app = build_app()
    try:
        app(args=argv, prog_name="kinlab", standalone_mode=False)
    except errors as exc:
        if os.environ.get("KINLAB_DEBUG"):
            raise
        print(f"kinlab: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("kinlab: interrupted", file=sys.stderr)
        sys.exit(130)
    except SystemExit:
        raise
    except typer.Abort:
        print("kinlab: aborted", file=sys.stderr)
        sys.exit(130)
    except typer.Exit as exc:
        sys.exit(getattr(exc, "exit_code", 0) or 0)
    except OSError as exc:  # a write or read the room did not wrap (disk full, permissions): no traceback
        if os.environ.get("KINLAB_DEBUG"):
            raise
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(
            f"kinlab: error: {exc.strerror or exc}{where}; check the disk, the folder's permissions and the path",
            file=sys.stderr,
        )
        sys.exit(2)
    except typer.TyperException as exc:  # usage errors: unknown option, missing argument, bad value
        show = getattr(exc, "show", None)
        if callable(show):
            show()
        else:
            print(f"kinlab: usage error: {exc}", file=sys.stderr)
        sys.exit(getattr(exc, "exit_code", 2) or 2)


if __name__ == "__main__":
    main()
