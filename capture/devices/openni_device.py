"""``openni`` device: the real OpenNI2 runtime through the ``openni`` PyPI binding.

Opens the first device (``openni``), a URI (``openni:freenect://0``) or a
recording (``openni:PATH.oni``, played back by the runtime's OniFile driver).
Configures depth 640×480 @ 30 (``DEPTH_1_MM``) and colour 640×480 @ 30
(``RGB888``), depth registered to colour (thesis §6.4.1: only the colour
camera's intrinsics are then needed) and depth/colour frame sync, where the
device supports them; what it does not support is stated in ``DeviceInfo.notes``.
Facts about this runtime: shared/OPENNI2.md.
"""

from __future__ import annotations

import os
import queue
import struct
import threading
from pathlib import Path
from typing import Any

import numpy as np

from capture.devices import register_device
from capture.devices.base import (
    DeviceBusyError,
    DeviceError,
    DeviceFrame,
    DeviceInfo,
    DeviceNotFoundError,
    DeviceStopped,
)

OPENNI2_LIB_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib")
WIDTH, HEIGHT, FPS = 640, 480, 30
FREENECT_HINT = (
    "For a Microsoft Kinect v1 install libfreenect's OpenNI2 driver"
    " (bash scripts/build_freenect_driver.sh); PrimeSense/Asus sensors work with Debian's PS1080 driver."
)

_initialized = False


def _openni2():
    """Import the binding and initialise the runtime once (Debian paths; see OPENNI2.md)."""
    global _initialized
    from openni import openni2

    if not _initialized:
        dirs = [os.environ["OPENNI2_REDIST64"]] if os.environ.get("OPENNI2_REDIST64") else []
        dirs += [d for d in OPENNI2_LIB_DIRS if Path(d, "libOpenNI2.so").exists()]
        try:
            openni2.initialize(dirs or None)
        except Exception as exc:  # binding raises plain Exception / OpenNIError
            raise DeviceError(
                f"the OpenNI2 runtime could not be loaded from {dirs or 'default paths'}: {exc}."
                " Install it: apt-get install libopenni2-0 libopenni2-dev (bash scripts/setup.sh does)"
            ) from None
        _initialized = True
    return openni2


class _Pump:
    """The one thread that ever waits inside the OpenNI2 runtime (see OpenNIDevice.start)."""

    def __init__(self) -> None:
        self._jobs: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="kinlab-openni-pump", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            try:
                job()
            except BaseException:  # a job reports its own errors; the pump must live on
                pass

    def submit(self, job) -> None:
        self._jobs.put(job)


_the_pump: _Pump | None = None
_pump_lock = threading.Lock()


def _pump() -> _Pump:
    global _the_pump
    with _pump_lock:
        if _the_pump is None:
            _the_pump = _Pump()
        return _the_pump


def oni_header_max_timestamp(path: Path) -> int | None:
    """Global max timestamp (µs) from an OpenNI 1.x ``NI10`` file header; None if not that format.

    Header layout: magic 'NI10', XnVersion (u8 major, u8 minor, u16 maintenance,
    u32 build), u64 global max timestamp, u32 max node id. A recording with no
    frame at all has max timestamp 0.
    """
    with open(path, "rb") as f:
        head = f.read(24)
    if len(head) < 24 or head[:4] != b"NI10":
        return None
    (max_ts,) = struct.unpack_from("<Q", head, 12)
    return max_ts


def _check_oni_file(path: Path) -> None:
    if not path.exists():
        raise DeviceNotFoundError(f"recording {path} does not exist: give the path of an .oni file")
    if not path.is_file():
        raise DeviceNotFoundError(f"recording {path} is not a file: give the path of an .oni file")
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
    except OSError as exc:
        raise DeviceError(f"recording {path} cannot be read ({exc.strerror}): check its permissions") from None
    if magic not in (b"NI10", b"ONI1", b"ONI2"):
        raise DeviceError(
            f"recording {path} is not an OpenNI recording (magic {magic!r}, expected b'NI10'):"
            " give an .oni file written by OpenNI"
        )
    if magic == b"NI10" and oni_header_max_timestamp(path) == 0:
        raise DeviceError(
            f"recording {path} holds no frames (its NI10 header's max timestamp is 0):"
            " nothing to record; use a recording with frames"
        )


PROBE_TIMEOUT_S = 600.0


def probe_recording(path: Path) -> None:
    """Read the whole recording once through the OpenNI2 runtime in a child process, before this process opens it.

    The native runtime can crash (SIGSEGV) on a damaged .oni; in a child that is a clear
    :class:`DeviceError` here instead of the end of ``kinlab``. Costs one extra fast read of the file;
    ``KINLAB_ONI_PROBE=0`` skips it.
    """
    import signal
    import subprocess
    import sys

    if os.environ.get("KINLAB_ONI_PROBE", "1") == "0":
        return
    env = dict(os.environ, KINLAB_ONI_PROBE="0")
    code = "import sys; from capture.devices.openni_device import _probe_main; sys.exit(_probe_main(sys.argv[1]))"
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    try:
        cp = subprocess.run(
            [sys.executable, "-c", code, str(path)],
            env=env,
            capture_output=True,
            text=True,
            errors="replace",
            timeout=PROBE_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        raise DeviceError(
            f"recording {path}: the OpenNI2 runtime did not finish reading it within "
            f"{PROBE_TIMEOUT_S:.0f} s (it hangs on this file): the file is damaged"
        ) from None
    if cp.returncode < 0:
        try:
            sig = signal.Signals(-cp.returncode).name
        except ValueError:
            sig = f"signal {-cp.returncode}"
        raise DeviceError(
            f"recording {path}: the OpenNI2 runtime crashed ({sig}) reading it — the file is damaged "
            "or truncated; nothing was recorded. Re-export or copy the recording again"
        )
    # exit 0: read to the end; any other code: this process opens it and reports the runtime's own error


def _probe_main(path: str) -> int:
    """Child side of :func:`probe_recording`: open, read every frame (playback as fast as possible), close."""
    import time

    from capture.devices.base import DeviceStopped

    dev = OpenNIDevice(path, playback="fast")
    try:
        dev.open()
        dev.start()
        last = time.monotonic()
        while time.monotonic() - last < 5.0:
            try:
                if dev.read(0.2):
                    last = time.monotonic()
            except DeviceStopped:
                break
        dev.stop()
    except DeviceError:
        return 3
    finally:
        dev.close()
    return 0


def _fmt(pixel_format) -> str:
    """'DEPTH_1_MM' / 'RGB888' ... from the binding's OniPixelFormat."""
    name = type(pixel_format)._values_.get(pixel_format.value, str(pixel_format.value))
    return name.replace("ONI_PIXEL_FORMAT_", "")


def _video_mode(stream, pixel_format_name: str):
    """Pick WIDTH×HEIGHT@FPS in ``pixel_format_name`` from the sensor's modes, or None."""
    info = stream.get_sensor_info()
    for m in info.videoModes if info else []:
        if (m.resolutionX, m.resolutionY, m.fps) == (WIDTH, HEIGHT, FPS) and _fmt(m.pixelFormat) == pixel_format_name:
            return m
    return None


class OpenNIDevice:
    """A live OpenNI2 device or an .oni playback; see module docstring.

    playback: 'fast' (as fast as the recorder reads) or 'real' (original speed);
    only for .oni files.
    """

    virtual_clock = False

    def __init__(self, target: str = "", *, playback: str = "real", fps: float | None = None, **_ignored) -> None:
        if playback not in ("fast", "real"):
            raise DeviceError(f"playback speed '{playback}' unknown: use 'fast' or 'real'")
        if fps is not None and fps != FPS:
            raise DeviceError(f"--fps {fps:g}: an OpenNI device runs at {FPS} fps here; leave --fps out")
        self.target = target
        self.playback_speed = playback
        self.is_file = target.lower().endswith(".oni") or (bool(target) and Path(target).is_file())
        self._dev: Any = None  # an openni2.Device once open (the openni package ships no types)
        self._streams: list = []
        self._names: list[str] = []
        self._n_frames: dict[str, int] = {}
        self._delivered: dict[str, int] = {"depth": 0, "color": 0}  # handed to the recorder
        self._read: dict[str, int] = {"depth": 0, "color": 0}  # read from the runtime
        # the highest frame index read / handed on: a playback at real speed skips frames the reader was late
        # for, so its last frame (index = the file's frame count) ends the file, not the count of frames read
        self._last_read: dict[str, int] = {"depth": 0, "color": 0}
        self._last_delivered: dict[str, int] = {"depth": 0, "color": 0}

    def _spec(self) -> str:
        return f"openni:{self.target}" if self.target else "openni"

    # -- open -------------------------------------------------------------------
    def open(self) -> DeviceInfo:
        openni2 = _openni2()
        from openni.utils import OpenNIError

        notes: list[tuple[str, str]] = []
        if self.is_file:
            path = Path(self.target)
            _check_oni_file(path)
            probe_recording(path)
            try:
                self._dev = openni2.Device.open_file(str(path).encode())
            except OpenNIError as exc:
                raise DeviceError(
                    f"recording {path} could not be opened by the OpenNI2 runtime ({_err(exc)}):"
                    " the file is damaged, truncated or holds no frames"
                ) from None
        else:
            # the runtime keeps playback files it has opened in its device list: skip them
            uris = [
                u
                for u in (b.decode(errors="replace") for b in openni2.Device.enumerate_uris())
                if not (u.lower().endswith(".oni") or Path(u).is_file())
            ]
            if self.target and self.target not in uris:
                raise DeviceNotFoundError(
                    f"device '{self._spec()}': unknown URI '{self.target}'; the runtime lists"
                    f" {', '.join(uris) if uris else 'no device'}. Give one of those, or plug the sensor in."
                    f" {FREENECT_HINT}"
                )
            if not uris:
                raise DeviceNotFoundError(
                    f"device '{self._spec()}': no OpenNI2 device found (the runtime lists none)."
                    f" Check that the sensor is plugged in and powered. {FREENECT_HINT}"
                )
            uri = self.target or uris[0]
            try:
                self._dev = openni2.Device(uri.encode())
            except OpenNIError as exc:
                raise DeviceBusyError(
                    f"device '{uri}' is connected but could not be opened ({_err(exc)}): another"
                    " program probably holds it (close it, or unplug and replug the sensor)"
                ) from None
        dev = self._dev
        if not (dev.has_sensor(openni2.SENSOR_DEPTH) and dev.has_sensor(openni2.SENSOR_COLOR)):
            have = [
                n for n, s in (("depth", openni2.SENSOR_DEPTH), ("color", openni2.SENSOR_COLOR)) if dev.has_sensor(s)
            ]
            self.close()
            raise DeviceError(
                f"device '{self._spec()}' has streams {have or 'none'}; kinlab needs both depth and colour"
            )
        ds = dev.create_depth_stream()
        cs = dev.create_color_stream()
        self._streams, self._names = [ds, cs], ["depth", "color"]
        if not self.is_file:
            for stream, fmt, name in ((ds, "DEPTH_1_MM", "depth"), (cs, "RGB888", "color")):
                mode = _video_mode(stream, fmt)
                if mode is None:
                    raise DeviceError(f"device '{self._spec()}' offers no {WIDTH}x{HEIGHT}@{FPS} {fmt} {name} mode")
                stream.set_video_mode(mode)
        for stream, name, fmt in ((ds, "depth", "DEPTH_1_MM"), (cs, "color", "RGB888")):
            m = stream.get_video_mode()
            if _fmt(m.pixelFormat) != fmt:
                raise DeviceError(
                    f"device '{self._spec()}': {name} stream is {_fmt(m.pixelFormat)}, kinlab needs {fmt}"
                )
            notes.append((f"{name}_mode", f"{m.resolutionX}x{m.resolutionY}@{m.fps} {_fmt(m.pixelFormat)}"))
        reg = openni2.IMAGE_REGISTRATION_DEPTH_TO_COLOR
        if dev.is_image_registration_mode_supported(reg):
            dev.set_image_registration_mode(reg)
            notes.append(("depth_registration", "depth_to_color"))
        else:
            notes.append(
                (
                    "depth_registration",
                    "unsupported by this device"
                    + (" (playback file: depth is stored as recorded)" if self.is_file else ""),
                )
            )
        try:
            dev.set_depth_color_sync_enabled(True)
            notes.append(("depth_color_sync", "on" if dev.get_depth_color_sync_enabled() else "off (refused)"))
        except OpenNIError as exc:
            notes.append(("depth_color_sync", f"unsupported ({_err(exc)})"))
        if self.is_file:
            pb = dev.playback
            pb.set_repeat_enabled(False)
            pb.set_speed(-1.0 if self.playback_speed == "fast" else 1.0)  # -1: each frame when read
            self._n_frames = {n: int(s.get_number_of_frames()) for n, s in zip(self._names, self._streams)}
            if sum(self._n_frames.values()) == 0:
                self.close()
                raise DeviceError(f"recording {self.target} holds no frames: nothing to record")
            notes.append(("playback", f"{self.playback_speed}; frames {self._n_frames}"))
        info = dev.get_device_info()
        serial = ""
        if not self.is_file:
            try:
                from openni import _openni2 as c_api

                raw = dev.get_property(c_api.ONI_DEVICE_PROPERTY_SERIAL_NUMBER, (c_api.ctypes.c_char * 100))
                serial = bytes(raw.value).decode(errors="replace")
            except Exception:  # not every driver reports it
                serial = ""
        K = None
        if not self.is_file:
            try:
                hfov, vfov = cs.get_horizontal_fov(), cs.get_vertical_fov()
                fx = WIDTH / (2 * np.tan(hfov / 2))
                fy = HEIGHT / (2 * np.tan(vfov / 2))
                K = ((fx, 0.0, WIDTH / 2), (0.0, fy, HEIGHT / 2), (0.0, 0.0, 1.0))
                notes.append(("K_source", "nominal, from the driver's field of view (calibrate for real values)"))
            except OpenNIError:
                K = None
        m = cs.get_video_mode()
        return DeviceInfo(
            uri=info.uri.decode(errors="replace"),
            vendor=info.vendor.decode(errors="replace"),
            name=info.name.decode(errors="replace"),
            serial=serial,
            width=m.resolutionX,
            height=m.resolutionY,
            fps=float(m.fps),
            K=K,
            D=None,
            notes=tuple(notes),
        )

    # -- streaming --------------------------------------------------------------
    # One persistent "pump" thread per process waits on the runtime and reads
    # frames into a bounded queue. This runtime (2.2.0.33) crashes in
    # oniWaitForAnyStream when a thread that waited once has exited and a new
    # thread waits (a per-thread event keyed by a reused thread id), so only the
    # pump, which never exits, ever waits inside the runtime. New-frame
    # callbacks are no alternative: with playback "as fast as possible" the
    # OniFile driver then skips frames.
    QUEUE_FRAMES = 64  # ~1 s of depth+colour at 30 Hz

    def start(self) -> None:
        import queue

        self._queue: queue.Queue = queue.Queue(maxsize=self.QUEUE_FRAMES)
        self._stopping = threading.Event()
        self._pump_done = threading.Event()
        self._error: str | None = None
        for s in self._streams:
            s.start()
        _pump().submit(self._pump_loop)

    def _pump_loop(self) -> None:
        """Runs on the pump thread: wait, read, copy, queue — until stop()."""
        import queue

        openni2 = _openni2()
        try:
            while not self._stopping.is_set():
                if self._finished_reading():
                    return
                try:
                    ready = openni2.wait_for_any_stream(self._streams, timeout=0.1)
                    if ready is None:
                        continue
                    name = self._names[self._streams.index(ready)]
                    frame = ready.read_frame()
                except Exception as exc:  # OpenNIError: the device is gone
                    self._error = _err(exc)
                    return
                try:
                    h, w, stride = frame.height, frame.width, frame.stride
                    buf = np.frombuffer(frame.get_buffer_as_uint8(), dtype=np.uint8)
                    if name == "depth":
                        img = buf.view("<u2").reshape(h, stride // 2)[:, :w].copy()
                    else:
                        img = buf.reshape(h, stride)[:, : w * 3].reshape(h, w, 3).copy()
                    out = DeviceFrame(name, int(frame.frameIndex), int(frame.timestamp), img)
                finally:
                    frame.close()
                self._read[name] += 1
                self._last_read[name] = max(self._last_read[name], out.frame_index)
                if self.is_file:  # a file can wait for the recorder: no frame of a recording is skipped
                    while not self._stopping.is_set():
                        try:
                            self._queue.put(out, timeout=0.1)
                            break
                        except queue.Full:
                            continue
                else:  # a live sensor cannot wait: the frame is lost, seen later as a device index gap
                    try:
                        self._queue.put_nowait(out)
                    except queue.Full:
                        pass
        finally:
            self._pump_done.set()

    def _finished_reading(self) -> bool:
        return bool(self._n_frames) and all(
            self._read[n] >= c or self._last_read[n] >= c for n, c in self._n_frames.items()
        )

    def read(self, timeout_s: float) -> list[DeviceFrame]:
        import queue

        if self._finished():
            raise DeviceStopped(f"recording {self.target}: end of file ({self._n_frames})", expected=True)
        if self._error is not None and self._queue.empty():
            raise DeviceStopped(f"device '{self._spec()}' stopped delivering: {self._error}")
        try:
            frames = [self._queue.get(timeout=timeout_s)]
        except queue.Empty:
            return []
        while True:
            try:
                frames.append(self._queue.get_nowait())
            except queue.Empty:
                break
        for f in frames:
            self._delivered[f.stream] += 1
            self._last_delivered[f.stream] = max(self._last_delivered[f.stream], f.frame_index)
        return frames

    def _finished(self) -> bool:
        return bool(self._n_frames) and all(
            self._delivered[n] >= c or self._last_delivered[n] >= c for n, c in self._n_frames.items()
        )

    def begin_trial(self) -> str | None:
        return "background clip done: the subject may now enter the scene" if not self.is_file else None

    def stop(self) -> None:
        import queue

        if hasattr(self, "_stopping"):
            self._stopping.set()
            self._pump_done.wait(5)
        for s in self._streams:
            try:
                s.stop()
            except Exception:
                pass
        q = getattr(self, "_queue", None)
        while q is not None:
            try:
                q.get_nowait()
            except queue.Empty:
                break

    def close(self) -> None:
        for s in self._streams:
            try:
                s.close()
            except Exception:
                pass
        self._streams = []
        if self._dev is not None:
            try:
                self._dev.close()
            except Exception:
                pass
            self._dev = None


def _err(exc: Exception) -> str:
    args: tuple[Any, ...] = getattr(exc, "args", ())
    if len(args) >= 2:
        msg = args[1].decode(errors="replace") if isinstance(args[1], bytes) else str(args[1])
        code = getattr(args[0], "name", str(args[0]))
        return f"{code}{': ' + msg if msg else ''}"
    return str(exc)


register_device("openni", lambda rest, **opts: OpenNIDevice(rest, **opts))
