"""The station's state, kept in the output folder (never only in memory).

``ROOT/station.jsonl`` is an append-only journal, one JSON object per line, fsynced after
each line, so a station killed at any moment (SIGKILL, a closed SSH terminal) resumes from
it: events ``take`` (a recording is about to start: motion, trial, take, session), ``recorded``
(the recorder exited: rc, stop reason, QC verdict), ``accept`` / ``redo`` (the operator's
decision on a take), ``interrupted`` (found on resume: the station died while recording),
``skip``, ``note``. A torn last line (killed while writing) is ignored.

Each recorded take also gets ``SESSION/station.json`` (take number, status accepted |
redo | interrupted | pending, QC line, notes), the marker `kinlab ls` shows; the capture
itself is never touched.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

JOURNAL = "station.jsonl"
TAKE_FILE = "station.json"


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


@dataclass
class Take:
    session: str  # folder name under the root
    motion: str
    trial: int
    take: int
    status: str = "recording"  # recording | pending | accepted | redo | interrupted | failed
    rc: int | None = None
    qc: str = ""
    verdict: str = ""
    error: str = ""
    notes: list[str] = field(default_factory=list)


@dataclass
class State:
    takes: list[Take] = field(default_factory=list)
    skipped: set[tuple[str, int]] = field(default_factory=set)
    notes: list[str] = field(default_factory=list)  # notes not tied to a take

    def takes_of(self, motion: str, trial: int) -> list[Take]:
        return [t for t in self.takes if t.motion == motion and t.trial == trial]

    def accepted(self, motion: str, trial: int) -> Take | None:
        return next((t for t in self.takes_of(motion, trial) if t.status == "accepted"), None)

    def pending(self) -> Take | None:
        """A recorded take still waiting for the operator's accept / redo."""
        return next((t for t in self.takes if t.status == "pending"), None)

    def by_session(self, session: str) -> Take | None:
        return next((t for t in self.takes if t.session == session), None)


class Journal:
    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.path = self.root / JOURNAL

    def append(self, ev: str, **data: Any) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        line = json.dumps({"ev": ev, "t": _now(), **data}, sort_keys=True)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())

    def events(self) -> list[dict[str, Any]]:
        if not self.path.is_file():
            return []
        out = []
        for raw in self.path.read_text(encoding="utf-8", errors="replace").splitlines():
            try:
                d = json.loads(raw)
            except ValueError:
                continue  # a line torn by a kill
            if isinstance(d, dict) and "ev" in d:
                out.append(d)
        return out

    def state(self) -> State:
        st = State()
        for e in self.events():
            ev = e["ev"]
            if ev == "take":
                st.takes.append(Take(e["session"], e["motion"], int(e["trial"]), int(e["take"])))
                continue
            t = st.by_session(e.get("session", "")) if "session" in e else None
            if ev == "recorded" and t is not None:
                t.rc, t.qc, t.verdict, t.error = e.get("rc"), e.get("qc", ""), e.get("verdict", ""), e.get("error", "")
                t.status = "pending" if e.get("created", True) else "failed"
            elif ev in ("accept", "redo", "interrupted") and t is not None:
                t.status = {"accept": "accepted", "redo": "redo", "interrupted": "interrupted"}[ev]
                if ev == "interrupted":
                    t.qc = e.get("qc", "interrupted")
            elif ev == "skip":
                st.skipped.add((e["motion"], int(e["trial"])))
            elif ev == "note":
                (t.notes if t is not None else st.notes).append(e.get("text", ""))
        return st


def write_take_file(root: Path, t: Take, extra: dict[str, Any] | None = None) -> None:
    """SESSION/station.json (atomic replace); nothing if the take left no folder."""
    folder = root / t.session
    if not folder.is_dir():
        return
    d = {
        "kinlab_station": 1,
        "session": t.session,
        "motion": t.motion,
        "trial": t.trial,
        "take": t.take,
        "status": t.status,
        "qc": t.qc,
        "verdict": t.verdict,
        "notes": t.notes,
        "updated": _now(),
        **(extra or {}),
    }
    tmp = folder / (TAKE_FILE + ".tmp")
    tmp.write_text(json.dumps(d, indent=1))
    tmp.replace(folder / TAKE_FILE)


def read_take_file(folder: Path) -> dict[str, Any] | None:
    p = folder / TAKE_FILE
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None
