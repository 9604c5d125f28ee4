"""Where the colour frames come from: a capture session (MCAP, through capture.sessionreader), a folder of images, or image files."""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.errors import InputError
from capture.sessionfiles import CAPTURE

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class FrameSource:
    """A re-iterable source of colour frames.

    kind : 'session' | 'images'; path : the session file or first input; count : number of frames
    (None if unknown); open : callable returning an iterator of (label, (H, W, 3) uint8 RGB).
    session_dir : folder of the session (for files beside it), or None.
    """

    kind: str
    path: Path
    count: int | None
    open: Callable[[], Generator[tuple[str, np.ndarray], None, None]]
    session_dir: Path | None = None


def _read_image(p: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"{p}: cannot read the image (not an image file, or corrupt)")
    return img[:, :, ::-1].copy()


def _session_source(p: Path) -> FrameSource:
    from capture import topics
    from capture.errors import CaptureError
    from capture.sessionreader import SessionReader

    try:
        with SessionReader(p) as r:
            info = r.topics.get(topics.COLOR)
    except CaptureError as exc:
        raise InputError(f"{p}: cannot read the session ({exc})") from None
    if info is None:
        raise InputError(
            f"{p}: the session has no colour frames on {topics.COLOR}; record the calibration run with colour on"
        )
    count = getattr(info, "count", None)

    def gen():
        with SessionReader(p) as rr:
            for f in rr.iter_frames(topics.COLOR):
                img = f.image
                if f.encoding == "bgr8":
                    img = img[:, :, ::-1]
                yield f"frame {f.sequence}", img

    d = p if p.is_dir() else p.parent
    return FrameSource("session", p, count, gen, d)


def open_frames(inputs: list[Path]) -> FrameSource:
    """Resolve CLI inputs: one session folder / .mcap file, one folder of images, or image files."""
    if not inputs:
        raise InputError("no input given: pass a calibration session, a folder of images, or image files")
    paths = [Path(p) for p in inputs]
    for p in paths:
        if not p.exists():
            raise InputError(f"input {p} does not exist")
    if len(paths) == 1 and (paths[0].suffix == ".mcap" or (paths[0].is_dir() and (paths[0] / CAPTURE).is_file())):
        return _session_source(paths[0])
    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            files += sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES)
        elif p.suffix.lower() in IMAGE_SUFFIXES:
            files.append(p)
        else:
            raise InputError(
                f"input {p} is neither a session (.mcap / folder with capture.mcap), an image folder nor an image"
            )
    if not files:
        raise InputError(f"no images found in {', '.join(map(str, paths))} (looked for {', '.join(IMAGE_SUFFIXES)})")

    def gen():
        for f in files:
            yield f.name, _read_image(f)

    d = paths[0] if paths[0].is_dir() else None
    return FrameSource("images", paths[0], len(files), gen, d)
