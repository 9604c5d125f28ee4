"""Image messages of a session: ``sensor_msgs/msg/Image`` fields from an array, and back.

The encodings kinlab writes and reads (depth ``16UC1`` in millimetres, colour ``rgb8``, …) and the
conversion between an ndarray and the message's fields, used by :class:`capture.sessionwriter.SessionWriter`
and :class:`capture.sessionreader.SessionReader`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from capture.errors import CaptureError

# encoding -> (numpy dtype, channels)
ENCODINGS: dict[str, tuple[str, int]] = {
    "16UC1": ("<u2", 1),
    "mono16": ("<u2", 1),
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "8UC3": ("u1", 3),
    "32FC1": ("<f4", 1),
}


def image_fields(image: np.ndarray, encoding: str) -> dict:
    """``sensor_msgs/msg/Image`` fields (without header) for an image array.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array matching ``encoding``
    encoding : one of :data:`ENCODINGS` (e.g. ``16UC1`` depth in mm, ``rgb8``)
    """
    if encoding not in ENCODINGS:
        raise CaptureError(f"unsupported image encoding {encoding!r}; use one of {sorted(ENCODINGS)}")
    dtype, ch = ENCODINGS[encoding]
    img = np.asarray(image)
    want_ndim = 2 if ch == 1 else 3
    if img.ndim != want_ndim or (ch > 1 and img.shape[2] != ch):
        raise CaptureError(f"image of shape {img.shape} does not fit encoding {encoding}")
    if img.dtype != np.dtype(dtype):
        if img.dtype.kind != np.dtype(dtype).kind or img.dtype.itemsize != np.dtype(dtype).itemsize:
            raise CaptureError(f"image dtype {img.dtype} does not fit encoding {encoding} ({dtype})")
        img = img.astype(dtype)
    img = np.ascontiguousarray(img)
    h, w = img.shape[:2]
    return {
        "height": h,
        "width": w,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": w * ch * np.dtype(dtype).itemsize,
        "data": img.reshape(-1).view(np.uint8),
    }


def image_array(msg: Any) -> np.ndarray:
    """Image array of a decoded ``sensor_msgs/msg/Image`` (a copy, writable)."""
    enc = msg.encoding
    if enc not in ENCODINGS:
        raise CaptureError(f"unsupported image encoding {enc!r} in message")
    dtype, ch = ENCODINGS[enc]
    dt = np.dtype(dtype)
    if msg.is_bigendian:
        dt = dt.newbyteorder(">")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * ch * dt.itemsize
    buf = np.asarray(msg.data, dtype=np.uint8)
    if buf.size < h * step:
        raise CaptureError(f"image message holds {buf.size} bytes, expected {h * step} ({w}x{h} {enc})")
    rows = buf[: h * step].reshape(h, step)[:, :row]
    arr = np.ascontiguousarray(rows).view(dt).reshape((h, w) if ch == 1 else (h, w, ch))
    return arr.astype(dt.newbyteorder("="), copy=True)
