"""Rewrite a capture.mcap in the layout the recorder writes today (same messages, same order, same metadata).

For benchmarks on an existing trial: ``capture.sessionwriter.SessionWriter(split_images=True)`` (what the recorder
uses since issue 15 item 5) puts each image topic into chunks of its own, so a reader that wants only the sync
events and the depth frames skips the colour chunks. This copies SRC record by record in file order (every
message with its log time, publish time, sequence and bytes; the metadata and attachments) into DST through the
recorder's writer, with the recorder's chunk size and SRC's compression — what the recorder would have written
for the same arrivals. The messages of each topic, in log-time order, are those of SRC (checked at the end).

    .venv/bin/python bench/capture_relayout.py SRC.mcap DST.mcap [--compression zstd|lz4|none]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def relayout(src: Path, dst: Path, compression: str | None = None) -> dict:
    from mcap.reader import make_reader
    from mcap.records import Attachment, Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    from capture.recorder import RecordOptions
    from capture.sessionwriter import SessionWriter

    with open(src, "rb") as fh:
        summary = make_reader(fh).get_summary()
    comps = {ci.compression for ci in summary.chunk_indexes} if summary is not None else set()
    if compression is None:
        compression = {"zstd": "zstd", "lz4": "lz4", "": "none"}.get(next(iter(comps), "zstd"), "zstd")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    n = 0
    with (
        open(src, "rb") as fh,
        SessionWriter(
            dst, compression=compression, chunk_size=RecordOptions().chunk_size, fsync=False, split_images=True
        ) as w,
    ):
        for rec in StreamReader(fh, skip_magic=False, emit_chunks=False).records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                ch = channels[rec.channel_id]
                sc = schemas.get(ch.schema_id)
                w.write_cdr(
                    ch.topic,
                    "" if sc is None else sc.name,
                    rec.data,
                    log_time_ns=rec.log_time,
                    publish_time_ns=rec.publish_time,
                    sequence=rec.sequence,
                )
                n += 1
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.name, rec.data, rec.media_type, rec.log_time)
    return {"messages": n, "compression": compression}


def _per_topic(path: Path) -> dict[str, list[tuple[int, int, int, int]]]:
    """Per topic: (log time, publish time, sequence, hash of the data) of each message, in log-time order."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, int, int, int]]] = {}
    with open(path, "rb") as fh:
        for _s, ch, m in make_reader(fh).iter_messages(log_time_order=True):
            out.setdefault(ch.topic, []).append((m.log_time, m.publish_time, m.sequence, hash(m.data)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    ap.add_argument("--compression", default=None, help="default: that of SRC's chunks")
    ap.add_argument("--no-check", action="store_true", help="skip the message-by-message comparison")
    a = ap.parse_args()
    if a.dst.exists():
        sys.exit(f"{a.dst} exists; give a new path")
    t = time.perf_counter()
    r = relayout(a.src, a.dst, a.compression)
    print(f"{a.dst}: {r['messages']} messages, {r['compression']}, {time.perf_counter() - t:.1f} s")
    if not a.no_check:
        same = _per_topic(a.src) == _per_topic(a.dst)
        print("per-topic messages equal to the source's:", same)
        if not same:
            sys.exit(1)


if __name__ == "__main__":
    main()
