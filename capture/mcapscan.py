"""Reading an MCAP file record by record, tolerating damage: truncation, flipped bytes, zeroed regions.

:class:`Scan` walks the top-level records of a file from its start, without trusting its index.
Each chunk is decompressed and checked against its CRC; a record that cannot be read is noted as
a :class:`Damage` (byte range, what it was, why, and — for a chunk — how many messages of each
channel it held, from the message-index records that follow it) and skipped: the scan continues
at the next record, found by the damaged record's own length when the next record header is
plausible there, else by searching forward for the next chunk (resynchronisation). So a file
with a bad chunk in the middle still yields every readable chunk before and after it.

Used by :mod:`capture.sessionreader` (crashed files, the description of damage in errors) and
:mod:`capture.repair`, which also share :func:`complete_boundaries` (a killed writer's unfinished
last boundary).
"""

from __future__ import annotations

import io
import re
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: a chunk whose header claims more than this uncompressed is damaged (kinlab chunks are a few MB)
MAX_CHUNK_UNCOMPRESSED = 1 << 30
MAGIC = b"\x89MCAP0\r\n"
_HDR = struct.Struct("<BQ")

# chunk header: opcode, length, start, end, uncompressed size, crc, compression string, records length
_CHUNK_RE = re.compile(
    rb"\x06.{8}.{8}.{8}.{8}.{4}(?:\x04\x00\x00\x00zstd|\x03\x00\x00\x00lz4|\x00\x00\x00\x00)", re.DOTALL
)
# a metadata record with a short lower-case name (the session's facts), or the data-end record
_META_RE = re.compile(rb"\x0c.{8}[\x01-\x3f]\x00\x00\x00[a-z_]", re.DOTALL)
_DATA_END_RE = re.compile(rb"\x0f\x04\x00\x00\x00\x00\x00\x00\x00", re.DOTALL)


@dataclass
class Damage:
    """An unreadable byte range of a file."""

    offset: int  #: first byte of the unreadable range
    end: int  #: first byte after it
    what: str  #: "chunk", "metadata", "record header", "end of file", …
    reason: str
    #: messages lost per channel id (from the message indexes after a damaged chunk); empty if unknown
    messages: dict[int, int] = field(default_factory=dict)
    tail: bool = False  #: the file simply ends here (a killed writer), nothing readable after it

    @property
    def n_messages(self) -> int | None:
        return sum(self.messages.values()) if self.messages else None

    def describe(self, topic_of: dict[int, str] | None = None) -> str:
        n = self.end - self.offset
        s = f"{self.what} at byte {self.offset} ({n} bytes): {self.reason}"
        if self.messages:
            names = {c: (topic_of or {}).get(c, f"channel {c}") for c in self.messages}
            s += "; it held " + ", ".join(f"{k} {names[c]}" for c, k in sorted(self.messages.items()))
            s += " messages"
        return s


def _opcodes() -> set[int]:
    from mcap.opcode import Opcode

    return {int(o) for o in Opcode}


def _parse(op: int, body: bytes) -> Any:
    from mcap import records as R
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode

    s = ReadDataStream(io.BytesIO(body))
    cls: Any = {
        Opcode.ATTACHMENT: R.Attachment,
        Opcode.ATTACHMENT_INDEX: R.AttachmentIndex,
        Opcode.CHANNEL: R.Channel,
        Opcode.CHUNK: R.Chunk,
        Opcode.CHUNK_INDEX: R.ChunkIndex,
        Opcode.DATA_END: R.DataEnd,
        Opcode.FOOTER: R.Footer,
        Opcode.HEADER: R.Header,
        Opcode.MESSAGE_INDEX: R.MessageIndex,
        Opcode.METADATA: R.Metadata,
        Opcode.METADATA_INDEX: R.MetadataIndex,
        Opcode.SCHEMA: R.Schema,
        Opcode.STATISTICS: R.Statistics,
        Opcode.SUMMARY_OFFSET: R.SummaryOffset,
    }.get(Opcode(op))
    if op == Opcode.MESSAGE:
        rec = R.Message.read(s, len(body))
    elif cls is None:
        return None
    else:
        rec = cls.read(s)
    if s.count > len(body):
        raise ValueError("record longer than its length field")
    if isinstance(rec, R.Attachment):
        # mcap's Attachment.read skips the CRC field (the record's last 4 bytes): read it here
        crc = struct.unpack_from("<I", body, len(body) - 4)[0]
        if crc != 0:
            # the attachment CRC covers the record's fields before it
            if zlib.crc32(body[: len(body) - 4]) != crc:
                raise ValueError("attachment CRC mismatch")
    return rec


def decode_chunk(chunk: Any) -> list[Any]:
    """The records of a chunk: decompressed (size-guarded), CRC-checked, parsed. Raises on damage."""
    from mcap import records as R
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode

    if chunk.uncompressed_size > MAX_CHUNK_UNCOMPRESSED:
        raise ValueError(f"chunk claims {chunk.uncompressed_size} bytes uncompressed")
    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError(f"chunk decompressed to {len(data)} bytes, its header says {chunk.uncompressed_size}")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch (its content is corrupted)")
    out = []
    s = ReadDataStream(io.BytesIO(data))
    n = len(data)
    while s.count < n:
        op = s.read1()
        length = s.read8()
        if length > n - s.count:
            raise ValueError("record inside the chunk runs past its end")
        body = s.read(length)
        if op == Opcode.MESSAGE:
            out.append(R.Message.read(ReadDataStream(io.BytesIO(body)), length))
        elif op == Opcode.CHANNEL:
            out.append(R.Channel.read(ReadDataStream(io.BytesIO(body))))
        elif op == Opcode.SCHEMA:
            out.append(R.Schema.read(ReadDataStream(io.BytesIO(body))))
    return out


def _short(exc: BaseException) -> str:
    s = str(exc).strip() or type(exc).__name__
    name = type(exc).__name__
    return s if name in s or name in ("ValueError",) else f"{name}: {s}"


class Scan:
    """One tolerant pass over ``path``; iterate :meth:`records`, then read :attr:`damages` and friends.

    ``records()`` yields ``(offset, record)``: top-level records, and the records of each readable
    chunk in place of the chunk (with the chunk's offset). ``damages`` lists what was skipped;
    ``footer`` is the Footer record if the file ends properly.
    """

    def __init__(self, path: str | Path, window: int = 16 * 2**20) -> None:
        self.path = Path(path)
        self.size = self.path.stat().st_size
        self.damages: list[Damage] = []
        self.footer: Any = None
        self.data_end = False
        self.chunks_ok = 0
        self._window = window

    @property
    def readable_end(self) -> int | None:
        """Byte offset where a file that simply ends (killed writer) stops being readable, else None."""
        tails = [d for d in self.damages if d.tail]
        return tails[0].offset if tails else None

    @property
    def mid_damages(self) -> list[Damage]:
        """Damage other than a truncated end."""
        return [d for d in self.damages if not d.tail]

    def _plausible(self, fh, pos: int, ops: set[int]) -> bool:
        if pos == self.size:
            return True
        if pos + 9 > self.size:
            return False
        fh.seek(pos)
        op, length = _HDR.unpack(fh.read(9))
        return op in ops and length <= self.size - pos - 9

    def _resync(self, fh, start: int, ops: set[int]) -> int | None:
        """Offset of the next plausible chunk / metadata / data-end record at or after ``start``."""
        pos = start
        overlap = 64
        while pos < self.size:
            fh.seek(pos)
            buf = fh.read(self._window + overlap)
            if not buf:
                return None
            cands = sorted({m.start() for rx in (_CHUNK_RE, _META_RE, _DATA_END_RE) for m in rx.finditer(buf)})
            for c in cands:
                q = pos + c
                if q < start:
                    continue
                if self._plausible(fh, q, ops) and self._record_checks(fh, q, ops):
                    return q
            pos += self._window
        return None

    def _record_checks(self, fh, q: int, ops: set[int]) -> bool:
        fh.seek(q)
        op, length = _HDR.unpack(fh.read(9))
        if length > 2**31:
            return False
        body = fh.read(length)
        try:
            rec = _parse(op, body)
        except Exception:
            return False
        if rec is None:
            return False
        from mcap.records import Chunk

        if isinstance(rec, Chunk):
            try:
                decode_chunk(rec)
            except Exception:
                return False
        return self._plausible(fh, q + 9 + length, ops)

    def records(self) -> Iterator[tuple[int, Any]]:
        from mcap.records import Chunk, DataEnd, Footer, MessageIndex

        ops = _opcodes()
        with open(self.path, "rb") as fh:
            if fh.read(8) != MAGIC:
                raise ValueError("bad magic")
            pos = 8
            pending: Damage | None = None  # a damaged chunk whose message indexes may follow
            while pos < self.size:
                fh.seek(pos)
                hdr = fh.read(9)
                if len(hdr) < 9:
                    self.damages.append(
                        Damage(pos, self.size, "end of file", "the file ends inside a record header", tail=True)
                    )
                    return
                op, length = _HDR.unpack(hdr)
                if op not in ops or length > self.size - pos - 9:
                    nxt = self._resync(fh, pos + 1, ops)
                    if nxt is None:
                        truncated = op in ops
                        self.damages.append(
                            Damage(
                                pos,
                                self.size,
                                "end of file" if truncated else "record header",
                                "the file ends inside this record (writer killed or file cut)"
                                if truncated
                                else f"unknown record type 0x{op:02x}; nothing readable after it",
                                tail=True,
                            )
                        )
                        return
                    self.damages.append(
                        Damage(
                            pos, nxt, "record header", f"unreadable record header (type 0x{op:02x}, length {length})"
                        )
                    )
                    pending = None
                    pos = nxt
                    continue
                body = fh.read(length)
                try:
                    rec = _parse(op, body)
                    inner = decode_chunk(rec) if isinstance(rec, Chunk) else None
                except Exception as exc:  # damaged record: note it, skip it
                    from mcap.opcode import Opcode

                    what = Opcode(op).name.lower().replace("_", " ")
                    d = Damage(pos, pos + 9 + length, what, _short(exc))
                    self.damages.append(d)
                    pending = d if op == Opcode.CHUNK else None
                    nxt = pos + 9 + length
                    if not self._plausible(fh, nxt, ops):
                        r = self._resync(fh, pos + 1, ops)
                        nxt = self.size if r is None else r
                        d.end = nxt
                    pos = nxt
                    continue
                if isinstance(rec, MessageIndex):
                    if pending is not None and rec.records:
                        pending.messages[rec.channel_id] = pending.messages.get(rec.channel_id, 0) + len(rec.records)
                else:
                    pending = None
                if inner is not None:
                    self.chunks_ok += 1
                    for r in inner:
                        yield pos, r
                elif rec is not None:
                    if isinstance(rec, DataEnd):
                        self.data_end = True
                    yield pos, rec
                    if isinstance(rec, Footer):
                        self.footer = rec
                        return
                pos += 9 + length


def summary_crc_ok(path: str | Path) -> bool | None:
    """Whether the file's summary section matches its footer's CRC (None: no footer / no CRC)."""
    p = Path(path)
    size = p.stat().st_size
    if size < 8 + 9 + 20 + 8:
        return None
    with open(p, "rb") as fh:
        fh.seek(size - 8 - 29)
        tail = fh.read(29 + 8)
        if tail[-8:] != MAGIC or tail[0] != 0x02:
            return None
        summary_start, _offs, crc = struct.unpack("<QQI", tail[9:29])
        if crc == 0:
            return None
        if summary_start == 0:
            start = size - 8 - 29
        elif summary_start >= size - 8 - 29:
            return False
        else:
            start = summary_start
        fh.seek(start)
        data = fh.read(size - 8 - 4 - start)
    return zlib.crc32(data) == crc


def complete_boundaries(
    records: Iterator[tuple[int, Any]],
    unfinished: dict[int, int],
    schemas: dict[int, str] | None = None,
    channels: dict[int, tuple[str, int]] | None = None,
) -> Iterator[tuple[int, Any]]:
    """The records of a killed writer's file (``(offset, record)`` as :meth:`Scan.records` gives them),
    less the images of the boundary it was writing when it died.

    ``SessionWriter(split_images=True)`` writes a boundary's image chunks first and the chunk of its
    small topics (frame stamps, sync) last, so a file cut between the two holds images whose frame
    stamps never reached it. Messages of image-only chunks are held until a chunk with a message of a
    small topic follows; those still held at the end are dropped and counted in ``unfinished``
    (channel id → messages) when the file has frame stamps, and passed on when it has none (also once
    16 image-only chunks have come without any frame stamps: such a file is not split that way).
    Every other record passes at once, in file order; so do messages of an unknown channel (orphans).
    ``schemas`` (id → name) and ``channels`` (id → (topic, schema id)): what a trusted summary already
    knows; the stream's own records are added. The one rule of ``kinlab repair`` and of
    :class:`capture.sessionreader.SessionReader` on a recovered file."""
    from mcap.records import Channel, Schema
    from mcap.records import Message as McapMessage

    from capture.sessionwriter import IMAGE_TYPES
    from capture.topics import FRAME_STAMPS

    sch = dict(schemas or {})
    chan = dict(channels or {})
    held: list[tuple[int, Any]] = []
    chunk: list[tuple[int, Any]] = []
    chunk_off, small, held_chunks = -1, False, 0
    stamps = any(t == FRAME_STAMPS for t, _ in chan.values())

    def settle() -> Iterator[tuple[int, Any]]:
        nonlocal small, held_chunks
        if small or (not stamps and held_chunks >= 16):
            yield from held
            yield from chunk
            held.clear()
            held_chunks = 0
        elif chunk:
            held.extend(chunk)
            held_chunks += 1
        chunk.clear()
        small = False

    for off, rec in records:
        if isinstance(rec, Schema):
            sch.setdefault(rec.id, rec.name)
        elif isinstance(rec, Channel):
            chan.setdefault(rec.id, (rec.topic, rec.schema_id))
            stamps = stamps or rec.topic == FRAME_STAMPS
        if not isinstance(rec, McapMessage) or rec.channel_id not in chan:
            yield off, rec
            continue
        if off != chunk_off:  # a new chunk: the one before it is complete
            yield from settle()
            chunk_off = off
        chunk.append((off, rec))
        if sch.get(chan[rec.channel_id][1]) not in IMAGE_TYPES:
            small = True
    yield from settle()
    if held and not stamps:
        yield from held
    else:
        for _off, m in held:
            unfinished[m.channel_id] = unfinished.get(m.channel_id, 0) + 1


__all__ = ["Scan", "Damage", "complete_boundaries", "decode_chunk", "summary_crc_ok", "MAX_CHUNK_UNCOMPRESSED"]
