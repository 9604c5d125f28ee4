"""SessionWriter(split_images=True): each image topic in chunks of its own, the small topics in theirs.

A reader that wants the sync events and the depth frames then decompresses (and CRC-checks) only their chunks;
the messages, their order per topic and a killed writer's losses are those of one shared chunk stream.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli, sigkill_when_ready
from mcap.reader import make_reader
from mcap.records import Channel
from mcap.records import Message as McapMessage

from capture import topics
from capture.errors import SessionDamagedError
from capture.mcapscan import Scan
from capture.records import FrameStamp, SyncEvent
from capture.sessionreader import SessionReader
from capture.sessionwriter import SessionWriter

REPO = Path(__file__).resolve().parents[2]
SMALL = (topics.SYNC, topics.FRAME_STAMPS, topics.EVENTS, topics.COLOR_INFO)


def _write(path: Path, split: bool, n: int = 24, compression: str = "zstd", chunk_size: int = 600_000) -> None:
    rng = np.random.default_rng(7)
    with SessionWriter(path, compression=compression, chunk_size=chunk_size, fsync=False, split_images=split) as w:
        w.add_metadata("session", {"subject": "S1"})
        for i in range(n):
            t = 1_000_000_000 + i * 33_333_333
            if i == 0:
                w.write_camera_info(
                    topics.COLOR_INFO, K=np.eye(3), D=(0.0,) * 5, width=320, height=240, stamp_ns=t, log_time_ns=t
                )
            d = rng.integers(500, 4500, (240, 320), dtype=np.uint16)
            c = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
            w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=t - 7, log_time_ns=t, sequence=i)
            w.write_frame_stamp(stream="depth", frame_index=i, device_timestamp_us=i, stamp_ns=t - 7, host_receive_ns=t)
            for k in range(6):  # 200 Hz sync events between the frames, some at a frame's log time
                w.write_sync_event(SyncEvent("frame", t + k * 5_000_000, 6 * i + k, -1, f"F {6 * i + k}"))
            w.write_image(topics.COLOR, c, encoding="rgb8", stamp_ns=t - 7, log_time_ns=t + 1, sequence=i)
            w.write_frame_stamp(
                stream="color", frame_index=i, device_timestamp_us=i, stamp_ns=t - 7, host_receive_ns=t + 1
            )


def _chunk_topics(path: Path) -> list[set[str]]:
    with open(path, "rb") as fh:
        s = make_reader(fh).get_summary()
    return [{s.channels[c].topic for c in ci.message_index_offsets} for ci in s.chunk_indexes]


def _per_topic(path: Path) -> dict[str, list[tuple]]:
    out: dict[str, list[tuple]] = {}
    with SessionReader(path) as r:
        for m in r.iter_messages():
            out.setdefault(m.topic, []).append((m.log_time_ns, m.publish_time_ns, m.sequence, repr(m.msg)))
    return out


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_image_topics_get_chunks_of_their_own_and_the_messages_are_the_same(tmp_path, compression):
    a, b = tmp_path / "shared.mcap", tmp_path / "lanes.mcap"
    _write(a, split=False, compression=compression)
    _write(b, split=True, compression=compression)
    shared, lanes = _chunk_topics(a), _chunk_topics(b)
    assert any(topics.DEPTH in t and topics.COLOR in t for t in shared)  # the old layout interleaves them
    for t in lanes:  # one image topic alone, or only small topics
        assert t in ({topics.DEPTH}, {topics.COLOR}) or not (t & {topics.DEPTH, topics.COLOR}), t
    assert sum(t == {topics.DEPTH} for t in lanes) >= 3 and any(topics.SYNC in t for t in lanes)
    assert _per_topic(a) == _per_topic(b)  # per topic: the same messages, the same (log-time) order
    with SessionReader(a) as ra, SessionReader(b) as rb:
        assert {k: v.count for k, v in ra.topics.items()} == {k: v.count for k, v in rb.topics.items()}
        assert ra.metadata == rb.metadata and ra.time_range == rb.time_range
    with open(b, "rb") as fh:  # the mcap library reads it too (a chunk of one topic is an ordinary chunk)
        n = sum(1 for _ in make_reader(fh).iter_messages(log_time_order=True))
    assert n == 24 * 10 + 1


def _flip_in_chunk(path: Path, topic: str, nth: int = 1) -> None:
    """Flip bytes in the middle of the ``nth`` chunk holding ``topic`` only (its data, not its header)."""
    with open(path, "rb") as fh:
        s = make_reader(fh).get_summary()
    cis = [ci for ci in s.chunk_indexes if {s.channels[c].topic for c in ci.message_index_offsets} == {topic}]
    ci = sorted(cis, key=lambda c: c.chunk_start_offset)[nth]
    off = ci.chunk_start_offset + ci.chunk_length // 2
    with open(path, "r+b") as fh:
        fh.seek(off)
        b = bytearray(fh.read(3))
        fh.seek(off)
        fh.write(bytes(x ^ 0x5A for x in b))


def test_a_chunk_not_wanted_is_not_read_one_wanted_is_crc_checked(tmp_path):
    """Uncompressed chunks, so only the CRC can catch the flipped bytes: a damaged colour chunk does not stop a
    reader of sync, stamps and depth (it is not read), but it stops a reader of colour; a damaged depth chunk
    stops a reader of depth."""
    p = tmp_path / "capture.mcap"
    _write(p, split=True, compression="none")
    _flip_in_chunk(p, topics.COLOR)
    with SessionReader(p) as r:
        got = [m.topic for m in r.iter_messages([topics.SYNC, topics.FRAME_STAMPS, topics.DEPTH], threads=2)]
        assert got.count(topics.DEPTH) == 24 and got.count(topics.SYNC) == 144
        with pytest.raises(SessionDamagedError, match="kinlab repair"):
            list(r.iter_messages([topics.COLOR]))
    q = tmp_path / "q" / "capture.mcap"
    q.parent.mkdir()
    _write(q, split=True, compression="none")
    _flip_in_chunk(q, topics.DEPTH)
    with SessionReader(q) as r:
        assert sum(1 for _ in r.iter_messages([topics.SYNC])) == 144
        with pytest.raises(SessionDamagedError, match="CRC"):
            list(r.iter_messages([topics.SYNC, topics.DEPTH]))


def test_sigkilled_writer_with_lanes_loses_the_same_span_of_every_stream(tmp_path):
    """The lanes share their boundaries: a killed writer loses only the open lanes, about the same stretch of
    time for depth, colour and the sync events (a kill between two lanes' writes at a boundary leaves the later
    lanes one boundary shorter); every written chunk reads back, its channel records before its messages."""
    script = textwrap.dedent(f"""
        import sys, numpy as np
        sys.path.insert(0, {str(REPO)!r})
        from capture.sessionwriter import SessionWriter
        from capture.records import SyncEvent
        from capture import topics
        w = SessionWriter({str(tmp_path / "capture.mcap")!r}, chunk_size=300_000, split_images=True)
        w.add_metadata("session", {{"subject": "S9"}})
        rng = np.random.default_rng(1)
        for i in range(10_000):
            d = rng.integers(0, 4000, (120, 160), dtype=np.uint16)
            c = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
            w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=i, log_time_ns=10 * i, sequence=i)
            w.write_sync_event(SyncEvent("frame", 10 * i + 1, i, -1, f"F {{i}}"))
            w.write_image(topics.COLOR, c, encoding="rgb8", stamp_ns=i, log_time_ns=10 * i + 2, sequence=i)
            if i == 40:
                print("ready", flush=True)
    """)
    sigkill_when_ready(script)
    with SessionReader(tmp_path) as r:
        seqs = {t: [m.sequence for m in r.iter_messages([t])] for t in (topics.DEPTH, topics.COLOR, topics.SYNC)}
        assert r.recovered
    n = {t: len(s) for t, s in seqs.items()}
    assert min(n.values()) >= 35, n  # "ready" after frame 40; one boundary (300 kB) holds at most 4 frames
    assert max(n.values()) - min(n.values()) <= 4, n
    for t, s in seqs.items():
        assert s == list(range(n[t])), t  # every stream contiguous from the start


def test_the_recorder_writes_image_topics_in_chunks_of_their_own(tmp_path, capsys):
    code, _, err = run_cli(
        ["record", tmp_path / "s", "--device", "pattern", "--seconds", "1", "--background", "0.3", "--no-status"],
        capsys,
    )
    assert code == 0, err
    p = tmp_path / "s" / "capture.mcap"
    images = {topics.DEPTH, topics.COLOR, topics.BG_DEPTH, topics.BG_COLOR}
    for t in _chunk_topics(p):
        assert len(t & images) <= 1 and (not (t & images) or t <= images), t
    with SessionReader(p) as r:
        st = [FrameStamp.from_msg(m.msg) for m in r.iter_messages([topics.FRAME_STAMPS])]
        depth = [(m.sequence, m.publish_time_ns) for m in r.iter_messages([topics.DEPTH])]
    assert len(depth) >= 5  # about 30 in 1 s; fewer on a loaded host
    assert [(s.frame_index, s.stamp_ns) for s in st if s.stream == "depth"] == depth


def test_repair_drops_the_images_of_a_boundary_cut_before_its_frame_stamps(tmp_path, capsys):
    """A boundary is written images first, its small topics (frame stamps, sync) last: a recorder killed
    between the two leaves images whose stamps never reached the file. `kinlab repair` keeps every earlier
    boundary and drops those images (counted lost): no image without its frame stamp. The reader of the
    unrepaired file gives those frames too (SessionReader.unfinished counts the images it leaves out)."""
    full = tmp_path / "full.mcap"
    _write(full, split=True)
    with open(full, "rb") as fh:
        s = make_reader(fh).get_summary()
    chunks = [
        (ci.chunk_start_offset, {s.channels[c].topic for c in ci.message_index_offsets}) for ci in s.chunk_indexes
    ]
    # the last boundary whose image chunks come before its small-topic chunk
    last = max(i for i, (_, t) in enumerate(chunks) if t & set(SMALL) and i > 0 and not chunks[i - 1][1] & set(SMALL))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[: chunks[last][0]])  # killed before the last boundary's small chunk
    raw: dict[str, list] = {}  # the cut file holds depth images without their frame stamps
    chan: dict[int, str] = {}
    for _off, rec in Scan(cut).records():
        if isinstance(rec, Channel):
            chan[rec.id] = rec.topic
        elif isinstance(rec, McapMessage):
            raw.setdefault(chan[rec.channel_id], []).append(rec.sequence)
    orphans = raw[topics.DEPTH]
    with SessionReader(cut) as r:
        assert r.recovered
        stamped = {st.frame_index for st in r.frame_stamps("depth")}
        seen = [fr.sequence for fr in r.iter_frames(topics.DEPTH)]
        # the reader of an unrepaired capture gives the same frames as its repair: each with its stamp
        assert seen == sorted(stamped) and r.unfinished.get(topics.DEPTH, 0) == len(set(orphans) - stamped) > 0
        assert r.topics[topics.DEPTH].count == len(seen)
    code, _, err = run_cli(["repair", cut, "-o", tmp_path / "fixed.mcap"], capsys)
    assert code == 0, err
    with SessionReader(tmp_path / "fixed.mcap") as r:
        kept = [fr.sequence for fr in r.iter_frames(topics.DEPTH)]
        assert kept == sorted(stamped) and {st.frame_index for st in r.frame_stamps("depth")} == set(kept)
        assert int(r.metadata["repair"]["messages_lost"]) >= len(set(orphans) - stamped)
