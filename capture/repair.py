"""``kinlab repair``: rewrite a crashed or damaged session file into a complete, indexed one."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from capture.compression import compression_type
from capture.errors import CaptureError, SessionCorruptError, SessionExistsError
from capture.sessionreader import SessionReader, resolve
from capture.sessionwriter import PROFILE


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` recovered, and what it could not."""

    source: str
    output: str
    messages: int
    topics: dict[str, int]
    metadata: int
    attachments: int
    was_complete: bool
    bytes_unreadable: int
    messages_lost: int | None = 0  #: messages of the source that are not in the output (None: unknown)
    damaged: tuple[str, ...] = ()  #: one description per unreadable byte range of the source
    lost_topics: tuple[tuple[str, int], ...] = ()  #: (topic, messages lost) where known

    @property
    def lossless(self) -> bool:
        return self.messages_lost == 0 and not self.damaged


def repair(src: str | os.PathLike, dst: str | os.PathLike, compression: str = "zstd") -> RepairReport:
    """Rewrite a crashed or damaged session file into a complete, indexed one.

    Reads ``src`` record by record (:class:`capture.mcapscan.Scan`: the source is opened read-only
    and never modified; its index is not trusted), skips every chunk or record that cannot be read
    and keeps every readable one — schemas, channels, messages with their log/publish times and
    sequences, metadata, attachments — in the new file ``dst``, written atomically. Counts what was
    lost (from the message indexes after a damaged chunk, or the source's statistics) and records
    it in a ``repair`` metadata record of ``dst``, so later stages warn about the loss.
    """
    import json

    from mcap.records import Attachment, Channel, Metadata, Schema
    from mcap.records import Message as McapMessage
    from mcap.writer import Writer

    from capture.atomic import atomic_output
    from capture.integrity import REPAIR_RECORD
    from capture.mcapscan import Scan, complete_boundaries
    from capture.version import version

    src_p = resolve(src)
    dst_p = Path(dst)
    if dst_p.resolve() == src_p.resolve():
        raise CaptureError("repair never rewrites the original: give an output path (-o) different from the input")
    if dst_p.exists():
        raise SessionExistsError(f"{dst_p} already exists; choose a new output path")
    if not dst_p.parent.is_dir():
        raise CaptureError(f"cannot create {dst_p}: its folder does not exist")
    probe = SessionReader(src_p, tolerant=True)
    was_complete = not probe.recovered
    summary = probe._summary
    probe.close()
    known_schemas: dict[int, Any] = dict(summary.schemas) if summary is not None else {}
    known_channels: dict[int, Any] = dict(summary.channels) if summary is not None else {}
    expected_total = None
    expected_by_channel: dict[int, int] = {}
    if summary is not None and summary.statistics is not None:
        expected_total = int(summary.statistics.message_count)
        expected_by_channel = {int(k): int(v) for k, v in summary.statistics.channel_message_counts.items()}
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    counts: dict[str, int] = {}
    by_channel: dict[int, int] = {}
    topic_of: dict[int, str] = {cid: ch.topic for cid, ch in known_channels.items()}
    orphans = 0
    n = n_meta = n_att = 0
    scan = Scan(src_p)

    def _schema(sid: int, w) -> int:
        if sid == 0:
            return 0
        if sid not in schema_map:
            sc = known_schemas.get(sid)
            if sc is None:
                return -1
            schema_map[sid] = w.register_schema(sc.name, sc.encoding, sc.data)
        return schema_map[sid]

    def _channel(cid: int, w) -> int | None:
        if cid in channel_map:
            return channel_map[cid]
        ch = known_channels.get(cid)
        if ch is None:
            return None
        sid = _schema(ch.schema_id, w)
        if sid < 0:
            return None
        channel_map[cid] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))
        topic_of[cid] = ch.topic
        return channel_map[cid]

    unfinished: dict[int, int] = {}  # channel -> images of a killed writer's unfinished boundary (dropped)

    def _write(w, cid: int, m) -> None:
        nonlocal n
        w.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
        n += 1
        by_channel[m.channel_id] = by_channel.get(m.channel_id, 0) + 1
        t = topic_of[m.channel_id]
        counts[t] = counts.get(t, 0) + 1

    records = scan.records()
    if not was_complete:  # a killed writer's file: no image without its frame stamps (mcapscan.complete_boundaries)
        records = complete_boundaries(
            records,
            unfinished,
            {k: v.name for k, v in known_schemas.items()},
            {k: (v.topic, v.schema_id) for k, v in known_channels.items()},
        )

    with atomic_output(dst_p) as tmp:
        with open(tmp, "xb") as out:
            w = Writer(out, chunk_size=4 * 2**20, compression=compression_type(compression))
            w.start(profile=PROFILE, library=f"kinlab {version()} (repair)")
            try:
                for _off, rec in records:
                    if isinstance(rec, Schema):
                        known_schemas.setdefault(rec.id, rec)
                    elif isinstance(rec, Channel):
                        known_channels.setdefault(rec.id, rec)
                        topic_of.setdefault(rec.id, rec.topic)
                    elif isinstance(rec, McapMessage):
                        cid = _channel(rec.channel_id, w)
                        if cid is None:
                            orphans += 1
                            continue
                        _write(w, cid, rec)
                    elif isinstance(rec, Metadata):
                        if rec.name == REPAIR_RECORD:
                            continue  # an earlier repair's record: this repair writes its own
                        w.add_metadata(rec.name, dict(rec.metadata))
                        n_meta += 1
                    elif isinstance(rec, Attachment):
                        w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
                        n_att += 1
            except ValueError as exc:  # bad magic: not an MCAP file at all
                raise SessionCorruptError(f"{src_p}: {exc}; nothing to recover") from None
            if n == 0 and n_meta == 0:
                raise SessionCorruptError(f"{src_p}: no complete chunk could be read; nothing to recover")
            # what was lost: the damaged chunks' message indexes, orphans, or the source's own statistics
            lost_ch: dict[int, int] = {}
            unknown = False
            for d in scan.damages:
                if d.tail and summary is None:
                    continue  # a killed writer's unfinished end: those messages were never complete
                if d.messages:
                    for c, k in d.messages.items():
                        lost_ch[c] = lost_ch.get(c, 0) + k
                elif d.what == "chunk" or not d.tail:
                    unknown = True
            if expected_total is not None:
                lost = max(expected_total - n, 0)
                lost_ch = {
                    c: k - by_channel.get(c, 0) for c, k in expected_by_channel.items() if k > by_channel.get(c, 0)
                }
                unknown = False
            else:
                for c, k in unfinished.items():
                    lost_ch[c] = lost_ch.get(c, 0) + k
                lost = sum(lost_ch.values()) + orphans
            size = src_p.stat().st_size
            unreadable = sum(d.end - d.offset for d in scan.damages)
            damaged = tuple(d.describe(topic_of) for d in scan.damages)
            lost_topics = tuple(sorted((topic_of.get(c, f"channel {c}"), k) for c, k in lost_ch.items()))
            messages_lost = None if (unknown and lost == 0) else lost
            w.add_metadata(
                REPAIR_RECORD,
                {
                    "source": str(src_p),
                    "source_bytes": str(size),
                    "source_complete": "yes" if was_complete else "no",
                    "messages_kept": str(n),
                    "messages_lost": "unknown" if messages_lost is None else str(messages_lost),
                    "bytes_unreadable": str(unreadable),
                    "damaged_ranges": str(len(scan.mid_damages)),
                    "lost_topics": json.dumps(dict(lost_topics)),
                    "damage": json.dumps(list(damaged)[:50]),
                },
            )
            w.finish()
            out.flush()
    return RepairReport(
        str(src_p),
        str(dst_p),
        n,
        counts,
        n_meta,
        n_att,
        was_complete and not scan.damages,
        unreadable,
        messages_lost,
        damaged,
        lost_topics,
    )
