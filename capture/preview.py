"""Live preview of a recording over the Foxglove WebSocket protocol (``kinlab record --preview``).

The recorder's grab thread hands every frame to :meth:`Preview.offer`, which only stores a
reference to it in a one-slot-per-stream mailbox (a dict assignment: it never waits, never
copies, never encodes). A preview thread of its own wakes ``rate_hz`` times a second, takes
the newest frame of each stream, downsamples it (``scale``), colour-maps depth (0.5–4.5 m,
invalid black), JPEG-encodes both and logs them to a Foxglove WebSocket server
(``foxglove-sdk``; the server is Rust threads with a bounded backlog per client, so a slow or
flapping client costs the recorder nothing). While the recorder's buffer is more than a
quarter full (the writer is behind) the preview sends no images, only the status. The
recorder's counters go out as JSON.

Channels: ``/preview/depth`` and ``/preview/color`` (``foxglove.CompressedImage``, jpeg),
``/preview/status`` (JSON: phase, elapsed, fps, dropped, late, buffer fill, MB written,
preview frames sent). The log time of an image is the wall-clock time the recorder
received the frame, so a client measures the preview latency as its receive time minus it.
Add-ons (``--track``): a room right of capture registers a factory under a name
(:func:`register_addon`; the station room registers ``"track"``, the tracker's live skeleton,
:mod:`station.livetrack`). The preview thread hands each new depth frame it takes to every
add-on's ``offer(image, t_ns, phase)`` (which must return at once) and never waits for one;
an add-on logs to its own channels on the same server. capture itself never imports them.
Open it in Foxglove: *Open connection* → Foxglove WebSocket → ``ws://HOST:PORT``
(docs/recording.md, layouts in docs/foxglove/).
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from capture.errors import CaptureError

if TYPE_CHECKING:
    from foxglove.websocket import WebSocketServer

DEFAULT_ADDRESS = "127.0.0.1:8765"
#: live add-ons: name -> factory(preview) -> add-on (offer(image, t_ns, phase), start(), stop(), summary() -> str)
ADDONS: dict[str, Callable] = {}


def register_addon(name: str, factory: Callable) -> None:
    """Make ``factory`` available as the preview add-on ``name`` (called by rooms right of capture)."""
    ADDONS[name] = factory


def addon_ref(name: str) -> str:
    """'module:qualname' of a registered add-on's factory (to hand it to a child process)."""
    f = ADDONS[name]
    return f"{f.__module__}:{f.__qualname__}"


def load_addon_ref(ref: str) -> Callable:
    """The factory named by :func:`addon_ref` (resolved like pickle resolves a function)."""
    import importlib

    mod, _, qual = ref.partition(":")
    obj: Any = importlib.import_module(mod)
    for part in qual.split("."):
        obj = getattr(obj, part)
    return obj


DEPTH_RANGE_MM = (500.0, 4500.0)


def parse_address(spec: str) -> tuple[str, int]:
    """'HOST:PORT', ':PORT', 'PORT' or '' (the default) -> (host, port)."""
    s = (spec or DEFAULT_ADDRESS).strip()
    host, sep, port = s.rpartition(":")
    if not sep:
        host, port = "", s
    host = host or DEFAULT_ADDRESS.split(":")[0]
    try:
        p = int(port)
        if not 0 <= p < 65536:
            raise ValueError
    except ValueError:
        raise CaptureError(f"--preview {spec!r}: give HOST:PORT (e.g. {DEFAULT_ADDRESS}) or a port number") from None
    return host, p


def colourise_depth(depth: np.ndarray) -> np.ndarray:
    """(H, W) uint16 mm -> (H, W, 3) uint8 BGR (turbo colour map, near = red; no reading = black)."""
    import cv2

    lo, hi = DEPTH_RANGE_MM
    d = depth.astype(np.float32)
    u8 = np.clip((d - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(255 - u8, cv2.COLORMAP_TURBO)
    out[depth == 0] = 0
    return out


class Preview:
    """Foxglove WebSocket preview of a running recorder (see module docstring)."""

    def __init__(
        self,
        address: str = DEFAULT_ADDRESS,
        rate_hz: float = 5.0,
        scale: float = 0.5,
        jpeg_quality: int = 70,
        sample: Callable[[], dict] | None = None,
    ) -> None:
        if not rate_hz > 0:
            raise CaptureError(f"--preview-rate {rate_hz}: must be > 0")
        self.host, self.port = parse_address(address)
        self.rate_hz = rate_hz
        self.scale = scale
        self.quality = int(jpeg_quality)
        self.sample = sample
        self._mail: dict[str, tuple[np.ndarray, int]] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._server: WebSocketServer | None = None
        self.sent = 0  # image messages logged
        self.yielded = 0  # ticks without images because the recorder's buffer was filling
        self.busy_fill = 0.25  # above this buffer fill the preview sends no images (the writer comes first)
        self.latency_ms: list[float] = []  # tap -> logged, per image (the server's send is on top)
        self.addons: list = []  # see module docstring; offered each new depth frame the preview takes
        self.camera: Callable[[], object] | None = None  # -> the device's DeviceInfo once it is open (or None)

    # called by the recorder's grab thread: must never block
    def offer(self, stream: str, image: np.ndarray) -> None:
        self._mail[stream] = (image, time.time_ns())

    def start(self) -> Preview:
        import foxglove
        from foxglove.channels import CompressedImageChannel

        try:
            self._server = foxglove.start_server(
                name="kinlab record", host=self.host, port=self.port, message_backlog_size=8
            )
        except RuntimeError as exc:
            raise CaptureError(
                f"preview: cannot listen on {self.host}:{self.port} ({exc}); is another recording"
                " or program using that port? Choose another with --preview HOST:PORT"
            ) from None
        self.port = self._server.port
        self._ch = {
            "depth": CompressedImageChannel("/preview/depth"),
            "color": CompressedImageChannel("/preview/color"),
        }
        self._status = foxglove.Channel("/preview/status", message_encoding="json")
        for a in self.addons:
            a.start()
        self._thread = threading.Thread(target=self._run, name="kinlab-preview", daemon=True)
        self._thread.start()
        return self

    def _encode(self, stream: str, img: np.ndarray) -> bytes:
        import cv2

        if self.scale != 1.0:
            img = cv2.resize(img, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_NEAREST)
        bgr = colourise_depth(img) if stream == "depth" else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        return buf.tobytes() if ok else b""

    def _run(self) -> None:
        from foxglove.messages import CompressedImage, Timestamp

        period = 1.0 / self.rate_hz
        last: dict[str, int] = {}
        nxt = time.monotonic()
        while not self._stop.is_set():
            nxt += period
            s = None
            if self.sample is not None:
                try:
                    s = self.sample()
                except Exception:
                    s = None
            busy = s is not None and s.get("fill", 0.0) > self.busy_fill
            self.yielded += busy
            item = None if busy else self._mail.get("depth")
            if item is not None and last.get("addons") != item[1]:
                last["addons"] = item[1]
                for a in self.addons:
                    try:
                        a.offer(item[0], item[1], s.get("phase", "") if s else "")
                    except Exception:
                        pass
            for stream, ch in () if busy else self._ch.items():
                item = self._mail.get(stream)
                if item is None or last.get(stream) == item[1]:
                    continue
                img, t_ns = item
                last[stream] = t_ns
                try:
                    data = self._encode(stream, img)
                    ch.log(
                        CompressedImage(
                            timestamp=Timestamp(t_ns // 10**9, t_ns % 10**9),
                            frame_id="kinect_color_optical_frame",
                            data=data,
                            format="jpeg",
                        ),
                        log_time=t_ns,
                    )
                except Exception:  # the preview must never take the recording down
                    continue
                self.sent += 1
                self.latency_ms.append((time.time_ns() - t_ns) / 1e6)
            if s is not None:
                try:
                    self._status.log(
                        json.dumps(
                            {
                                **{k: v for k, v in s.items() if k != "delivered"},
                                "frames": s.get("delivered", {}),
                                "preview_sent": self.sent,
                                "preview_yielded": self.yielded,
                            }
                        )
                    )
                except Exception:
                    pass
            self._stop.wait(max(0.0, nxt - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2)
        for a in self.addons:
            try:
                a.stop()
            except Exception:
                pass
        if self._server is not None:
            self._server.stop()
            self._server = None

    def stats(self) -> dict[str, float]:
        lat = np.asarray(self.latency_ms[-1000:]) if self.latency_ms else np.zeros(0)
        return {
            "sent": self.sent,
            "yielded": self.yielded,
            "latency_ms_median": float(np.median(lat)) if lat.size else float("nan"),
            "latency_ms_p95": float(np.percentile(lat, 95)) if lat.size else float("nan"),
        }
