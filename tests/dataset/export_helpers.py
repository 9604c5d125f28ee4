"""Helpers for the release tests: small real sessions with frames and planted names, release readers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

PLANTED = "Zebediah Quux"  # a person's name typed into every field (not in the key file)
PLANTED_HOST = "labpc-zq7"  # a host name (listed in the key file's names)


def framed_session(
    d: Path, subject: str, motion: str = "M2", trial: int = 1, frames: int = 4, meta: dict | None = None, seed: int = 0
) -> Path:
    """A real capture.mcap (capture's SessionWriter) with ``frames`` depth + colour frames, frame stamps,
    events, sync events, a drop record and an attachment; ``meta``: record -> fields (default: minimal)."""
    from capture import topics
    from capture.records import DropRecord, SessionEvent, SyncEvent
    from capture.sessionwriter import SessionWriter

    rng = np.random.default_rng(seed)
    d.mkdir(parents=True, exist_ok=True)
    t0 = 1_700_000_000_000_000_000
    meta = meta or {
        "session": {
            "subject": subject,
            "motion": motion,
            "trial": trial,
            "started_at": "2026-12-12T10:00:00+00:00",
            "clock": "virtual (device host times)",
            "software_version": "0.1.0",
        }
    }
    with SessionWriter(d / "capture.mcap", fsync=False) as w:
        for name, rec in meta.items():
            w.add_metadata(name, rec)
        w.add_attachment("notes.txt", b"operator notes", "text/plain", t0)
        w.write_event(SessionEvent(t0, "info", "trial_start", f"{PLANTED} steps in"))
        w.write_sync_event(SyncEvent("trigger", t0, -1, -1, f"START sent by {PLANTED_HOST}"))
        w.write_drop(DropRecord("color", 1, 1, 1, "late", t0))
        for i in range(frames):
            t = t0 + i * 33_333_333
            depth = rng.integers(500, 4000, (480, 640)).astype(np.uint16)
            rgb = rng.integers(0, 255, (480, 640, 3)).astype(np.uint8)
            w.write_image(topics.DEPTH, depth, encoding="16UC1", stamp_ns=t, log_time_ns=t, sequence=i + 1)
            w.write_image(topics.COLOR, rgb, encoding="rgb8", stamp_ns=t, log_time_ns=t + 1, sequence=i + 1)
            for s in ("depth", "color"):
                w.write_frame_stamp(
                    stream=s, frame_index=i + 1, device_timestamp_us=i * 33333, stamp_ns=t, host_receive_ns=t
                )
    return d


def release_strings(out: Path) -> list[tuple[str, str]]:
    """(where, text) of everything a release publishes: text files, metadata keys/values, every
    decoded message string, attachment names."""
    from capture.sessionreader import SessionReader
    from dataset.deident import strings_of

    res = []
    for p in sorted(out.rglob("*")):
        if not p.is_file():
            continue
        if p.suffix == ".mcap":
            with SessionReader(p) as r:
                for name, rec in r.metadata.items():
                    for k, v in rec.items():
                        res.append((f"{p}: metadata {name}", f"{k}={v}"))
                for a in r.attachments():
                    res.append((f"{p}: attachment", a[0]))
                for m in r.iter_messages():
                    for path, s in strings_of(m.msg):
                        res.append((f"{p}: {m.topic} {path}", s))
        else:
            res.append((str(p), p.read_bytes().decode("utf-8", errors="replace")))
    return res


def report(out: Path) -> dict:
    return json.loads((out / "export_report.json").read_text())
