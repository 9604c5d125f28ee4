"""A small kinlab sync-box emulator on a pseudo-terminal (the far end of a real serial port).

It speaks docs/syncbox-protocol.md: answers HELLO, acks START with ``T``, then
prints ``F <frame> <box_us>`` at ``rate_hz`` until STOP (acked with ``X``).
``vanish()`` closes the pty master, as when the USB cable is pulled.
"""

from __future__ import annotations

import os
import threading
import time


class SyncBoxPeer:
    def __init__(self, rate_hz: float = 200.0, first_frame: int = 1, hello: str = "HELLO kinlab-syncbox 1") -> None:
        self.master, self._slave = os.openpty()
        self.port = os.ttyname(self._slave)
        self.rate_hz = rate_hz
        self.first_frame = first_frame
        self.hello = hello
        self.received: list[str] = []
        self.sent_frames = 0
        self.vanish_after_frames: int | None = None  #: pull the cable after sending this many frames
        self._t0 = time.monotonic()
        self._running = False
        self._alive = True
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _box_us(self) -> int:
        return int((time.monotonic() - self._t0) * 1e6)

    def _send(self, line: str) -> None:
        with self._lock:
            if self._alive:
                try:
                    os.write(self.master, (line + "\n").encode())
                except OSError:
                    pass

    def _run(self) -> None:
        import select

        buf = b""
        next_t = 0.0
        frame = self.first_frame
        while self._alive:
            timeout = max(0.0, next_t - time.monotonic()) if self._running else 0.05
            try:
                r, _, _ = select.select([self.master], [], [], timeout)
            except (OSError, ValueError):
                return
            if r:
                try:
                    data = os.read(self.master, 1024)
                except OSError:
                    return
                buf += data
                while b"\n" in buf:
                    raw, buf = buf.split(b"\n", 1)
                    cmd = raw.decode().strip()
                    self.received.append(cmd)
                    if cmd == "HELLO":
                        self._send(self.hello)
                    elif cmd == "START" and not self._running:
                        self._send(f"T {self._box_us()}")
                        self._running = True
                        next_t = time.monotonic() + 0.003  # the MOCAP clock starts a little later
                    elif cmd == "STOP" and self._running:
                        self._running = False
                        self._send(f"X {self._box_us()}")
                    elif cmd and cmd not in ("START", "STOP"):
                        self._send(f"E unknown command {cmd}")
            if self._running and time.monotonic() >= next_t:
                self._send(f"F {frame} {self._box_us()}")
                frame += 1
                self.sent_frames += 1
                next_t += 1.0 / self.rate_hz
                if self.vanish_after_frames is not None and self.sent_frames >= self.vanish_after_frames:
                    self.vanish()
                    return

    def vanish(self) -> None:
        """Close the master end: the host's reads fail with EIO, as with a pulled cable."""
        with self._lock:
            self._alive = False
            os.close(self.master)

    def close(self) -> None:
        if self._alive:
            self.vanish()
        self._thread.join(1)
        try:
            os.close(self._slave)
        except OSError:
            pass
