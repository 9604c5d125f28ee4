"""The session reader's own indexed pass (capture/sessionreader.py ``_iter_indexed``) against the mcap library.

The reader reads a complete file's chunks itself (one decompression context, the records parsed in place,
no copy of the messages it does not want, tuple-keyed merge) instead of ``McapReader.iter_messages``. These
tests hold it to the library's answer — the same messages in the same order, log times out of order across
overlapping chunks and ties included — and to the same damage detection (a chunk whose content fails its CRC,
a chunk index that points at no chunk).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from capture import topics
from capture.errors import SessionDamagedError
from capture.sessionreader import SessionReader
from capture.sessionwriter import SessionWriter

N = 40


def _write(path: Path, compression: str, rng: np.random.Generator) -> None:
    """Depth frames, frame stamps and sync events whose log times are out of order (a late frame lands in a
    later chunk, chunks overlap in time) and tie across topics."""
    from capture.records import SyncEvent

    with SessionWriter(path, compression=compression, chunk_size=120_000, fsync=False) as w:
        w.add_metadata("session", {"subject": "S1", "motion": "M02", "trial": 1})
        for i in range(N):
            t = 1_000_000_000 + i * 33_333_333
            lt = t + int(rng.integers(-80_000_000, 80_000_000)) if i % 5 == 3 else t  # some arrive late / early
            d = rng.integers(500, 4500, (120, 160), dtype=np.uint16)
            w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=t, log_time_ns=lt, sequence=100 + i)
            w.write_frame_stamp(
                stream="depth", frame_index=100 + i, device_timestamp_us=i * 33_333, stamp_ns=t, host_receive_ns=lt
            )
            for k in range(3):
                w.write_sync_event(SyncEvent("frame", lt + (0 if k == 0 else k * 1000), 7 * i + k))


def _library(path: Path, tops, start, end) -> list[tuple]:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return [
            (ch.topic, "" if sc is None else sc.name, m.log_time, m.publish_time, m.sequence, bytes(m.data))
            for sc, ch, m in make_reader(fh, validate_crcs=True).iter_messages(
                topics=tops, starting_at=start, ending_before=end, log_time_order=True
            )
        ]


def _ours(path: Path, tops, start, end, copy: bool, threads: int = 0) -> list[tuple]:
    with SessionReader(path) as r:
        assert not r.recovered
        return [
            (topic, tn, m.log_time, m.publish_time, m.sequence, bytes(m.data))
            for tn, topic, m in r._iter_raw(tops, start, end, copy=copy, threads=threads)
        ]


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_same_messages_in_the_same_order_as_the_mcap_library(tmp_path, compression):
    p = tmp_path / "capture.mcap"
    _write(p, compression, np.random.default_rng(3))
    t0 = 1_000_000_000
    cases = [
        (None, None, None),
        ([topics.DEPTH], None, None),
        ([topics.SYNC, topics.FRAME_STAMPS], None, None),
        ([topics.DEPTH, topics.SYNC], t0 + 200_000_000, t0 + 900_000_000),
        ([topics.SYNC, topics.DEPTH], t0 + 15 * 33_333_333, t0 + 15 * 33_333_333 + 1),  # one tie
    ]
    for tops, start, end in cases:
        ref = _library(p, tops, start, end)
        assert ref, (tops, start, end)
        times = [x[2] for x in ref]
        assert times == sorted(times)
        for copy, threads in ((True, 0), (False, 0), (False, 1), (True, 2), (False, 3)):
            assert _ours(p, tops, start, end, copy, threads) == ref, (tops, start, end, copy, threads)
    # the file really has chunks overlapping in time (else the merge is not exercised)
    with SessionReader(p) as r:
        cis = sorted(r._indexed()[1].chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(cis) > 5
    assert any(a.message_end_time > b.message_start_time for a, b in zip(cis, cis[1:], strict=False))


def test_borrowed_images_equal_copied_ones(tmp_path):
    p = tmp_path / "capture.mcap"
    _write(p, "zstd", np.random.default_rng(4))
    with SessionReader(p) as r:
        a = [
            (m.sequence, m.msg.header.frame_id, m.msg.encoding, np.array(m.msg.data))
            for m in r.iter_messages([topics.DEPTH])
        ]
        b = [
            (m.sequence, m.msg.header.frame_id, m.msg.encoding, np.array(m.msg.data))
            for m in r.iter_messages([topics.DEPTH], borrow=True)
        ]
    assert len(a) == N and [x[:3] for x in a] == [x[:3] for x in b]
    assert all(np.array_equal(x[3], y[3]) for x, y in zip(a, b, strict=True))


def _chunk_offsets(p: Path) -> list[int]:
    with SessionReader(p) as r:
        return sorted(ci.chunk_start_offset for ci in r._indexed()[1].chunk_indexes)


def test_a_chunk_whose_content_fails_its_crc_is_damage(tmp_path):
    """Uncompressed chunks: a flipped byte in a message decompresses fine, only the chunk CRC catches it."""
    p = tmp_path / "s" / "capture.mcap"
    p.parent.mkdir()
    _write(p, "none", np.random.default_rng(5))
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    b = bytearray(p.read_bytes())
    b[_chunk_offsets(p)[2] + 2000] ^= 0x10
    p.write_bytes(bytes(b))
    assert hashlib.sha256(p.read_bytes()).hexdigest() != digest
    for threads in (0, 2):  # raised in a worker thread, met by the caller
        with SessionReader(p) as r:
            assert not r.recovered  # the summary is intact: read through the index
            with pytest.raises(SessionDamagedError) as ei:
                list(r.iter_messages([topics.DEPTH], borrow=True, threads=threads))
        msg = str(ei.value)
        assert str(p) in msg and "chunk at byte" in msg and "CRC" in msg and "kinlab repair" in msg


def test_a_threaded_pass_stopped_early_leaves_no_thread(tmp_path):
    import threading

    p = tmp_path / "capture.mcap"
    _write(p, "zstd", np.random.default_rng(8))
    with SessionReader(p) as r:
        it = r.iter_messages([topics.DEPTH], threads=2)
        first = next(it)
        it.close()
    assert first.sequence == 100
    assert not [t for t in threading.enumerate() if t.name.startswith("kinlab-chunks")]


def test_a_chunk_index_pointing_at_no_chunk_is_damage(tmp_path):
    p = tmp_path / "s" / "capture.mcap"
    p.parent.mkdir()
    _write(p, "zstd", np.random.default_rng(6))
    b = bytearray(p.read_bytes())
    off = _chunk_offsets(p)[1]
    b[off] = 0x05  # the chunk's opcode
    p.write_bytes(bytes(b))
    with SessionReader(p) as r:
        assert not r.recovered
        with pytest.raises(SessionDamagedError) as ei:
            list(r.iter_messages([topics.SYNC]))
    assert str(p) in str(ei.value) and "kinlab repair" in str(ei.value)
