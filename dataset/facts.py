"""What a session's own files say about it: subject, motion, trial, time, duration, frames, drops.

Read from ``capture.mcap``'s metadata records and summary (not its frames), so it is cheap; the
catalog re-reads them only when the file's size or mtime changed.
"""

from __future__ import annotations

import datetime as dt
import re
from dataclasses import asdict, dataclass
from pathlib import Path

from capture.sessionfiles import CAPTURE

NAME_RE = re.compile(r"^(?P<subject>S\d+)_(?P<motion>M\d+|[A-Za-z0-9]+)_T(?P<trial>\d+)$")


@dataclass(frozen=True)
class SessionFacts:
    """kind: 'trial' or 'calibration'. started_at: ISO 8601 (UTC) or ''. virtual_clock: the recording's
    host times come from the virtual lab (its dates are arbitrary). depth_frames, drops: counts."""

    kind: str
    subject: str
    motion: str
    trial: int
    started_at: str
    virtual_clock: bool
    duration_s: float
    depth_frames: int
    drops: int
    device_serial: str
    software_version: str

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SessionFacts:
        return cls(**d)


def normalise_motion(m: str) -> str:
    """'M02' → 'M2' (the thesis' names, as tracker.thesis writes them)."""
    from tracker.thesis import normalise_motion as _n

    return _n(m)


def read_facts(session_dir: Path) -> SessionFacts:
    """Facts of one session folder; raises ``DatasetError`` (naming the file) if capture.mcap cannot be read."""
    from capture import topics
    from capture.errors import CaptureError
    from capture.sessionreader import SessionReader
    from dataset.errors import DatasetError

    path = Path(session_dir) / CAPTURE
    try:
        with SessionReader(session_dir) as r:
            meta = r.metadata
            tinfo = r.topics
            drops_records = None
            rec = meta.get("recording", {})
            if not rec:
                drops_records = len(r.drops())
    except (CaptureError, OSError, ValueError) as exc:
        raise DatasetError(f"{path}: cannot be read ({exc}); `kinlab repair` a crashed recording") from None
    s = meta.get("session", {})
    subject, motion, trial = s.get("subject", ""), s.get("motion", ""), s.get("trial", "")
    m = NAME_RE.match(Path(session_dir).name)
    if not subject and m:
        subject = m["subject"]
    if not motion and m:
        motion = m["motion"]
    if not trial and m:
        trial = m["trial"]
    is_cal = motion.startswith("calibration") or Path(session_dir).name in ("intrinsics", "extrinsics")
    drops = 0
    if drops_records is not None:
        drops = drops_records
    else:
        for st in ("depth", "color"):
            try:
                drops += max(0, int(rec.get(f"{st}.expected", 0)) - int(rec.get(f"{st}.delivered", 0)))
            except ValueError:
                pass
    try:
        dur = float(rec.get("duration_s", "") or 0.0)
    except ValueError:
        dur = 0.0
    info = tinfo.get(topics.DEPTH)
    try:
        trial_n = int(trial)
    except (TypeError, ValueError):
        trial_n = 0
    return SessionFacts(
        "calibration" if is_cal else "trial",
        subject,
        motion if is_cal else normalise_motion(motion),
        trial_n,
        str(s.get("started_at", "")),
        str(s.get("clock", "")).startswith("virtual"),
        dur,
        int(info.count) if info is not None and info.count else 0,
        int(drops),
        str(s.get("device_serial", "")),
        str(s.get("software_version", "")),
    )


def parse_time(s: str) -> dt.datetime | None:
    """An ISO 8601 time as an aware UTC datetime (naive → UTC), or None."""
    if not s:
        return None
    try:
        t = dt.datetime.fromisoformat(str(s).replace("Z", "+00:00"))
    except ValueError:
        return None
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.timezone.utc)
    return t.astimezone(dt.timezone.utc)
