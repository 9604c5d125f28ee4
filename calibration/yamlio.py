"""Reading the calibration room's YAML files (board, intrinsics, calibration) with errors that name
the file and the line: not UTF-8 text, not valid YAML."""

from __future__ import annotations

from pathlib import Path


def read_yaml(p: Path, error: type[Exception]) -> object:
    """Parse the YAML file ``p``; ``error`` (a CalibrationError) names the file and line when it is not
    UTF-8 text or not valid YAML."""
    import yaml

    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise error(f"{p}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise error(
            f"{p}: line {line}: byte 0x{raw[exc.start]:02x} is not UTF-8 text; a kinlab YAML file is "
            "UTF-8 — save it as UTF-8 (or restore it)"
        ) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise error(f"{p}: {where}not valid YAML ({str(exc).splitlines()[0]})") from None
    except RecursionError:
        raise error(f"{p}: not valid YAML (nested too deeply)") from None
