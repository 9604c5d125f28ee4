"""Which calibration.yaml applies to which session (by date/time, or an explicit override).

Rule (docs/dataset.md, "Calibration assignment"):

1. An entry in ``ROOT/overrides.yaml`` under ``calibration:`` (session folder or glob → calibration
   file, both relative to ROOT) wins.
2. A session with a real clock gets the **latest calibration recorded on the same UTC day at or
   before the session's start**. A calibration's time is the start of its extrinsics recording (the
   capture named by the yaml's ``session`` key, or ``extrinsics/capture.mcap`` beside the yaml),
   else the yaml's ``date`` (when ``kinlab calibrate`` ran). A session recorded before the first
   calibration of its day, or on a day without one, is an error naming both; nothing is guessed.
3. A virtual-lab session (clock ``virtual``: its dates are arbitrary) gets the dataset's calibration
   if there is exactly one; with several, it needs an override.
"""

from __future__ import annotations

import fnmatch
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

from capture.sessionfiles import CAPTURE
from dataset.errors import AssignmentError
from dataset.facts import parse_time


@dataclass(frozen=True)
class CalibInfo:
    """One calibration file. path: relative to ROOT. recorded_at: ISO UTC or ''. time_source: where the
    time came from. residuals: marker_rms_mm, reprojection_rms_px, intrinsics_rms_px (NaN if absent)."""

    path: str
    recorded_at: str
    time_source: str
    virtual_clock: bool
    board_id: str
    marker_rms_mm: float
    reprojection_rms_px: float
    intrinsics_rms_px: float
    error: str = ""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> CalibInfo:
        return cls(**d)


@dataclass(frozen=True)
class Assignment:
    """calibration: relative path or '' (then ``error`` says why); reason: how it was chosen."""

    calibration: str
    reason: str
    error: str = ""


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def read_calibration(root: Path, rel: str) -> CalibInfo:
    """Facts of ``root/rel`` (a calibration.yaml); a file that cannot be parsed gives ``error``."""
    import yaml

    from dataset.facts import read_facts

    p = root / rel
    try:
        d = yaml.safe_load(p.read_text())
        if not isinstance(d, dict) or "T_world_camera" not in d:
            raise ValueError("no T_world_camera (not a `kinlab calibrate extrinsics` output)")
    except (OSError, ValueError, yaml.YAMLError) as exc:
        return CalibInfo(
            rel,
            "",
            "",
            False,
            "",
            float("nan"),
            float("nan"),
            float("nan"),
            error=f"{p}: cannot be used as a calibration ({str(exc).splitlines()[0]})",
        )
    res = d.get("residuals") or {}
    intr = d.get("intrinsics") or {}
    cands = []
    if d.get("session"):
        s = Path(str(d["session"]))
        cands.append(s if s.is_absolute() else (p.parent / s))
    cands.append(p.parent / "extrinsics")
    cands.append(p.parent)
    when, source, virtual = "", "", False
    for c in cands:
        if (c / CAPTURE).is_file() or (c.is_file() and c.suffix == ".mcap"):
            try:
                f = read_facts(c if c.is_dir() else c.parent)
            except Exception:  # noqa: BLE001 - a broken capture just is not a time source
                continue
            if f.started_at:
                when, source, virtual = f.started_at, f"start of {c.name}/capture.mcap", f.virtual_clock
                break
    if not when and d.get("date"):
        when, source = str(d["date"]), "calibration.yaml date (when `kinlab calibrate` ran)"
    t = parse_time(when)
    return CalibInfo(
        rel,
        t.isoformat() if t else "",
        source if t else "",
        virtual,
        str(d.get("board_id", "") or ""),
        _num(res.get("marker_rms_mm")),
        _num(res.get("reprojection_rms_px")),
        _num(intr.get("rms_px")),
    )


def load_overrides(root: Path) -> dict:
    """``ROOT/overrides.yaml`` as a dict with 'calibration' and 'selection' maps (empty if absent)."""
    import yaml

    from dataset.layout import OVERRIDES_FILE

    p = Path(root) / OVERRIDES_FILE
    if not p.exists():
        return {"calibration": {}, "selection": {}}
    try:
        d = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise AssignmentError(f"{p}: not valid YAML ({str(exc).splitlines()[0]}); fix or delete it") from None
    if not isinstance(d, dict) or not all(isinstance(d.get(k, {}) or {}, dict) for k in ("calibration", "selection")):
        raise AssignmentError(
            f"{p}: expected 'calibration:' (session or glob: calibration.yaml) and 'selection:' "
            "(SUBJECT/MOTION: session) maps"
        )
    unknown = set(d) - {"calibration", "selection"}
    if unknown:
        raise AssignmentError(
            f"{p}: unknown section(s) {', '.join(sorted(map(str, unknown)))}; use 'calibration:' and 'selection:'"
        )
    return {
        "calibration": {str(k): str(v) for k, v in (d.get("calibration") or {}).items()},
        "selection": {str(k): str(v) for k, v in (d.get("selection") or {}).items()},
    }


def assign(
    sessions: dict[str, tuple[str, bool]], calibs: list[CalibInfo], overrides: dict[str, str], root: Path
) -> dict[str, Assignment]:
    """``sessions``: relative folder → (started_at ISO, virtual_clock). Returns an Assignment for each."""
    usable = [c for c in calibs if not c.error]
    known = {c.path for c in usable}
    out: dict[str, Assignment] = {}
    ovf = Path(root) / "overrides.yaml"
    for rel, (started, virtual) in sorted(sessions.items()):
        hit = next((v for k, v in overrides.items() if k == rel or fnmatch.fnmatchcase(rel, k)), None)
        if hit is not None:
            if hit not in known:
                out[rel] = Assignment(
                    "",
                    "",
                    f"{ovf}: {rel} → {hit}, but {Path(root) / hit} is not a usable "
                    "calibration.yaml under the dataset root",
                )
            else:
                out[rel] = Assignment(hit, f"override in {ovf.name}")
            continue
        if virtual:
            if len(usable) == 1:
                out[rel] = Assignment(
                    usable[0].path, "the dataset's only calibration (virtual-lab clock: recording dates are arbitrary)"
                )
            else:
                out[rel] = Assignment(
                    "",
                    "",
                    f"{Path(root) / rel}: a virtual-lab session (arbitrary clock) and "
                    f"{len(usable)} calibrations in the dataset: name one for it under "
                    f"'calibration:' in {ovf}",
                )
            continue
        t = parse_time(started)
        if t is None:
            out[rel] = Assignment(
                "",
                "",
                f"{Path(root) / rel}: capture.mcap has no start time (session metadata "
                f"started_at); name its calibration under 'calibration:' in {ovf}",
            )
            continue
        timed: list[tuple[datetime, CalibInfo]] = []
        for c in usable:
            ct0 = None if c.virtual_clock else parse_time(c.recorded_at)
            if ct0 is not None:
                timed.append((ct0, c))
        same_day = sorted(((ct, c) for ct, c in timed if ct.date() == t.date()), key=lambda x: x[0])
        before = [(ct, c) for ct, c in same_day if ct <= t]
        if before:
            ct, c = before[-1]
            out[rel] = Assignment(
                c.path,
                f"latest calibration of {t.date()} before the session "
                f"(calibration {ct:%H:%M:%S}, session {t:%H:%M:%S} UTC)",
            )
        elif same_day:
            ct, c = same_day[0]
            out[rel] = Assignment(
                "",
                "",
                f"{Path(root) / rel} was recorded at {t:%Y-%m-%d %H:%M:%S} UTC, before "
                f"the first calibration of its day, {Path(root) / c.path} "
                f"({ct:%H:%M:%S} UTC, {c.time_source}); if an earlier calibration "
                f"applies, name it under 'calibration:' in {ovf}",
            )
        else:
            prev = sorted(((ct, c) for ct, c in timed if ct < t), key=lambda x: x[0])
            hint = (
                (
                    f"; the latest before it is {Path(root) / prev[-1][1].path} ({prev[-1][0]:%Y-%m-%d}) — name it "
                    f"under 'calibration:' in {ovf} if the set-up did not move"
                )
                if prev
                else ""
            )
            out[rel] = Assignment(
                "",
                "",
                f"{Path(root) / rel} (recorded {t:%Y-%m-%d %H:%M:%S} UTC): no calibration recorded on {t.date()}{hint}",
            )
    return out


def day_of(c: CalibInfo) -> str:
    t = parse_time(c.recorded_at)
    return "" if t is None else ("virtual " if c.virtual_clock else "") + t.date().isoformat()
