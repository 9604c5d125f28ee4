"""The zstd level of capture's MCAP writer rests on an mcap internal: fail loudly if mcap changes it.

mcap (1.6.0, the newest release) has no compression-level setting: ``mcap.writer.Writer``
compresses each chunk with the module-level ``zstandard.compress(chunk_data)`` (level 3).
capture/compression.py replaces ``mcap.writer.zstandard`` by ``_LevelledZstd`` to choose the level.
pyproject.toml pins mcap to the range this was tested on (constraints.txt to the exact version).
If one of these tests fails after an mcap upgrade: read the new ``mcap/writer.py``, use its own
level setting if it has one (and delete the proxy), else adapt ``_LevelledZstd``; then widen the
pin (docs/DEVELOPING.md, "Upgrading dependencies").
"""

from __future__ import annotations

import inspect
from importlib.metadata import version

import numpy as np
import pytest

WHAT_TO_DO = (
    "capture/compression.py sets the zstd level by replacing mcap.writer.zstandard; see this test's "
    "docstring and docs/DEVELOPING.md 'Upgrading dependencies'"
)


def test_mcap_version_is_the_tested_one():
    v = tuple(int(x) for x in version("mcap").split(".")[:2])
    assert (1, 6) <= v < (1, 7), f"mcap {version('mcap')} is not the tested 1.6.x: {WHAT_TO_DO}"


def test_mcap_writer_still_compresses_through_the_module_attribute():
    import mcap.writer as mw

    src = inspect.getsource(mw.Writer)
    assert hasattr(mw, "zstandard"), f"mcap.writer no longer has a 'zstandard' attribute: {WHAT_TO_DO}"
    assert src.count("zstandard.compress(") == 1, (
        f"mcap.writer.Writer no longer calls zstandard.compress(): {WHAT_TO_DO}"
    )
    params = inspect.signature(mw.Writer.__init__).parameters
    assert not ({"compression_level", "zstd_level", "level"} & params.keys()), (
        f"mcap.writer.Writer now takes a compression level itself: use it and drop the proxy ({WHAT_TO_DO})"
    )


@pytest.mark.parametrize("level", [1, 9])
def test_written_chunks_are_exactly_zstd_at_the_chosen_level(tmp_path, level):
    import mcap.writer as mw
    import zstandard
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    from capture import topics
    from capture.compression import _LevelledZstd
    from capture.sessionwriter import SessionWriter

    p = tmp_path / "s.mcap"
    img = (np.arange(480 * 640, dtype=np.uint32) % 4099).astype(np.uint16).reshape(480, 640)
    with SessionWriter(p, compression=f"zstd:{level}", chunk_size=2**20, fsync=False) as w:
        for i in range(3):
            t = 10**9 + i * 33_333_333
            w.write_image(topics.DEPTH, img + i, encoding="16UC1", stamp_ns=t, log_time_ns=t, sequence=i)
    assert isinstance(mw.zstandard, _LevelledZstd), f"the writer no longer installs the level proxy: {WHAT_TO_DO}"
    with open(p, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert chunks and all(c.compression == "zstd" for c in chunks)
    for c in chunks:
        plain = zstandard.ZstdDecompressor().decompress(c.data, max_output_size=c.uncompressed_size)
        assert c.data == zstandard.ZstdCompressor(level=level).compress(plain), (
            f"chunk not compressed at zstd level {level}: {WHAT_TO_DO}"
        )
