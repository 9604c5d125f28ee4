"""File signatures: size + mtime first, sha256 only when those changed (incremental scans).

A :class:`FileSig` is what the catalog and each stage's provenance record keep of a file.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

CHUNK = 1 << 20


@dataclass(frozen=True)
class FileSig:
    """size (bytes), mtime_ns (st_mtime_ns), sha256 (hex) of one file."""

    size: int
    mtime_ns: int
    sha256: str

    def to_dict(self) -> dict:
        return {"size": self.size, "mtime_ns": self.mtime_ns, "sha256": self.sha256}

    @classmethod
    def from_dict(cls, d: dict) -> FileSig:
        return cls(int(d["size"]), int(d["mtime_ns"]), str(d["sha256"]))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            b = fh.read(CHUNK)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def stat_sig(path: Path) -> tuple[int, int] | None:
    """(size, mtime_ns) of ``path``, or None if it is not a file."""
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    if not os.path.isfile(path):
        return None
    return int(st.st_size), int(st.st_mtime_ns)


def signature(
    path: Path, known: FileSig | None = None, cache: Callable[[str], FileSig | None] | None = None
) -> FileSig | None:
    """The signature of ``path`` (None if missing). ``known`` (or ``cache(str(path))``): a signature
    from before; when its size and mtime still match, its sha256 is reused without reading the file."""
    sm = stat_sig(path)
    if sm is None:
        return None
    if known is None and cache is not None:
        known = cache(str(path))
    if known is not None and (known.size, known.mtime_ns) == sm:
        return known
    return FileSig(sm[0], sm[1], sha256_file(path))
