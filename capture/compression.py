"""Chunk compression of session MCAP files: the ``--compression`` spec and the zstd level.

``parse_compression`` reads ``zstd`` / ``zstd:N`` / ``lz4`` / ``none``; :func:`compression_type`
turns a spec into mcap's ``CompressionType`` and sets the zstd level of the current thread's
writer through :class:`_LevelledZstd`, a stand-in for ``mcap.writer.zstandard`` (mcap has no
level setting of its own; tests/capture/test_mcap_zstd_seam.py fails loudly if mcap changes).
"""

from __future__ import annotations

from capture.errors import CaptureError

DEFAULT_ZSTD_LEVEL = 1


def parse_compression(spec: str) -> tuple[str, int | None]:
    """``"zstd"`` / ``"zstd:N"`` / ``"lz4"`` / ``"none"`` -> (codec, zstd level or None).

    zstd defaults to level 1: on a 640×480 depth + colour stream it compresses
    about 2.5× faster than level 3 for 0.46 instead of 0.43 of the raw size
    (bench/record.py), which is what lets one writer thread keep up with 30 Hz
    on a loaded 2-core machine with room to spare.
    """
    codec, _, level = str(spec).partition(":")
    if codec not in ("zstd", "lz4", "none") or (level and codec != "zstd"):
        raise CaptureError(
            f"unknown compression {spec!r}; use zstd, zstd:LEVEL (1-19, or negative for faster), lz4 or none"
        )
    if codec != "zstd":
        return codec, None
    try:
        lv = int(level) if level else DEFAULT_ZSTD_LEVEL
    except ValueError:
        raise CaptureError(f"compression {spec!r}: the zstd level must be an integer") from None
    if not -7 <= lv <= 19 or lv == 0:
        raise CaptureError(f"compression {spec!r}: zstd level must be within -7..-1 or 1..19")
    return codec, lv


class _LevelledZstd:
    """Stands in for the ``zstandard`` module inside ``mcap.writer``.

    mcap 1.6 compresses each chunk with ``zstandard.compress(data)`` — level 3,
    with no setting. This proxy adds one: the level of the writer working in
    the current thread (each SessionWriter sets it before it writes), with one
    cached compressor per thread and level. Everything else is the real module.
    This rests on an mcap internal, so pyproject.toml pins ``mcap>=1.6,<1.7`` and
    tests/capture/test_mcap_zstd_seam.py fails loudly if an mcap release changes it.
    """

    def __init__(self, module) -> None:
        import threading

        self._module = module
        self._tl = threading.local()

    def set_level(self, level: int) -> None:
        self._tl.level = level

    def compress(self, data: bytes) -> bytes:
        level = getattr(self._tl, "level", 3)
        cache = self._tl.__dict__.setdefault("compressors", {})
        c = cache.get(level)
        if c is None:
            c = cache[level] = self._module.ZstdCompressor(level=level)
        return c.compress(data)

    def __getattr__(self, name: str):
        return getattr(self._module, name)


def _zstd_proxy() -> _LevelledZstd:
    import mcap.writer as mw

    current: object = mw.zstandard
    if isinstance(current, _LevelledZstd):
        return current
    proxy = _LevelledZstd(current)
    vars(mw)["zstandard"] = proxy  # mcap.writer's attribute is typed as the module this proxy stands in for
    return proxy


def set_zstd_level(level: int) -> None:
    """The zstd level of every chunk that ``mcap.writer`` compresses in the current thread from now on."""
    _zstd_proxy().set_level(level)


def compression_type(spec: str):
    """mcap's ``CompressionType`` for ``spec`` (:func:`parse_compression`); a zstd level is set for this thread."""
    from mcap.writer import CompressionType

    codec, level = parse_compression(spec)
    if level is not None:
        set_zstd_level(level)
    return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[codec]
