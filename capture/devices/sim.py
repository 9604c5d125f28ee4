"""``sim`` device and MOCAP link: the virtual lab's Kinect and sync box as capture devices.

This is the one adapter through which capture reaches labsim (ARCHITECTURE.md:
capture may import labsim only in the adapters that make the virtual Kinect and
MOCAP look like devices). A simulated trial thereby goes through the same
recorder and session writer as a real one.

The device has a *virtual clock*: every frame carries the host time at which it
"arrived" (labsim's model of USB latency), so a recording depends only on the
seed. It reports nominal Kinect v1 intrinsics, as a real device would — never the
virtual lab's true ones (those are only in ``truth/``).

Background clip: the world renders the empty room while the recorder is in its
background phase — for at least the world's ``background_seconds``, and for as
long as the recorder has not called :meth:`SimDevice.begin_trial` — so no frame
with the subject is ever filed as background. The subject appears at the
world's motion time 0.

Spec: ``sim:key=value,...`` with keys ``subject`` (S1…S5 or a YAML path),
``motion`` (M1…M22 or ``amc|SKEL.asf|MOTION.amc``), ``trial``, ``seed``,
``seconds``, ``background`` (seconds), ``chair`` (0/1), ``clutter`` (0/1).
``kinlab sim trial`` builds the device directly.
"""

from __future__ import annotations

from typing import Any

from capture.devices import register_device
from capture.devices.base import DeviceError, DeviceFrame, DeviceInfo, DeviceStopped
from capture.errors import CaptureError
from capture.mocaplink import register_mocap_link
from capture.records import SyncEvent

# Nominal Kinect v1 colour intrinsics (what drivers report / what people use
# before calibrating): f = 525 px, principal point at the image centre.
NOMINAL_K = ((525.0, 0.0, 319.5), (0.0, 525.0, 239.5), (0.0, 0.0, 1.0))
NOMINAL_D = (0.0, 0.0, 0.0, 0.0, 0.0)

_KEYS = {
    "subject": str,
    "motion": str,
    "trial": int,
    "seed": int,
    "seconds": float,
    "background": float,
    "chair": int,
    "clutter": int,
}


def parse_spec(rest: str) -> dict[str, Any]:
    """'subject=S1,motion=M02' -> {'subject': 'S1', 'motion': 'M02'}; CaptureError naming a bad key."""
    out: dict[str, Any] = {}
    for part in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, val = part.partition("=")
        if not eq or key not in _KEYS:
            raise DeviceError(f"sim device: bad option '{part}'; use key=value with keys {', '.join(sorted(_KEYS))}")
        try:
            out[key] = _KEYS[key](val)
        except ValueError:
            raise DeviceError(f"sim device: option {key}='{val}' is not a {_KEYS[key].__name__}") from None
    if "motion" in out and out["motion"].lower().startswith("amc|"):
        out["motion"] = out["motion"].replace("|", ":")
    return out


def make_trial_world(**kw: Any):
    """A labsim TrialWorld; labsim's errors become CaptureError with the same message."""
    from labsim.errors import LabsimError
    from labsim.world import TrialWorld

    args = dict(kw)
    if "background" in args:
        args["background_seconds"] = args.pop("background")
    for k in ("chair", "clutter"):
        if k in args:
            args[k] = bool(args[k])
    try:
        return TrialWorld(**args)
    except LabsimError as exc:
        raise CaptureError(f"virtual lab: {exc}") from None


class SimDevice:
    """The virtual Kinect of a labsim world (``TrialWorld`` or ``CalibrationWorld``)."""

    virtual_clock = True

    def __init__(self, world: Any, *, label: str = "sim") -> None:
        self.world = world
        self.label = label
        self._frames = None
        self._in_trial = False
        self._has_background = getattr(world, "n_background", 0) > 0
        self.last_host_ns: int | None = None
        self.delivered = 0
        self.total = int(world.n_frames)
        #: the virtual lab's recording host (session metadata ``host``; the Kinect's latency depends on it)
        self.host_id = str(getattr(world, "host", "") or "")

    def open(self) -> DeviceInfo:
        w = self.world
        notes = (("depth_registration", "depth-to-colour (virtual lab)"), ("frame_sync", "on"), ("virtual_lab", "yes"))
        return DeviceInfo(
            uri=self.label,
            vendor="kinlab virtual lab",
            name="Kinect v1 (simulated)",
            serial=str(getattr(w, "device_serial", "") or f"SIM-{getattr(w, 'seed', 0)}"),
            width=640,
            height=480,
            fps=float(getattr(w, "fps", 30.0)),
            K=NOMINAL_K,
            D=NOMINAL_D,
            notes=notes,
        )

    def start(self) -> None:
        self._frames = iter(self.world.kinect_frames())

    def read(self, timeout_s: float) -> list[DeviceFrame]:
        if self._frames is None:
            raise CaptureError("sim device: start() it before reading")
        try:
            kf = next(self._frames)
        except StopIteration:
            raise DeviceStopped(f"virtual lab: all {self.delivered} frames delivered", expected=True) from None
        if self._has_background and not self._in_trial and kf.phase == "trial":
            kf = self._empty_room(kf)
        self.last_host_ns = int(kf.host_time_ns)
        self.delivered += 1
        # depth and colour are exposed together (frame sync on); colour arrives just after depth
        return [
            DeviceFrame("depth", kf.frame_index, kf.device_timestamp_us, kf.depth, kf.host_time_ns),
            DeviceFrame("color", kf.frame_index, kf.device_timestamp_us, kf.rgb, kf.host_time_ns + 1_000),
        ]

    def _empty_room(self, kf):
        """The recorder is still in its background phase: render this frame without the subject."""
        rig = self.world.rig
        n = kf.frame_index - 1
        return rig.frame(n, None, "background")

    def begin_trial(self) -> str | None:
        self._in_trial = True
        return "virtual lab: the subject steps in"

    def stop(self) -> None:
        pass

    def close(self) -> None:
        self._frames = None


class SimMocapLink:
    """The virtual MOCAP system's sync box, driven by the same virtual host clock as the device."""

    virtual_clock = True

    def __init__(self, world: Any, device: SimDevice) -> None:
        self.world = world
        self.device = device
        self._polled_to: int | None = None

    def open(self) -> dict[str, str]:
        return {"link": "sim", "mocap_rate_hz": repr(float(self.world.mocap_rate_hz))}

    def trigger(self) -> SyncEvent:
        t = self.device.last_host_ns
        if t is None:  # triggered at the start of the recording, before any frame arrived
            t = int(self.world.host_start_ns)
        t += 2_000_000  # the host sends START 2 ms after handling the frame / starting
        self.world.trigger(t)
        self._polled_to = t
        return SyncEvent("trigger", t, -1, -1, "START sent")

    def poll(self, until_host_ns: int | None = None) -> list[SyncEvent]:
        if self._polled_to is None or until_host_ns is None or until_host_ns <= self._polled_to:
            return []
        evs = self.world.mocap_link_events(self._polled_to, until_host_ns)
        self._polled_to = until_host_ns
        return [_sync(e) for e in evs]

    def stop(self) -> list[SyncEvent]:
        return []

    def close(self) -> None:
        pass


def _sync(e) -> SyncEvent:
    """A labsim LinkEvent as the serial sync box's parser would record it (docs/syncbox-protocol.md)."""
    if e.kind == "trigger":
        return SyncEvent("trigger", e.host_time_ns, -1, e.box_time_us, "ack")
    return SyncEvent("frame", e.host_time_ns, e.mocap_frame, e.box_time_us)


_LAST: dict[str, Any] = {}


def _device_factory(rest: str, **opts: Any) -> SimDevice:
    world = make_trial_world(**parse_spec(rest))
    dev = SimDevice(world, label=f"sim:{rest}")
    _LAST["device"] = dev
    return dev


def _link_factory(rest: str, **opts: Any) -> SimMocapLink:
    dev = _LAST.get("device")
    if dev is None:
        raise CaptureError("MOCAP link 'sim' needs the 'sim' device (use --device sim:... --mocap sim)")
    return SimMocapLink(dev.world, dev)


register_device("sim", _device_factory)
register_mocap_link("sim", _link_factory)
