"""SessionReader: log times from the MessageIndex records, reading only the chunks that hold given log times."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from capture import topics
from capture.errors import SessionDamagedError
from capture.records import SyncEvent
from capture.sessionreader import SessionReader
from capture.sessionwriter import SessionWriter


def _write(path: Path, split: bool, n: int = 20, compression: str = "none") -> None:
    rng = np.random.default_rng(3)
    with SessionWriter(path, compression=compression, chunk_size=300_000, fsync=False, split_images=split) as w:
        for i in range(n):
            t = 5_000_000_000 + i * 33_333_333
            d = rng.integers(500, 4500, (160, 200), dtype=np.uint16)
            w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=t - 3, log_time_ns=t, sequence=i)
            w.write_frame_stamp(stream="depth", frame_index=i, device_timestamp_us=i, stamp_ns=t - 3, host_receive_ns=t)
            w.write_sync_event(SyncEvent("frame", t + 1, i, -1, f"F {i}"))


@pytest.mark.parametrize("split", [False, True])
def test_index_log_times_are_the_messages_log_times(tmp_path, split):
    p = tmp_path / "c.mcap"
    _write(p, split)
    with SessionReader(p) as r:
        for t in (topics.DEPTH, topics.SYNC, topics.FRAME_STAMPS):
            assert sorted(r.index_log_times(t)) == [m.log_time_ns for m in r.iter_messages([t])]
        assert r.index_log_times("/no/such/topic") == []
        ct = r.chunk_topics()
        assert ct and all(isinstance(x, frozenset) for x in ct)
        assert any(topics.DEPTH in x and topics.SYNC in x for x in ct) == (not split)


def test_index_log_times_none_without_an_index(tmp_path):
    p = tmp_path / "c.mcap"
    _write(p, True)
    cut = tmp_path / "cut" / "capture.mcap"
    cut.parent.mkdir()
    cut.write_bytes(p.read_bytes()[: p.stat().st_size * 2 // 3])  # a killed writer: no summary
    with SessionReader(cut) as r:
        assert r.recovered and r.index_log_times(topics.DEPTH) is None and r.chunk_topics() is None
        # the log-time filter still works on a streamed file (every chunk is read)
        lts = [m.log_time_ns for m in r.iter_messages([topics.DEPTH])][:3]
        assert [m.log_time_ns for m in r.iter_messages([topics.DEPTH], log_times=lts[1:2])] == lts[1:2]


def _damage_depth_chunk(path: Path, nth: int) -> list[int]:
    """Flip bytes inside the ``nth`` depth chunk; returns the log times it holds."""
    with open(path, "rb") as fh:
        s = make_reader(fh).get_summary()
    dcid = next(c for c, ch in s.channels.items() if ch.topic == topics.DEPTH)
    cis = sorted(
        (ci for ci in s.chunk_indexes if set(ci.message_index_offsets) == {dcid}), key=lambda c: c.chunk_start_offset
    )
    ci = cis[nth]
    with SessionReader(path) as r:
        lts = [m.log_time_ns for m in r.iter_messages([topics.DEPTH], ci.message_start_time, ci.message_end_time + 1)]
    off = ci.chunk_start_offset + ci.chunk_length // 2
    with open(path, "r+b") as fh:
        fh.seek(off)
        b = fh.read(4)
        fh.seek(off)
        fh.write(bytes(x ^ 0xA5 for x in b))
    return lts


@pytest.mark.parametrize("threads", [0, 2])
def test_log_times_filter_reads_only_the_chunks_that_hold_them(tmp_path, threads):
    """Uncompressed chunks: only the CRC catches the flipped bytes. Frames in other chunks read fine (the damaged
    chunk is not read); a frame in the damaged chunk is refused (a chunk that is read is checked)."""
    p = tmp_path / "capture.mcap"
    _write(p, True)
    with SessionReader(p) as r:
        all_lt = [m.log_time_ns for m in r.iter_messages([topics.DEPTH])]
    bad = _damage_depth_chunk(p, 1)
    assert bad and len(bad) < len(all_lt)
    good = [t for t in all_lt if t not in bad][::3]
    with SessionReader(p) as r:
        got = list(r.iter_messages([topics.DEPTH], log_times=good, threads=threads))
        assert [m.log_time_ns for m in got] == good and [m.sequence for m in got] == [all_lt.index(t) for t in good]
        with pytest.raises(SessionDamagedError, match="CRC"):
            list(r.iter_messages([topics.DEPTH], log_times=[bad[0]], threads=threads))
        with pytest.raises(SessionDamagedError):
            list(r.iter_messages([topics.DEPTH], threads=threads))
