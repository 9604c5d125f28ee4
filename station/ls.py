"""``kinlab ls ROOT``: the sessions under a folder, newest first."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from capture import sessionfiles as sf
from station.errors import StationError

STAGES = ((sf.GROUNDTRUTH, "gt"), (sf.TRACKING, "track"), (sf.CALIBRATION_YAML, "calib"), (sf.REPORT_DIR, "report"))


@dataclass(frozen=True)
class SessionRow:
    name: str
    started_at: str
    subject: str
    motion: str
    trial: str
    duration_s: float | None
    depth_frames: int | None
    dropped: int | None
    complete: bool
    qc: str  # 'OK' | 'REDO' | '' (not checked)
    take: str  # station take status: accepted | redo | interrupted | pending | ''
    stages: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SessionRow:
        return cls(**{**d, "stages": tuple(d["stages"])})


def _row(folder: Path) -> SessionRow:
    from capture.errors import CaptureError
    from capture.sessionreader import SessionReader
    from station.journal import read_take_file
    from station.qc import read_report

    meta: dict = {}
    complete = False
    try:
        with SessionReader(folder) as r:
            complete = not r.recovered
            meta = r.metadata if complete else {}
    except (CaptureError, OSError):
        pass
    sess, rec = meta.get("session", {}), meta.get("recording", {})
    written = expected = None
    for k in ("depth.written", "depth.delivered"):
        if k in rec:
            written = int(rec[k])
            break
    if "depth.expected" in rec:
        expected = int(rec["depth.expected"])
    dropped = (
        sum(int(rec.get(f"depth.n_{k}", 0)) for k in ("device_gap", "buffer_full", "write_failed")) if rec else None
    )
    rep = read_report(folder)
    take = read_take_file(folder) or {}
    started = sess.get("started_at", "")
    if not started:
        import datetime as _dt

        started = _dt.datetime.fromtimestamp((folder / sf.CAPTURE).stat().st_mtime, _dt.timezone.utc).isoformat()
    dur = float(rec["duration_s"]) if rec.get("duration_s") else None
    return SessionRow(
        name=folder.name,
        started_at=started,
        subject=sess.get("subject", ""),
        motion=sess.get("motion", ""),
        trial=sess.get("trial", ""),
        duration_s=dur,
        depth_frames=written if written is not None else expected,
        dropped=dropped,
        complete=complete,
        qc="" if rep is None else ("OK" if rep.verdict == "ok" else "REDO"),
        take=str(take.get("status", "")),
        stages=tuple(lab for f, lab in STAGES if (folder / f).exists()),
    )


def list_sessions(root: str | Path) -> list[SessionRow]:
    root = Path(root)
    if not root.is_dir():
        raise StationError(f"{root} is not a folder; give the folder that holds the session folders")
    rows = [_row(c.parent) for c in root.glob("*/capture.mcap")]
    return sorted(rows, key=lambda r: r.started_at, reverse=True)


def render(rows: list[SessionRow], title: str):
    from rich.table import Table

    t = Table(title=f"{title}: {len(rows)} sessions, newest first")
    for col in (
        "session",
        "started (UTC)",
        "subject",
        "motion",
        "trial",
        "s",
        "frames",
        "drops",
        "QC",
        "take",
        "stages",
    ):
        t.add_column(col)
    for r in rows:
        t.add_row(
            r.name + ("" if r.complete else " (crashed)"),
            r.started_at[:19].replace("T", " "),
            r.subject,
            r.motion,
            r.trial,
            "" if r.duration_s is None else f"{r.duration_s:.1f}",
            "" if r.depth_frames is None else str(r.depth_frames),
            "" if r.dropped is None else str(r.dropped),
            {"OK": "[green]OK[/]", "REDO": "[red]REDO[/]"}.get(r.qc, "-"),
            r.take or "-",
            " ".join(r.stages) or "-",
        )
    return t
