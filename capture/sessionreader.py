"""Reading a session MCAP file lazily: indexed when complete, streaming over the complete chunks when not.

A session is a directory (ARCHITECTURE.md, "A session on disk"); each stage writes its own
MCAP file there (``capture.mcap`` by the recorder, then ``calibration.mcap``,
``groundtruth.mcap``, ``tracking.mcap``): :func:`resolve` finds one, :class:`SessionReader`
reads any of them — also a file whose writer was killed, and one with damaged chunks.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from capture import msgs, sessionfiles, topics
from capture.errors import CaptureError, SessionCorruptError, SessionDamagedError, SessionNotFoundError
from capture.images import image_array
from capture.records import DropRecord, Frame, FrameStamp, Message, SessionEvent, SyncEvent, TopicInfo

if TYPE_CHECKING:
    from mcap.reader import McapReader
    from mcap.summary import Summary

#: what one streaming pass over a file without an index collects: topics, (first, last) log time, metadata
_PassFacts = tuple[dict[str, TopicInfo], tuple[int, int] | None, dict[str, dict[str, str]]]


def resolve(path: str | os.PathLike, name: str = sessionfiles.CAPTURE) -> Path:
    """The MCAP file of a session: ``path`` itself if it is a file, else ``path/name``."""
    p = Path(path)
    if p.is_dir():
        p = p / name
    if not p.is_file():
        raise SessionNotFoundError(f"no session file at {p}: give a session folder holding {name}, or an .mcap file")
    return p


_RECORD = struct.Struct("<BQ")  #: opcode, length
_CHUNK_HEAD = struct.Struct("<QQQII")  #: message start/end time, uncompressed size, CRC, compression length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  #: channel id, sequence, log time, publish time
_OP_CHUNK, _OP_MESSAGE, _OP_MESSAGE_INDEX = 0x06, 0x05, 0x07


class _Decompressors:
    """zstd decompression contexts for a whole pass, one per thread that uses it (made on first use)."""

    def __init__(self) -> None:
        import threading

        self._local = threading.local()

    def decompress(self, compression: str, data: memoryview, size: int) -> bytes | memoryview:
        if compression == "zstd":
            z = getattr(self._local, "zstd", None)
            if z is None:
                import zstandard

                z = self._local.zstd = zstandard.ZstdDecompressor()
            return z.decompress(data, max_output_size=size)
        if compression == "lz4":
            import lz4.frame

            return lz4.frame.decompress(data)
        if compression == "":
            return data
        raise ValueError(f"unknown chunk compression {compression!r}")


def _read_chunk(fh: Any, ci: Any) -> memoryview:
    """The body of the chunk record that chunk index ``ci`` points at (checked against the index entry)."""
    off = ci.chunk_start_offset
    fh.seek(off)
    head = fh.read(_RECORD.size)
    if len(head) < _RECORD.size:
        raise ValueError(f"the chunk index points past the end of the file (byte {off})")
    op, length = _RECORD.unpack(head)
    if op != _OP_CHUNK or _RECORD.size + length != ci.chunk_length:
        raise ValueError(f"no chunk at byte {off} where the chunk index puts one")
    body = memoryview(fh.read(length))
    if len(body) < length or length < _CHUNK_HEAD.size + 8:
        raise ValueError(f"the chunk at byte {off} runs past the end of the file")
    return body


def _chunk_messages(
    body: memoryview,
    off: int,
    dctx: _Decompressors,
    info: dict[int, tuple[str, str]],
    chans: dict,
    start_ns: int | None,
    end_ns: int | None,
    copy: bool,
    at: frozenset[int] | None = None,
) -> list[tuple]:
    """The wanted messages of the chunk record ``body`` (at byte ``off``), as heap items
    (log time, chunk offset, place in the chunk, channel id, sequence, publish time, data);
    ``at``: only those with one of these log times.

    The chunk is decompressed (size-guarded), checked against its length and CRC, and its records walked
    in place; any inconsistency raises ValueError. Runs in a worker thread when the pass has some (the
    decompression and the CRC release the GIL)."""
    from capture.mcapscan import MAX_CHUNK_UNCOMPRESSED

    length = len(body)
    _t0, _t1, usize, crc, clen = _CHUNK_HEAD.unpack_from(body, 0)
    p = _CHUNK_HEAD.size + clen
    if p + 8 > length:
        raise ValueError("chunk header runs past the chunk")
    compression = bytes(body[_CHUNK_HEAD.size : p]).decode("utf-8")
    (dlen,) = struct.unpack_from("<Q", body, p)
    p += 8
    if p + dlen > length:
        raise ValueError("chunk data runs past the chunk")
    if usize > MAX_CHUNK_UNCOMPRESSED:
        raise ValueError(f"chunk claims {usize} bytes uncompressed")
    data = dctx.decompress(compression, body[p : p + dlen], usize)
    n = len(data)
    if n != usize:
        raise ValueError(f"chunk decompressed to {n} bytes, its header says {usize}")
    if crc != 0 and zlib.crc32(data) != crc:
        raise ValueError("chunk CRC mismatch (its content is corrupted)")
    mv = memoryview(data)
    out: list[tuple] = []
    unpack_rec, unpack_msg = _RECORD.unpack_from, _MESSAGE_HEAD.unpack_from
    rec_size, msg_size = _RECORD.size, _MESSAGE_HEAD.size
    pos = i = 0
    while pos < n:
        if pos + rec_size > n:
            raise ValueError("record header inside the chunk runs past its end")
        op, length = unpack_rec(mv, pos)
        start = pos + rec_size
        pos = start + length
        if pos > n:
            raise ValueError("record inside the chunk runs past its end")
        if op == _OP_MESSAGE:
            if length < msg_size:
                raise ValueError("message record shorter than its header")
            cid, seq, lt, pt = unpack_msg(mv, start)
            if cid in info:
                if (
                    (start_ns is None or lt >= start_ns)
                    and (end_ns is None or lt < end_ns)
                    and (at is None or lt in at)
                ):
                    payload = mv[start + msg_size : pos]
                    out.append((lt, off, i, cid, seq, pt, bytes(payload) if copy else payload))
            elif cid not in chans:
                raise ValueError(f"a message on channel {cid}, which the summary does not have")
        i += 1
    return out


def _decoded_chunks(
    fh: Any,
    cis: list,
    dctx: _Decompressors,
    info: dict[int, tuple[str, str]],
    chans: dict,
    start_ns: int | None,
    end_ns: int | None,
    copy: bool,
    threads: int,
    at: frozenset[int] | None = None,
) -> Iterator[tuple[Any, list[tuple]]]:
    """(chunk index, :func:`_chunk_messages` of it) for each of ``cis`` in that order: in this thread, or
    with ``threads`` workers decoding up to ``2 * threads`` chunks ahead (the file is read here, in order)."""
    if threads <= 0:
        for ci in cis:
            yield (
                ci,
                _chunk_messages(
                    _read_chunk(fh, ci), ci.chunk_start_offset, dctx, info, chans, start_ns, end_ns, copy, at
                ),
            )
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="kinlab-chunks")
    try:
        pending: deque = deque()
        todo = iter(cis)

        def submit() -> None:
            ci = next(todo, None)
            if ci is not None:
                body = _read_chunk(fh, ci)
                args = (body, ci.chunk_start_offset, dctx, info, chans, start_ns, end_ns, copy, at)
                pending.append((ci, pool.submit(_chunk_messages, *args)))

        for _ in range(2 * threads):
            submit()
        while pending:
            ci, fut = pending.popleft()
            submit()
            yield ci, fut.result()
    finally:  # the caller stopped early or met damage: drop what is queued, wait for what runs (one chunk)
        pool.shutdown(wait=True, cancel_futures=True)


@dataclass
class _StreamState:
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)


class SessionReader:
    """Read a session MCAP file lazily (never the whole file into memory).

    A complete file is read through its index (time-range seeks, counts from
    the summary). A file without a summary — its writer was killed or the disk
    filled — or with a damaged one is read by streaming over its complete
    chunks (:class:`capture.mcapscan.Scan`); then ``recovered`` is True and
    ``truncated_at`` the byte offset where the readable data ends.

    Damage inside the file (a chunk that does not decompress or fails its
    CRC, a message that does not decode) raises :class:`SessionDamagedError`
    naming the file, the byte offset, what it held and what to do
    (``kinlab repair``). With ``tolerant=True`` damaged chunks are skipped
    instead and listed in :attr:`damages` (``kinlab info``, ``repair``).
    """

    def __init__(self, path: str | os.PathLike, name: str = sessionfiles.CAPTURE, *, tolerant: bool = False) -> None:
        from mcap.reader import make_reader

        from capture.mcapscan import summary_crc_ok

        self.path = resolve(path, name)
        self.tolerant = tolerant
        self._fh = open(self.path, "rb")
        head = self._fh.read(8)
        if head[:5] != b"\x89MCAP":
            self._fh.close()
            raise SessionCorruptError(f"{self.path} is not an MCAP file (bad magic); is it a kinlab session?")
        self._fh.seek(0)
        self.recovered = False
        #: images dropped from a killed writer's unfinished last boundary (topic -> count; see _offset_records),
        #: known after a streaming pass over a recovered file
        self.unfinished: dict[str, int] = {}
        self.summary_damaged = False
        self.damages: list = []
        self._truncated_at: int | None = None
        self._scanned = False
        self._summary: Summary | None = None
        self._reader: McapReader | None = None
        if summary_crc_ok(self.path) is False:
            self.summary_damaged = True
        else:
            try:
                self._reader = make_reader(self._fh, validate_crcs=True)
                self._summary = self._reader.get_summary()
                if self._summary is not None:
                    self._check_summary(self._summary)
            except Exception:
                self.summary_damaged = self._tail_is_footer()
                self._summary = None
        if self._summary is None:
            self.recovered = True
            self._reader = None
        self._topics: dict[str, TopicInfo] | None = None
        self._metadata: dict[str, dict[str, str]] | None = None
        self._pass: _PassFacts | None = None

    def _indexed(self) -> tuple[McapReader, Summary]:
        """The index reader and summary of a file read through its index (``recovered`` False)."""
        if self._reader is None or self._summary is None:
            raise SessionCorruptError(f"{self.path}: read through an index it does not have (a kinlab bug)")
        return self._reader, self._summary

    def _tail_is_footer(self) -> bool:
        size = self.path.stat().st_size
        if size < 16:
            return False
        with open(self.path, "rb") as fh:
            fh.seek(size - 8)
            return fh.read(8) == b"\x89MCAP0\r\n"

    def _check_summary(self, s) -> None:
        """Reject a summary whose cross-references do not hold (a damaged file that passed the CRC)."""
        size = self.path.stat().st_size
        for ch in s.channels.values():
            if ch.schema_id != 0 and ch.schema_id not in s.schemas:
                raise ValueError("channel without schema")
        for ci in s.chunk_indexes:
            if ci.chunk_start_offset + ci.chunk_length > size:
                raise ValueError("chunk index past the end")
            for cid in ci.message_index_offsets:
                if cid not in s.channels:
                    raise ValueError("chunk index names an unknown channel")

    # -- damage
    def _topic_of(self) -> dict[int, str]:
        if self._summary is not None:
            return {cid: ch.topic for cid, ch in self._summary.channels.items()}
        return dict(getattr(self, "_stream_topic_of", {}))

    def _damaged(self, where: str, exc: BaseException | None = None) -> SessionDamagedError:
        """A SessionDamagedError for damage met while reading; describes every damaged range of the file."""
        from capture.mcapscan import Scan

        scan = Scan(self.path)
        topic_of: dict[int, str] = {}
        try:
            from mcap.records import Channel

            for _off, rec in scan.records():
                if isinstance(rec, Channel):
                    topic_of[rec.id] = rec.topic
        except Exception:
            pass
        topic_of.update(self._topic_of())
        mid = scan.mid_damages
        parts = [d.describe(topic_of) for d in mid[:3]]
        more = f" (and {len(mid) - 3} more)" if len(mid) > 3 else ""
        why = "; ".join(parts) + more if parts else (f"{type(exc).__name__}: {exc}" if exc else "unreadable data")
        return SessionDamagedError(
            f"{self.path} is damaged ({where}): {why}. The file is never rewritten: run "
            f"`kinlab repair {self.path} -o NEW.mcap` to copy every readable chunk into a new file, "
            f"then use the copy (what was lost is recorded in it)",
            damages=mid,
        )

    # -- raw iteration
    def _stream_records(self) -> Iterator[Any]:
        """Top-level records in file order, each readable chunk's records in its place (tolerant scan);
        in a file whose writer was killed, without the images of its unfinished boundary
        (:meth:`_offset_records`, :attr:`unfinished`)."""
        for _off, rec in self._offset_records():
            yield rec

    def _offset_records(self) -> Iterator[tuple[int, Any]]:
        """(offset of the record or its chunk, record), as :meth:`_scan_records` gives them; in a file
        without a (trusted) summary, less the images of a killed writer's unfinished last boundary, as
        ``kinlab repair`` drops them (:func:`capture.mcapscan.complete_boundaries`), counted in
        :attr:`unfinished` (topic → images)."""
        from mcap.records import Channel

        from capture.mcapscan import complete_boundaries

        if not self.recovered:
            yield from self._scan_records()
            return
        dropped: dict[int, int] = {}
        topic_of: dict[int, str] = {}
        for off, rec in complete_boundaries(self._scan_records(), dropped):
            if isinstance(rec, Channel):
                topic_of[rec.id] = rec.topic
            yield off, rec
        self.unfinished = {topic_of.get(c, f"channel {c}"): k for c, k in dropped.items()}

    def _scan_records(self) -> Iterator[tuple[int, Any]]:
        """(offset, record) of every readable top-level record and chunk record, in file order (tolerant scan)."""
        from mcap.records import Channel

        from capture.mcapscan import Scan

        scan = Scan(self.path)
        topic_of: dict[int, str] = {}
        self._stream_topic_of = topic_of
        seen = 0
        try:
            for off, rec in scan.records():
                if len(scan.mid_damages) > seen:
                    seen = len(scan.mid_damages)
                    if not self.tolerant:
                        raise self._damaged("while streaming")
                if isinstance(rec, Channel):
                    topic_of[rec.id] = rec.topic
                yield off, rec
        except SessionDamagedError:
            raise
        except Exception as exc:
            raise self._damaged("while streaming", exc) from None
        self.damages = list(scan.damages)
        self._truncated_at, self._scanned = scan.readable_end, True
        if scan.mid_damages and not self.tolerant:
            raise self._damaged("while streaming")

    @property
    def truncated_at(self) -> int | None:
        """Byte offset where the readable data of a damaged file ends (None for a complete file)."""
        if not self.recovered:
            return None
        if not self._scanned:
            for _ in self._stream_records():
                pass
        return self._truncated_at

    def _iter_indexed(
        self,
        want: set[str] | None,
        start_ns: int | None,
        end_ns: int | None,
        copy: bool,
        threads: int = 0,
        at: frozenset[int] | None = None,
    ) -> Iterator[tuple[str, int, str, Any]]:
        """(typename, channel id, topic, mcap Message) of a complete file through its chunk index, in log-time order.

        The order of the mcap library's ``iter_messages(log_time_order=True)``: log time, then the chunk's
        offset, then the message's place in its chunk (a stable sort of the file order by log time), built by
        the same lazy merge (a chunk is read when its first log time comes up; a message is given once no
        chunk still to read can hold an earlier one), but with tuple keys instead of the library's Python
        comparison objects. Each chunk is read once: decompressed, its length and CRC checked, its message
        records parsed in place; only the messages of the wanted channels are made, the other bytes are not
        copied. ``copy=False`` gives each message's data as a view into its chunk's decompressed buffer
        (postproc's one pass decodes and drops them); ``copy=True`` as its own bytes, like the library.
        ``threads`` > 0: that many worker threads decompress, check and parse the next chunks while the
        caller works on this one (the same messages in the same order; the CPU time is the same, the wall
        time shorter where a core is free). ``at``: only the messages with one of these log times, and only the
        chunks whose message index records hold one (the others are neither decompressed nor CRC-checked; each
        chunk read is checked in full). Damage raises (ValueError or the decompressor's error) for :meth:`_damaged`.
        """
        import heapq

        from mcap.records import Message as McapMessage

        _reader, summary = self._indexed()
        chans = summary.channels
        info: dict[int, tuple[str, str]] = {}
        for cid, ch in chans.items():
            if want is None or ch.topic in want:
                sc = summary.schemas.get(ch.schema_id) if ch.schema_id != 0 else None
                info[cid] = ("" if sc is None else sc.name, ch.topic)
        cis = []
        ixfh = open(self.path, "rb") if at is not None else None
        for ci in summary.chunk_indexes:  # mcap.reader._chunks_matching_topics' rule
            if start_ns is not None and ci.message_end_time < start_ns:
                continue
            if end_ns is not None and ci.message_start_time >= end_ns:
                continue
            if want is not None and ci.message_index_offsets and not any(c in info for c in ci.message_index_offsets):
                continue
            if at is not None and ci.message_index_offsets:
                lts = self._chunk_index_times(ixfh, ci, [c for c in ci.message_index_offsets if c in info])
                if lts is not None and not any(t in at for t in lts):
                    continue
            cis.append(ci)
        if ixfh is not None:
            ixfh.close()
        cis.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
        heap: list[tuple] = []
        dctx = _Decompressors()
        with open(self.path, "rb") as fh:  # its own handle: a pass may run in a thread beside other reads
            for ci, batch in _decoded_chunks(fh, cis, dctx, info, chans, start_ns, end_ns, copy, threads, at):
                key = (ci.message_start_time, ci.chunk_start_offset, -1)
                while heap and heap[0] < key:
                    lt, _off, _i, cid, seq, pt, data = heapq.heappop(heap)
                    typename, topic = info[cid]
                    yield (
                        typename,
                        cid,
                        topic,
                        McapMessage(channel_id=cid, sequence=seq, log_time=lt, publish_time=pt, data=data),
                    )
                for item in batch:
                    heapq.heappush(heap, item)
            while heap:
                lt, _off, _i, cid, seq, pt, data = heapq.heappop(heap)
                typename, topic = info[cid]
                yield (
                    typename,
                    cid,
                    topic,
                    McapMessage(channel_id=cid, sequence=seq, log_time=lt, publish_time=pt, data=data),
                )

    def _iter_raw(
        self,
        topics_: Iterable[str] | None,
        start_ns: int | None,
        end_ns: int | None,
        copy: bool = True,
        threads: int = 0,
        at: frozenset[int] | None = None,
    ) -> Iterator[tuple[str, str, Any]]:
        """Yield (typename, channel topic, mcap Message) in file order (streaming) or log-time order (indexed)."""
        want = None if topics_ is None else set(topics_)
        if not self.recovered and not self.tolerant:
            got: dict[int, int] = {}
            try:
                if self._indexed()[1].chunk_indexes:
                    for typename, cid, topic, message in self._iter_indexed(want, start_ns, end_ns, copy, threads, at):
                        got[cid] = got.get(cid, 0) + 1
                        yield typename, topic, message
                else:  # an indexed file without chunks: the mcap library streams its messages
                    for schema, channel, message in self._indexed()[0].iter_messages(
                        topics=None if want is None else list(want),
                        starting_at=start_ns,
                        ending_before=end_ns,
                        log_time_order=True,
                    ):
                        if at is not None and message.log_time not in at:
                            continue
                        got[channel.id] = got.get(channel.id, 0) + 1
                        yield ("" if schema is None else schema.name), channel.topic, message
            except SessionDamagedError:
                raise
            except Exception as exc:
                raise self._damaged("reading its chunks", exc) from None
            summary = self._summary
            stats = summary.statistics if summary is not None else None
            if summary is not None and stats is not None and start_ns is None and end_ns is None and at is None:
                # the index reader skips a wiped chunk silently: count what it gave
                for cid, n in stats.channel_message_counts.items():
                    ch = summary.channels.get(cid)
                    if ch is not None and (want is None or ch.topic in want) and got.get(cid, 0) < n:
                        short = ValueError(f"{ch.topic}: {got.get(cid, 0)} of the {n} indexed messages readable")
                        raise self._damaged("reading its chunks", short)
            return
        from mcap.records import Channel, Schema
        from mcap.records import Message as McapMessage

        st = _StreamState()
        if self._summary is not None:  # tolerant read of an indexed file: its summary knows every channel
            st.schemas.update(self._summary.schemas)
            st.channels.update(self._summary.channels)
        for rec in self._stream_records():
            if isinstance(rec, Schema):
                st.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                st.channels[rec.id] = rec
            elif isinstance(rec, McapMessage):
                ch = st.channels.get(rec.channel_id)
                if ch is None:
                    continue
                if want is not None and ch.topic not in want:
                    continue
                if start_ns is not None and rec.log_time < start_ns:
                    continue
                if end_ns is not None and rec.log_time >= end_ns:
                    continue
                if at is not None and rec.log_time not in at:
                    continue
                sc = st.schemas.get(ch.schema_id)
                yield ("" if sc is None else sc.name), ch.topic, rec

    def iter_messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        borrow: bool = False,
        threads: int = 0,
        log_times: Iterable[int] | None = None,
    ) -> Iterator[Message]:
        """Decoded messages of ``topics`` (all if None) with ``start_ns <= log_time < end_ns``, in log-time order.

        ``borrow=True`` (a one-pass reader of a complete file): a message's arrays (an image's pixels) may be
        read-only views into its chunk's decompressed buffer instead of its own bytes — no copy of each
        payload, but a caller that keeps a message keeps the whole chunk: copy what you keep.
        ``threads`` > 0 (a complete file): that many threads decompress the next chunks meanwhile.
        ``log_times``: only the messages with one of these log times (e.g. a few frames picked by their
        :meth:`index_log_times`); a complete file reads only the chunks that hold one."""
        at = None if log_times is None else frozenset(int(t) for t in log_times)
        for typename, topic, m in self._iter_raw(topics, start_ns, end_ns, copy=not borrow, threads=threads, at=at):
            try:
                decoded = msgs.deserialize(typename, m.data)
            except Exception as exc:
                raise SessionDamagedError(
                    f"{self.path}: a message on {topic} (log time {m.log_time} ns, sequence {m.sequence}) does not "
                    f"decode as {typename or 'its type'} ({type(exc).__name__}: {str(exc)[:120]}); the file is "
                    f"damaged or was not written by kinlab. Run `kinlab repair {self.path} -o NEW.mcap` for a copy "
                    "with every readable chunk (a damaged message inside a readable chunk stays damaged: "
                    "re-export the file if you can)"
                ) from None
            yield Message(topic, typename, m.log_time, m.publish_time, m.sequence, decoded)

    def _chunk_index_times(self, fh: Any, ci: Any, cids: Iterable[int]) -> list[int] | None:
        """Log times of the messages of channels ``cids`` in chunk ``ci``, from its MessageIndex records (the
        chunk itself is not read); None where a record is not what the chunk index says it is."""
        import numpy as np

        out: list[int] = []
        for cid in cids:
            off = ci.message_index_offsets.get(cid)
            if off is None:
                continue
            fh.seek(off)
            head = fh.read(_RECORD.size + 6)
            if len(head) < _RECORD.size + 6:
                return None
            op, length = _RECORD.unpack_from(head, 0)
            ch_id, nbytes = struct.unpack_from("<HI", head, _RECORD.size)
            if op != _OP_MESSAGE_INDEX or ch_id != cid or nbytes % 16 or 6 + nbytes != length:
                return None
            body = fh.read(nbytes)
            if len(body) < nbytes:
                return None
            out.extend(np.frombuffer(body, "<u8")[0::2].tolist())
        return out

    def chunk_topics(self) -> list[frozenset[str]] | None:
        """The topics of each chunk (file order), from the chunk index; None for a file not read through an index.
        Tells a reader whether the topics it wants share chunks with others (:class:`SessionWriter`'s
        ``split_images`` gives each image topic chunks of its own)."""
        if self.recovered or self.tolerant or self._summary is None:
            return None
        s = self._summary
        return [
            frozenset(s.channels[c].topic for c in ci.message_index_offsets)
            for ci in sorted(s.chunk_indexes, key=lambda c: c.chunk_start_offset)
        ]

    def index_log_times(self, topic: str) -> list[int] | None:
        """The log time of every message on ``topic``, from the file's MessageIndex records (one per chunk and
        channel, beside each chunk) — no chunk is decompressed. Chunks in file order, each chunk's messages in
        its order. None when the file is not read through an index (recovered, tolerant) or its message index
        does not agree with its summary (count, record layout): then read the messages themselves."""
        if self.recovered or self.tolerant or self._summary is None:
            return None
        s = self._summary
        cids = [cid for cid, ch in s.channels.items() if ch.topic == topic]
        out: list[int] = []
        with open(self.path, "rb") as fh:
            for ci in sorted(s.chunk_indexes, key=lambda c: c.chunk_start_offset):
                got = self._chunk_index_times(fh, ci, [c for c in cids if c in ci.message_index_offsets])
                if got is None:
                    return None
                out.extend(got)
        counts = s.statistics.channel_message_counts if s.statistics is not None else None
        if counts is None or len(out) != sum(int(counts.get(c, 0)) for c in cids):
            return None
        return out

    def iter_frames(self, topic: str, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Frame]:
        """Images of an image topic as :class:`Frame` records, in log-time order."""
        if topic in topics.STREAM_TOPICS:  # allow stream names ("depth", "color")
            topic = topics.STREAM_TOPICS[topic]
        for m in self.iter_messages([topic], start_ns, end_ns):
            if m.typename != "sensor_msgs/msg/Image":
                raise CaptureError(f"{self.path}: topic {topic} carries {m.typename}, not images")
            yield Frame(
                topic=topic,
                sequence=m.sequence,
                stamp_ns=msgs.time_ns(m.msg.header.stamp),
                log_time_ns=m.log_time_ns,
                encoding=m.msg.encoding,
                image=image_array(m.msg),
                frame_id=m.msg.header.frame_id,
            )

    def frame_stamps(self, stream: str | None = None) -> list[FrameStamp]:
        """Timing records of every frame of ``stream`` (all streams if None), in file order."""
        out = []
        for m in self.iter_messages([topics.FRAME_STAMPS]):
            rec = FrameStamp.from_msg(m.msg)
            if stream is None or rec.stream == stream:
                out.append(rec)
        return out

    def frame(self, topic: str, sequence: int) -> Frame:
        """The image with device frame index ``sequence`` on ``topic``, found through the index."""
        stream = topics.TOPIC_STREAMS.get(topic, topic)
        topic = topics.STREAM_TOPICS.get(topic, topic)
        cands = [s for s in self.frame_stamps(stream) if s.frame_index == sequence]
        for s in cands:
            for f in self.iter_frames(topic, s.host_receive_ns, s.host_receive_ns + 1):
                if f.sequence == (sequence & 0xFFFFFFFF):
                    return f
        for f in self.iter_frames(topic):  # sessions written without frame stamps
            if f.sequence == sequence:
                return f
        raise CaptureError(f"{self.path}: no frame with index {sequence} on {topic}")

    def sync_events(self) -> list[SyncEvent]:
        return [SyncEvent.from_msg(m.msg) for m in self.iter_messages([topics.SYNC])]

    def drops(self) -> list[DropRecord]:
        return [DropRecord.from_msg(m.msg) for m in self.iter_messages([topics.DROPS])]

    def events(self) -> list[SessionEvent]:
        return [SessionEvent.from_msg(m.msg) for m in self.iter_messages([topics.EVENTS])]

    def camera_info(self, topic: str = topics.COLOR_INFO) -> Any | None:
        """The last CameraInfo message on ``topic`` (a rosbags object), or None."""
        last = None
        for m in self.iter_messages([topic]):
            last = m.msg
        return last

    # -- summary facts
    def _full_pass(self) -> _PassFacts:
        """One streaming pass collecting topic counts, time range and metadata (files read without an index)."""
        done = getattr(self, "_pass", None)
        if done is not None:
            return done
        from mcap.records import Channel, Metadata, Schema
        from mcap.records import Message as McapMessage

        st = _StreamState()
        if self._summary is not None:
            st.schemas.update(self._summary.schemas)
            st.channels.update(self._summary.channels)
        counts: dict[str, list] = {}
        meta: dict[str, dict[str, str]] = {}
        lo = hi = None
        for rec in self._stream_records():
            if isinstance(rec, Schema):
                st.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                st.channels.setdefault(rec.id, rec)
            elif isinstance(rec, McapMessage):
                ch = st.channels.get(rec.channel_id)
                if ch is None:
                    continue
                sc = st.schemas.get(ch.schema_id)
                counts.setdefault(ch.topic, ["" if sc is None else sc.name, 0])[1] += 1
                lo = rec.log_time if lo is None else min(lo, rec.log_time)
                hi = rec.log_time if hi is None else max(hi, rec.log_time)
            elif isinstance(rec, Metadata):
                meta.setdefault(rec.name, {}).update(rec.metadata)
        span = None if lo is None or hi is None else (lo, hi)  # both set by the first message
        facts = ({t: TopicInfo(t, v[0], v[1]) for t, v in counts.items()}, span, meta)
        self._pass = facts
        return facts

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic → (type, message count); read from the file itself when it has no (trusted) index."""
        if self._topics is None:
            if not self.recovered and not self.tolerant:
                s = self._indexed()[1]
                counts = s.statistics.channel_message_counts if s.statistics else {}
                self._topics = {
                    ch.topic: TopicInfo(
                        ch.topic,
                        s.schemas[ch.schema_id].name if ch.schema_id in s.schemas else "",
                        int(counts.get(cid, 0)),
                    )
                    for cid, ch in s.channels.items()
                }
            else:
                self._topics = self._full_pass()[0]
        return self._topics

    @property
    def time_range(self) -> tuple[int, int] | None:
        """(first, last) message log time in ns, or None for an empty file."""
        st = self._summary.statistics if self._summary is not None else None
        if not self.recovered and not self.tolerant and st and st.message_count:
            return st.message_start_time, st.message_end_time
        return self._full_pass()[1]

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (a later record of the same name updates the earlier)."""
        if self._metadata is None:
            out: dict[str, dict[str, str]] = {}
            if not self.recovered:
                try:
                    for rec in self._indexed()[0].iter_metadata():
                        out.setdefault(rec.name, {}).update(rec.metadata)
                except Exception as exc:
                    raise SessionDamagedError(
                        f"{self.path} is damaged: a metadata record cannot be read ({type(exc).__name__}: "
                        f"{str(exc)[:120]}); run `kinlab repair {self.path} -o NEW.mcap` for a copy with every "
                        "readable record"
                    ) from None
            else:
                out = self._full_pass()[2]
            self._metadata = out
        return self._metadata

    def attachments(self) -> list[tuple[str, str, bytes]]:
        """(name, media type, data) of every attachment."""
        if not self.recovered:
            try:
                return [(a.name, a.media_type, a.data) for a in self._indexed()[0].iter_attachments()]
            except Exception as exc:
                raise SessionDamagedError(
                    f"{self.path} is damaged: an attachment cannot be read ({type(exc).__name__}); run "
                    f"`kinlab repair {self.path} -o NEW.mcap` for a copy with every readable record"
                ) from None
        from mcap.records import Attachment

        return [(a.name, a.media_type, a.data) for a in self._stream_records() if isinstance(a, Attachment)]

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> SessionReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
