"""A bounded in-memory buffer between the grab threads and the writer thread.

Capacity is in bytes of image data. Control items (sync events, ledger records,
session events) have size 0 and are always accepted, never dropped. When a frame
does not fit, the policy decides (stated in docs/capture.md):

``block``        the grab thread waits until the writer has made room; the
                 caller learns the frame was late (waited) and logs it.
``drop-oldest``  the oldest queued frames are removed to make room; the caller
                 gets them back to log them as dropped.

A single frame larger than the whole capacity is accepted into an empty buffer
so that the recorder cannot dead-lock on a too-small setting.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

POLICIES = ("block", "drop-oldest")


@dataclass
class Item:
    kind: str  # 'frame' or a control kind
    payload: Any
    nbytes: int = 0


class FrameBuffer:
    def __init__(self, capacity_bytes: int, policy: str = "block") -> None:
        if policy not in POLICIES:
            raise ValueError(f"policy {policy!r}: use one of {POLICIES}")
        self.capacity = int(capacity_bytes)
        self.policy = policy
        self._q: deque[Item] = deque()
        self._bytes = 0
        self._cv = threading.Condition()
        self._closed = False
        self.peak_bytes = 0
        self.blocked_s = 0.0

    @property
    def fill_bytes(self) -> int:
        return self._bytes

    @property
    def fill(self) -> float:
        return self._bytes / self.capacity if self.capacity else 0.0

    def __len__(self) -> int:
        return len(self._q)

    def put_control(self, kind: str, payload: Any) -> None:
        with self._cv:
            self._q.append(Item(kind, payload, 0))
            self._cv.notify_all()

    def put_frame(self, payload: Any, nbytes: int, stop: threading.Event | None = None) -> tuple[bool, list[Item]]:
        """Queue a frame. Returns (waited, dropped_items).

        With ``block`` the call waits (until room, the buffer is closed, or ``stop``
        is set — then the frame is still queued, so nothing is silently lost).
        """
        dropped: list[Item] = []
        waited = False
        with self._cv:
            if self.policy == "block":
                t0 = None
                while self._bytes and self._bytes + nbytes > self.capacity and not self._closed:
                    if stop is not None and stop.is_set():
                        break
                    if t0 is None:
                        t0 = time.monotonic()
                    waited = True
                    self._cv.wait(0.05)
                if t0 is not None:
                    self.blocked_s += time.monotonic() - t0
            else:
                while self._bytes and self._bytes + nbytes > self.capacity:
                    for i, it in enumerate(self._q):
                        if it.kind == "frame":
                            del self._q[i]
                            self._bytes -= it.nbytes
                            dropped.append(it)
                            break
                    else:
                        break
            self._q.append(Item("frame", payload, nbytes))
            self._bytes += nbytes
            self.peak_bytes = max(self.peak_bytes, self._bytes)
            self._cv.notify_all()
        return waited, dropped

    def get(self, timeout: float) -> Item | None:
        """Oldest item, or None after ``timeout`` s with nothing queued."""
        with self._cv:
            if not self._q:
                self._cv.wait(timeout)
                if not self._q:
                    return None
            it = self._q.popleft()
            self._bytes -= it.nbytes
            self._cv.notify_all()
            return it

    def drain(self) -> list[Item]:
        """Remove and return everything queued."""
        with self._cv:
            items = list(self._q)
            self._q.clear()
            self._bytes = 0
            self._cv.notify_all()
            return items

    def close(self) -> None:
        """Wake every waiter; later puts no longer block."""
        with self._cv:
            self._closed = True
            self._cv.notify_all()
