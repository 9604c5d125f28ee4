"""Damaged session files: flipped bytes in a chunk, zeroed regions, cut files; repair keeps every readable chunk.

Each case through the CLI where a user meets it (``kinlab info``, ``kinlab repair``), plus the reader's own
error (a :class:`SessionDamagedError`, never a zstd/lz4/struct traceback) and atomic outputs.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from capture import topics
from capture.atomic import OutputExistsError, atomic_output, clean_stale, is_temp, temp_name
from capture.errors import SessionDamagedError
from capture.integrity import integrity_of
from capture.mcapscan import Scan
from capture.sessionreader import SessionReader
from capture.sessionwriter import SessionWriter

N = 12


def _write(path: Path, compression: str = "zstd") -> None:
    rng = np.random.default_rng(7)
    with SessionWriter(path, compression=compression, chunk_size=300_000, fsync=False) as w:
        w.add_metadata("session", {"subject": "S1", "motion": "M02", "trial": 1})
        for i in range(N):
            t = 1_000_000_000 + i * 33_333_333
            d = rng.integers(500, 4500, (240, 320), dtype=np.uint16)
            w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=t, log_time_ns=t, sequence=100 + i)
            w.write_frame_stamp(
                stream="depth", frame_index=100 + i, device_timestamp_us=i * 33_333, stamp_ns=t, host_receive_ns=t
            )


def _chunk_offsets(path: Path) -> list[int]:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        s = make_reader(fh).get_summary()
    return sorted(ci.chunk_start_offset for ci in s.chunk_indexes)


@pytest.fixture(params=["zstd", "lz4"])
def damaged(tmp_path: Path, request) -> tuple[Path, int]:
    """A capture whose third chunk has three flipped bytes in its compressed data; (path, chunks)."""
    p = tmp_path / "s" / "capture.mcap"
    p.parent.mkdir()
    _write(p, request.param)
    offs = _chunk_offsets(p)
    b = bytearray(p.read_bytes())
    for k in (200, 900, 1500):
        b[offs[2] + k] ^= 0x5A
    p.write_bytes(bytes(b))
    return p, len(offs)


def test_reader_names_the_damaged_chunk_and_what_to_do(damaged):
    p, _ = damaged
    with SessionReader(p) as r:
        with pytest.raises(SessionDamagedError) as ei:
            list(r.iter_frames(topics.DEPTH))
    msg = str(ei.value)
    assert str(p) in msg and "chunk at byte" in msg and "kinlab repair" in msg and topics.DEPTH in msg


def test_info_says_damaged_not_complete(damaged, capsys):
    p, _ = damaged
    code, out, err = run_cli(["info", p, "--json"], capsys)
    assert code == 0 and "Traceback" not in err
    s = json.loads(out)
    assert s["complete"] is False and len(s["damaged"]) == 1 and "chunk at byte" in s["damaged"][0]
    assert s["streams"]["depth"]["count"] < N
    code, out, _ = run_cli(["info", p], capsys)
    assert "DAMAGED" in out.splitlines()[0]


def test_repair_skips_the_bad_chunk_keeps_the_rest_and_counts_the_loss(damaged, tmp_path, capsys):
    p, n_chunks = damaged
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    out = tmp_path / "fixed.mcap"
    code, _, err = run_cli(["repair", p, "-o", out], capsys)
    assert code == 0 and "LOST" in err and "Traceback" not in err, err
    assert hashlib.sha256(p.read_bytes()).hexdigest() == digest, "repair never touches its source"
    with SessionReader(out) as r:
        assert not r.recovered
        seqs = [f.sequence for f in r.iter_frames(topics.DEPTH)]
        rep = r.metadata["repair"]
        integ = integrity_of(r)
    lost = N - len(seqs)
    # one chunk of about 300 kB holds one or two 150 kB frames: only those are lost, every other chunk is kept
    assert 1 <= lost <= 2 and seqs == sorted(seqs), seqs
    assert int(rep["messages_lost"]) >= lost and rep["damaged_ranges"] == "1"
    assert json.loads(rep["lost_topics"])[topics.DEPTH] == lost
    assert not integ.complete and "kinlab repair" in integ.problem and str(p) in integ.problem
    # and info of the repaired file does not call it complete
    code, o, _ = run_cli(["info", out, "--json"], capsys)
    assert json.loads(o)["complete"] is False


def test_zeroed_region_and_garbage_header_resync(tmp_path: Path):
    """A zeroed 64 kB region that wipes a chunk header: the scan resynchronises on the next chunk."""
    p = tmp_path / "capture.mcap"
    _write(p)
    offs = _chunk_offsets(p)
    b = bytearray(p.read_bytes())
    b[offs[3] : offs[3] + 65536] = bytes(65536)
    p.write_bytes(bytes(b))
    sc = Scan(p)
    n_img = sum(1 for _o, r in sc.records() if type(r).__name__ == "Message")
    assert sc.mid_damages and sc.footer is not None
    assert sc.chunks_ok >= len(offs) - 2 and n_img > 0


def test_cut_file_integrity_names_how_much_is_readable(tmp_path: Path, capsys):
    p = tmp_path / "capture.mcap"
    _write(p)
    data = p.read_bytes()
    cut = tmp_path / "cut" / "capture.mcap"
    cut.parent.mkdir()
    cut.write_bytes(data[: len(data) // 2])
    with SessionReader(cut) as r:
        it = integrity_of(r)
    assert it.summary == "missing" and 0 < it.main_count < N and it.unreadable_bytes > 0
    assert str(cut) in it.problem and "incomplete" in it.problem and str(it.main_count) in it.problem


def test_not_mcap_and_empty_files_are_clean_errors(tmp_path: Path, capsys):
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "magic.mcap").write_bytes(b"\x89MCAP0\r\n")
    for name in ("empty.mcap", "magic.mcap"):
        for cmd in (["info", tmp_path / name], ["repair", tmp_path / name, "-o", tmp_path / f"r_{name}"]):
            code, _, err = run_cli(cmd, capsys)
            assert code == 2 and "kinlab: error:" in err and "Traceback" not in err, (cmd, err)
            assert not (tmp_path / f"r_{name}").exists()
            assert not [q for q in tmp_path.iterdir() if is_temp(q)]


def test_atomic_output_failure_leaves_nothing_and_force(tmp_path: Path):
    out = tmp_path / "groundtruth.mcap"
    with pytest.raises(RuntimeError):
        with atomic_output(out) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("killed half way")
    assert not out.exists() and not list(tmp_path.iterdir())
    with atomic_output(out) as tmp:
        tmp.write_bytes(b"one")
    with pytest.raises(OutputExistsError, match="--force"):
        with atomic_output(out) as tmp:
            tmp.write_bytes(b"two")
    with pytest.raises(RuntimeError):  # a failed forced re-run keeps the previous complete output
        with atomic_output(out, force=True) as tmp:
            tmp.write_bytes(b"two")
            raise RuntimeError
    assert out.read_bytes() == b"one"
    # a temp of a dead process is removed by the next run; it is never the output
    stale = out.with_name(f".{out.name}.999999999.tmp")
    stale.write_bytes(b"stale")
    assert is_temp(stale) and not is_temp(out) and is_temp(temp_name(out))
    assert clean_stale(out) == [stale] and out.read_bytes() == b"one"
    assert os.listdir(tmp_path) == [out.name]
