"""The tolerant scan (kinlab info / repair) reads attachments and checks their CRC.

mcap's ``Attachment.read`` skips the record's CRC field; capture.mcapscan reads it from the record itself
(it once asked the parsed record for a ``crc`` attribute it does not have, so every attachment was
reported as damage and dropped by ``kinlab repair``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from capture import topics
from capture.mcapscan import Scan
from capture.repair import repair
from capture.sessionreader import SessionReader
from capture.sessionwriter import SessionWriter

DATA = b"Frame#\tTime\n" * 200


def _write(path: Path) -> None:
    with SessionWriter(path, fsync=False) as w:
        d = np.full((48, 64), 1500, np.uint16)
        w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=1_000, log_time_ns=1_000, sequence=0)
        w.add_attachment("mocap.trc", DATA, "text/plain", log_time_ns=1_000)


def _attachments(path: Path) -> tuple[list, list]:
    from mcap.records import Attachment

    s = Scan(path)
    return [r for _, r in s.records() if isinstance(r, Attachment)], s.damages


def test_scan_keeps_an_intact_attachment_and_repair_copies_it(tmp_path: Path) -> None:
    p = tmp_path / "capture.mcap"
    _write(p)
    atts, damages = _attachments(p)
    assert [(a.name, a.data) for a in atts] == [("mocap.trc", DATA)]
    assert damages == []
    out = tmp_path / "repaired.mcap"
    repair(p, out)
    with SessionReader(out) as r:
        assert r.attachments() == [("mocap.trc", "text/plain", DATA)]


def test_scan_reports_an_attachment_whose_crc_fails(tmp_path: Path) -> None:
    p = tmp_path / "capture.mcap"
    _write(p)
    b = bytearray(p.read_bytes())
    i = b.index(DATA) + 100
    b[i] ^= 0x01
    p.write_bytes(bytes(b))
    atts, damages = _attachments(p)
    assert atts == []
    assert [(d.what, d.reason) for d in damages] == [("attachment", "attachment CRC mismatch")]
