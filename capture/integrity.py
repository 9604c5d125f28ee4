"""How complete a session file is, and the loud warning a stage gives before it uses an incomplete one.

A stage that reads a file which is not complete — a capture whose recorder was killed (no summary,
the end of the trial missing), a ground truth cut short, a file rebuilt by ``kinlab repair`` from a
damaged one (chunks lost) — goes on with what is readable, but says so on stderr, naming the file
and how much is missing, and records :meth:`Integrity.to_dict` in its outputs' metadata / metrics.
Damage in the middle of a file is not read past: :class:`capture.errors.SessionDamagedError`.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

#: metadata record that ``kinlab repair`` writes into its output
REPAIR_RECORD = "repair"


@dataclass(frozen=True)
class Integrity:
    """What is known about the completeness of one MCAP file."""

    file: str
    complete: bool  #: summary present and valid, not rebuilt from a damaged source
    summary: str  #: "ok", "missing" (writer killed / file cut) or "damaged"
    unreadable_bytes: int  #: bytes at the end (or in damaged ranges) that could not be read
    messages: int  #: messages readable
    main_topic: str  #: the topic counted below ("" if none)
    main_count: int  #: readable messages on main_topic (depth frames, joint frames)
    main_expected: int | None  #: how many main_topic messages the file should hold, when the file says so
    repaired_from: str | None = None  #: source of a repaired file
    repair_lost: int | None = None  #: messages the repair could not recover (None: unknown)
    repair_lost_bytes: int | None = None
    #: inputs that were incomplete when the stage that wrote this file ran (its own metadata says so)
    built_from_incomplete: tuple[str, ...] = ()

    @property
    def problem(self) -> str | None:
        """One sentence naming the file and how much is missing, or None for a complete file."""
        parts = []
        if self.summary == "ok" and self.main_expected:
            parts.append(
                f"{self.file} holds only {self.main_count} of the {self.main_expected} {self.main_topic} "
                "messages its writer announced"
            )
        if self.summary != "ok":
            why = (
                "it has no summary: its writer was killed, the disk filled or the file was cut"
                if self.summary == "missing"
                else "its summary is damaged"
            )
            have = (
                f"{self.main_count} {self.main_topic} messages readable"
                if self.main_topic
                else f"{self.messages} messages readable"
            )
            if self.main_expected:
                have = (
                    f"only {self.main_count} of {self.main_expected} {self.main_topic} messages are readable "
                    f"({self.main_expected - self.main_count} missing)"
                )
            elif self.main_topic:
                have += "; how many are missing is unknown (the end of the file is lost)"
            parts.append(
                f"{self.file} is incomplete — {why}; {have}"
                + (f", {self.unreadable_bytes} bytes unreadable" if self.unreadable_bytes else "")
            )
        if self.repaired_from is not None and (self.repair_lost or self.repair_lost_bytes):
            lost = f"{self.repair_lost} messages" if self.repair_lost is not None else "an unknown number of messages"
            parts.append(
                f"{self.file} was rebuilt by `kinlab repair` from the damaged {self.repaired_from}: "
                f"{lost} ({self.repair_lost_bytes or 0} bytes) could not be recovered"
                + (f"; {self.main_count} {self.main_topic} messages remain" if self.main_topic else "")
            )
        if self.built_from_incomplete:
            parts.append(f"{self.file} was built from incomplete input ({', '.join(self.built_from_incomplete)})")
        return "; ".join(parts) if parts else None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["problem"] = self.problem
        return d


def _expected(reader: Any, main_topic: str) -> int | None:
    from capture import topics

    meta = reader.metadata
    for name in ("postproc", "tracker"):
        n = meta.get(name, {}).get("frames")
        if n and str(n).isdigit():
            return int(n)
    if main_topic == topics.DEPTH:
        rec = meta.get("recording", {})
        n = rec.get("depth.expected")
        if n and str(n).isdigit():
            return int(n)
        try:
            sec = float(meta.get("recorder", {}).get("seconds") or "nan")
            fps = float(meta.get("device", {}).get("fps") or "nan")
        except ValueError:
            return None
        if sec == sec and fps == fps and sec > 0 and fps > 0:
            return int(round(sec * fps))
    return None


def integrity_of(reader: Any, main_topic: str | None = None) -> Integrity:
    """The :class:`Integrity` of an open :class:`capture.sessionreader.SessionReader`."""
    from capture import topics

    tops = reader.topics
    meta = reader.metadata
    if main_topic is None:
        for t in (topics.DEPTH, topics.GT_JOINTS, topics.TRACK_JOINTS):
            if t in tops:
                main_topic = t
                break
        else:  # nothing of it readable: the writer's metadata says what the file is
            main_topic = (
                topics.GT_JOINTS
                if "postproc" in meta
                else topics.TRACK_JOINTS
                if "tracker" in meta
                else topics.DEPTH
                if "recorder" in meta
                else ""
            )
    count = tops[main_topic].count if main_topic in tops else 0
    messages = sum(t.count for t in tops.values())
    rep = meta.get(REPAIR_RECORD)
    lost = lost_bytes = None
    if rep:
        try:
            lost = int(rep["messages_lost"]) if rep.get("messages_lost", "").lstrip("-").isdigit() else None
            lost_bytes = int(rep.get("bytes_unreadable", "0") or 0)
        except ValueError:
            lost, lost_bytes = None, None
    if reader.recovered:
        summary = "damaged" if reader.summary_damaged else "missing"
        end = reader.truncated_at
        size = Path(reader.path).stat().st_size
        unreadable = (size - end) if end is not None else 0
    else:
        summary, unreadable = "ok", 0
    expected = _expected(reader, main_topic) if main_topic else None
    if expected is not None and expected <= count:
        expected = None
    built: list[str] = []
    for name in ("postproc", "tracker"):
        raw = meta.get(name, {}).get("incomplete_inputs")
        if raw:
            try:
                built += sorted(json.loads(raw))
            except (ValueError, TypeError):
                built.append(f"unreadable {name} record")
    complete = summary == "ok" and expected is None and not (rep and (lost or lost_bytes)) and not built
    return Integrity(
        str(reader.path),
        complete,
        summary,
        int(unreadable),
        int(messages),
        main_topic,
        int(count),
        expected,
        rep.get("source") if rep else None,
        lost,
        lost_bytes,
        tuple(built),
    )


def check_inputs(paths: list[Path], stage: str) -> dict[str, dict]:
    """Integrity of each existing input file of ``stage``; prints a loud warning for each incomplete one.

    Returns {file: Integrity.to_dict()} of the incomplete ones (for the stage's metadata / metrics).
    """
    from capture.sessionreader import SessionReader

    out: dict[str, dict] = {}
    for p in paths:
        p = Path(p)
        if not p.is_file():
            continue
        with SessionReader(p.parent, p.name) as r:
            it = integrity_of(r)
        if it.problem:
            warn(f"{stage} uses an incomplete input: {it.problem}")
            out[str(p)] = it.to_dict()
    return out


def warn(msg: str) -> None:
    """A loud warning on stderr (the form every stage uses)."""
    print(f"kinlab: WARNING: {msg}", file=sys.stderr)


def as_metadata(d: dict[str, dict]) -> str:
    """Incomplete-input records as one metadata value (JSON)."""
    return json.dumps(d, sort_keys=True)


__all__ = ["Integrity", "integrity_of", "check_inputs", "warn", "as_metadata", "REPAIR_RECORD"]
