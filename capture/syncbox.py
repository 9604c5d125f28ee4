"""The serial sync box link (``--mocap serial:PORT``), through pyserial.

Protocol (docs/syncbox-protocol.md): 115200 8N1, ASCII lines ending in ``\\n``.
host → box ``HELLO`` (who are you), ``START`` (also DTR raised), ``STOP``;
box → host ``HELLO kinlab-syncbox 1``, ``T <box_us>`` (trigger ack),
``F <frame> <box_us>`` (one per MOCAP frame), ``X <box_us>`` (stopped),
``E <text>`` (box error). Every line is logged with the host time it was read.
If the port vanishes (cable pulled), one event ``lost`` is returned and the link
goes quiet; the recording continues.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from capture.mocaplink import MocapLinkError, register_mocap_link
from capture.records import SyncEvent

if TYPE_CHECKING:
    from serial import Serial

BAUD = 115200
PROTOCOL = "kinlab-syncbox"
PROTOCOL_VERSION = "1"


def parse_line(line: str, host_time_ns: int) -> SyncEvent | None:
    """One box line -> SyncEvent (None for HELLO); a malformed line becomes kind 'error'."""
    parts = line.split()
    if not parts:
        return None
    tag, args = parts[0], parts[1:]
    try:
        if tag == "F" and len(args) == 2:
            return SyncEvent("frame", host_time_ns, int(args[0]), int(args[1]))
        if tag == "T" and len(args) == 1:
            return SyncEvent("trigger", host_time_ns, -1, int(args[0]), "ack")
        if tag == "X" and len(args) == 1:
            return SyncEvent("stop", host_time_ns, -1, int(args[0]), "ack")
    except ValueError:
        pass
    if tag == "E":
        return SyncEvent("error", host_time_ns, -1, -1, line[1:].strip())
    if tag == "HELLO":
        return None
    return SyncEvent("error", host_time_ns, -1, -1, f"unparsed line from sync box: {line!r}")


class SerialSyncBox:
    """pyserial implementation of the MOCAP link; see module docstring.

    read_timeout_s: how long one poll() waits for data when none is waiting
    (the link thread calls poll() in a loop). hello_timeout_s: how long open()
    waits for the box to answer HELLO.
    """

    virtual_clock = False

    def __init__(self, port: str, *, read_timeout_s: float = 0.02, hello_timeout_s: float = 2.0, **_ignored) -> None:
        if not port:
            raise MocapLinkError("--mocap serial:PORT needs a port, e.g. serial:/dev/ttyUSB0")
        self.port = port
        self.read_timeout_s = read_timeout_s
        self.hello_timeout_s = hello_timeout_s
        self._ser: Serial | None = None
        self._buf = b""
        self.lost = False
        self.hello = ""
        self._pending: list[SyncEvent] = []

    def open(self) -> dict[str, str]:
        import serial

        try:
            self._ser = serial.Serial(
                self.port, BAUD, bytesize=8, parity="N", stopbits=1, timeout=self.read_timeout_s, write_timeout=1.0
            )
        except (serial.SerialException, OSError) as exc:
            raise MocapLinkError(
                f"MOCAP sync box: cannot open serial port {self.port} ({exc}); check the cable and the port"
                " name (ls /dev/ttyUSB* /dev/ttyACM*), or record without MOCAP: --mocap none"
            ) from None
        self._write(b"HELLO\n")
        deadline = time.monotonic() + self.hello_timeout_s
        while time.monotonic() < deadline and not self.hello:
            for line, t in self._read_lines():
                if line.startswith("HELLO"):
                    self.hello = line
                else:
                    ev = parse_line(line, t)
                    if ev is not None:
                        self._pending.append(ev)
            if self.lost:
                break
        if not self.hello:
            self.close()
            raise MocapLinkError(
                f"MOCAP sync box: no answer to HELLO on {self.port} within {self.hello_timeout_s:g} s;"
                " is the sync box on this port and powered? (or record without MOCAP: --mocap none)"
            )
        parts = self.hello.split()
        if len(parts) < 3 or parts[1] != PROTOCOL:
            self.close()
            raise MocapLinkError(f"device on {self.port} is not a kinlab sync box (it said {self.hello!r})")
        self._pending.clear()  # frames before START belong to nobody
        return {"port": self.port, "baud": str(BAUD), "box": self.hello}

    def _write(self, data: bytes) -> bool:
        if self._ser is None:
            return False
        try:
            self._ser.write(data)
            self._ser.flush()
            return True
        except Exception:  # SerialException, OSError, write timeout: port gone
            return False

    def _read_lines(self) -> list[tuple[str, int]]:
        """Lines that arrived, each with the host time of the read that completed it."""
        if self.lost or self._ser is None:
            return []
        try:
            n = self._ser.in_waiting
            data = self._ser.read(n if n else 1)
            if data and not n:
                data += self._ser.read(self._ser.in_waiting)
        except Exception:  # SerialException / OSError (EIO): the port vanished
            self.lost = True
            return []
        t = time.time_ns()
        self._buf += data
        out = []
        while b"\n" in self._buf:
            raw, self._buf = self._buf.split(b"\n", 1)
            line = raw.decode("ascii", errors="replace").strip()
            if line:
                out.append((line, t))
        return out

    def trigger(self) -> SyncEvent:
        t = time.time_ns()
        ok = self._write(b"START\n")
        if self._ser is not None:
            try:
                self._ser.dtr = True
            except Exception:  # a pseudo-terminal has no modem lines
                pass
        if not ok:
            self.lost = True
            return SyncEvent("lost", t, -1, -1, f"serial port {self.port}: START could not be sent")
        return SyncEvent("trigger", t, -1, -1, "START sent")

    def poll(self, until_host_ns: int | None = None) -> list[SyncEvent]:
        if self.lost:
            if self._ser is not None:
                self._close_port()
                return [SyncEvent("lost", time.time_ns(), -1, -1, f"serial port {self.port} vanished")]
            time.sleep(self.read_timeout_s)
            return []
        out, self._pending = self._pending, []
        for line, t in self._read_lines():
            ev = parse_line(line, t)
            if ev is not None:
                out.append(ev)
        if self.lost:
            out.append(SyncEvent("lost", time.time_ns(), -1, -1, f"serial port {self.port} vanished"))
            self._close_port()
        return out

    def stop(self, timeout_s: float = 1.0) -> list[SyncEvent]:
        if self.lost or self._ser is None:
            return self.poll()
        out: list[SyncEvent] = []
        if not self._write(b"STOP\n"):
            self.lost = True
            return self.poll()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            evs = self.poll()
            out += evs
            if any(e.kind in ("stop", "lost") for e in evs):
                break
        try:
            self._ser.dtr = False
        except Exception:
            pass
        return out

    def _close_port(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            except Exception:
                pass
        self._ser = None

    def close(self) -> None:
        if self._ser is not None:
            self._close_port()


register_mocap_link("serial", lambda rest, **opts: SerialSyncBox(rest, **opts))
