"""The virtual MOCAP system's sync box on a pseudo-terminal, in real time.

The in-process path (``capture.devices.sim``) hands the virtual lab's sync-box
reports straight to the recorder on the virtual clock. This module is the other
path the lab needs for a dry run of the recording station: a real serial device
(the slave end of a pseudo-terminal) that speaks the kinlab sync-box protocol
(docs/syncbox-protocol.md) with the MOCAP clock model of :mod:`labsim.mocapclock`
running on the wall clock, so ``kinlab record --mocap serial:/dev/pts/N`` goes
through pyserial exactly as with the physical box.

Model: on ``START`` (host → box) the box timestamps the trigger (``T <box_us>``);
the MOCAP clock starts ``start_latency_ns`` later and frame ``n`` is exposed at
``t_trig + start_latency + (n - first_frame) / rate / (1 + drift)`` (host wall
clock); the box prints ``F <n> <box_us>`` when the frame is due, ``box_us``
from the box's own drifting counter. ``STOP`` is acknowledged with ``X``; a later ``START``
begins a new take, numbered from ``first_frame`` again.

API: ``box = PtySyncBox(clock); box.port`` (path to open), ``box.trigger_ns``
(wall-clock host ns of the START it received, or None), ``box.frames_sent``,
``box.close()``; a context manager. ``kinlab sim syncbox`` serves one until Ctrl-C.
"""

from __future__ import annotations

import os
import select
import threading
import time

import numpy as np

from labsim.errors import LabsimError
from labsim.mocapclock import MocapClock

HELLO = "HELLO kinlab-syncbox 1 (virtual lab)"


class PtySyncBox:
    """A sync box on a pseudo-terminal driven by ``clock`` (see module docstring)."""

    def __init__(self, clock: MocapClock | None = None) -> None:
        self.clock = clock or MocapClock()
        try:
            self._master, self._slave = os.openpty()
        except OSError as exc:
            raise LabsimError(f"sync box: cannot open a pseudo-terminal ({exc})") from None
        self.port = os.ttyname(self._slave)
        import tty

        tty.setraw(self._slave)  # a serial line does not echo what the box sends back to it
        self.trigger_ns: int | None = None
        self.frames_sent = 0
        self.received: list[str] = []
        self._alive = True
        self._running = False
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._serve, name="kinlab-virtual-syncbox", daemon=True)
        self._thread.start()
        self._send(HELLO)  # the box announces itself at power-up

    def _box_us(self, t_ns: float) -> int:
        return int(self.clock.box_us(np.array([t_ns]))[0])

    def _send(self, line: str) -> None:
        with self._lock:
            if not self._alive:
                return
            try:
                os.write(self._master, (line + "\n").encode())
            except OSError:
                pass

    def _serve(self) -> None:
        buf = b""
        frame = self.clock.first_frame
        next_ns = 0.0
        t_trig = 0  # host time of the START that began the running take (= self.trigger_ns)
        while self._alive:
            timeout = 0.05
            if self._running:
                timeout = max(0.0, (next_ns - time.time_ns()) / 1e9)
            try:
                r, _, _ = select.select([self._master], [], [], timeout)
            except (OSError, ValueError):
                return
            if r:
                try:
                    data = os.read(self._master, 1024)
                except OSError:
                    return
                buf += data
                while b"\n" in buf:
                    raw, buf = buf.split(b"\n", 1)
                    cmd = raw.decode(errors="replace").strip()
                    self.received.append(cmd)
                    now = time.time_ns()
                    if cmd == "HELLO":
                        self._send(HELLO)
                    elif cmd == "START" and not self._running:
                        frame = self.clock.first_frame  # every MOCAP take numbers its frames from the first
                        self.trigger_ns = t_trig = now
                        self._send(f"T {self._box_us(now)}")
                        self._running = True
                        next_ns = float(self.clock.frame_host_ns(now, np.array([frame]))[0])
                    elif cmd == "STOP" and self._running:
                        self._running = False
                        self._send(f"X {self._box_us(now)}")
                    elif cmd not in ("", "START", "STOP"):
                        self._send(f"E unknown command {cmd}")
            # every frame that is due (several at once if this thread was held up)
            while self._running and time.time_ns() >= next_ns:
                self._send(f"F {frame} {self._box_us(next_ns)}")
                self.frames_sent += 1
                frame += 1
                next_ns = float(self.clock.frame_host_ns(t_trig, np.array([frame]))[0])

    def close(self) -> None:
        with self._lock:
            if not self._alive:
                return
            self._alive = False
            os.close(self._master)
        self._thread.join(1)
        try:
            os.close(self._slave)
        except OSError:
            pass

    def __enter__(self) -> PtySyncBox:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
