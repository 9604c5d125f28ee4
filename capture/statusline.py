"""The live status line of ``kinlab record`` (stderr).

A daemon thread samples the recorder's counters (plain ints, no locks) twice a
second and rewrites one terminal line; when stderr is not a terminal it prints
a plain line every ``log_every_s`` seconds instead. It never touches the grab or
writer threads, so it cannot slow the recording.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable
from typing import TextIO


class StatusLine:
    def __init__(
        self, sample: Callable[[], dict], stream: TextIO | None = None, period_s: float = 0.5, log_every_s: float = 10.0
    ) -> None:
        self.sample = sample
        self.stream = stream or sys.stderr
        # KINLAB_STATUS_TTY=1: our stderr is a pipe to a parent that relays it to a terminal (capture/onichild.py)
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) or os.environ.get("KINLAB_STATUS_TTY") == "1"
        self.period_s = period_s if self.tty else log_every_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="kinlab-status", daemon=True)
        self._last: dict | None = None
        self._last_t = 0.0

    def start(self) -> None:
        self._last, self._last_t = self.sample(), time.monotonic()
        self._thread.start()

    def format(self, s: dict, prev: dict | None, dt: float) -> str:
        rates = []
        for name in ("depth", "color"):
            n = s["delivered"].get(name, 0)
            p = prev["delivered"].get(name, 0) if prev else 0
            rates.append(f"{name} {((n - p) / dt) if dt > 0 else 0.0:5.1f} fps")
        return (
            f"{s['phase']:<10} {s['elapsed_s']:7.1f} s | {' '.join(rates)} | buffer {100 * s['fill']:3.0f}%"
            f" ({s['fill_mb']:.0f}/{s['capacity_mb']:.0f} MB) | dropped {s['dropped']} late {s['late']}"
            f" | {s['mb_written']:.1f} MB written"
        )

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.emit()

    def emit(self, final: bool = False) -> None:
        s, t = self.sample(), time.monotonic()
        line = self.format(s, self._last, t - self._last_t)
        self._last, self._last_t = s, t
        try:
            if self.tty:
                self.stream.write("\r\x1b[2K" + line + ("\n" if final else ""))
            else:
                self.stream.write(line + "\n")
            self.stream.flush()
        except (OSError, ValueError):
            pass

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2)
        if self.tty:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
