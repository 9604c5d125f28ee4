"""Write a fakenect dump (libfreenect's playback format) from depth in millimetres and RGB colour.

Format (libfreenect 0.5.3 fakenect/record.c, read by fakenect/fakenect.c): a folder with ``INDEX.txt``,
one file name per line in playback order; ``d-<host time s>-<timestamp>.pgm`` is a depth frame
(``P5 640 480 65535\\n`` and 640×480 little-endian uint16 *raw 11-bit disparity*, 2047 = no reading),
``r-<host time s>-<timestamp>.ppm`` a colour frame (``P6 640 480 255\\n`` and 640×480×3 RGB bytes).
fakenect sleeps by the host-time differences (the original timing) and hands ``timestamp`` to the
driver, which gives it to OpenNI2 as the frame's timestamp (written here in µs at the frame rate).

Depth in mm becomes raw disparity with the inverse of the OpenKinect approximation the patched
driver applies (scripts/freenect_fakenect_patch.py): ``mm = 123.6 tan(raw / 2842.5 + 1.1863)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NO_READING = 2047


def mm_to_raw(mm: np.ndarray) -> np.ndarray:
    """(H, W) uint16 mm -> (H, W) uint16 raw 11-bit disparity (0 mm -> 2047, no reading)."""
    m = np.asarray(mm, float)
    raw = np.rint(2842.5 * (np.arctan(np.maximum(m, 1.0) / 123.6) - 1.1863))
    raw = np.clip(raw, 0, NO_READING - 1)
    return np.where(m > 0, raw, NO_READING).astype(np.uint16)


def raw_to_mm(raw: np.ndarray) -> np.ndarray:
    """The driver's conversion, in numpy (the test's independent path): (H, W) raw -> (H, W) uint16 mm."""
    r = np.asarray(raw, float)
    mm = 123.6 * np.tan(r / 2842.5 + 1.1863)
    ok = (r < NO_READING) & (mm > 0) & (mm < 10000)
    return np.where(ok, np.floor(mm + 0.5), 0).astype(np.uint16)


def write_dump(
    folder: Path, depth_mm: np.ndarray, color: np.ndarray | None = None, fps: float = 30.0, repeat: int = 1
) -> int:
    """depth_mm (T, 480, 640) uint16 mm; color (T, 480, 640, 3) uint8 RGB or None; the T frames played
    ``repeat`` times in a row (the repeats are hard links: fakenect takes each frame's time from its name,
    so every frame needs a name of its own). Returns frames written (T x repeat)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lines = []
    first: dict[tuple[str, int], Path] = {}
    t0 = 1_000_000.0
    n = len(depth_mm)
    for j in range(n * repeat):
        i = j % n
        t, ts = t0 + j / fps, int(round(j * 1e6 / fps)) + 1
        for kind, name in (("d", f"d-{t:f}-{ts}.pgm"), ("r", f"r-{t + 0.002:f}-{ts}.ppm")):
            if kind == "r" and color is None:
                continue
            path = folder / name
            if (kind, i) in first:
                path.hardlink_to(first[kind, i])
            elif kind == "d":
                assert depth_mm[i].shape == (480, 640), depth_mm[i].shape
                path.write_bytes(b"P5 640 480 65535\n" + mm_to_raw(depth_mm[i]).astype("<u2").tobytes())
            else:
                assert color is not None
                path.write_bytes(b"P6 640 480 255\n" + np.ascontiguousarray(color[i], np.uint8).tobytes())
            first.setdefault((kind, i), path)
            lines.append(name)
    (folder / "INDEX.txt").write_text("\n".join(lines) + "\n")
    return n * repeat
