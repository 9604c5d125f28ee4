"""Pre-trial checks (``kinlab check [PROTOCOL]``): is the room ready to record the next trial?

Each check returns a :class:`CheckResult` (pass / warn / fail, what was measured, what to do).
The *fast* checks (output folder, free disk, calibration, subject file) read only files and
run before every trial; the *device* checks open the sensor and the MOCAP link for about a
second each and run before the first trial (the station runs them in a child process, as
`kinlab check`, so that the OpenNI2 runtime is only ever used by one recording per process).

- sensor: the device opens and streams at its nominal rate (``fps`` of the protocol, ±10 %),
  measured over ``window_s`` (host time: a virtual-clock device's frame times, else arrival)
  as frames per second of the device's own timestamps — frames the device skips lower it; no
  frame in ``timeout_s`` fails;
- registration: the device's depth registration mode (its ``depth_registration`` note) is
  depth-to-colour when the protocol asks for it (thesis §6.4.1);
- mocap: when configured, the sync box answers, acknowledges a test trigger and reports MOCAP
  frames at ``mocap_rate_hz`` (±10 %) — a box that answers but stays silent fails. The test
  trigger starts the MOCAP system for about a second: discard that take in the MOCAP software;
- disk: free space for ``disk_trials`` more trials at the measured bytes/s (median of the last
  sessions in the output root; before the first one the nominal 22.3 MB/s of docs/capture.md:
  640×480 depth+colour at 30 Hz, zstd level 1 at 0.484 of raw);
- calibration: the protocol's calibration.yaml reads and is from today (UTC; older: warning);
- subject file: the protocol's subject file is present and is a YAML mapping.
"""

from __future__ import annotations

import datetime as _dt
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from capture import sessionfiles
from station.protocol import Protocol

RAW_BYTES_PER_S = 640 * 480 * (2 + 3) * 30  # depth 16UC1 + colour rgb8 at 30 Hz
NOMINAL_BYTES_PER_S = RAW_BYTES_PER_S * 0.484  # docs/capture.md: zstd level 1 at 0.484 of raw
RATE_TOLERANCE = 0.10


@dataclass(frozen=True)
class CheckResult:
    """One row of the check table. status: 'pass' | 'warn' | 'fail'."""

    name: str
    status: str
    detail: str
    fix: str = ""
    value: float | None = None  # the measured figure (fps, Hz, trials of disk, days), where there is one

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CheckResult:
        return cls(**d)


def _ok(name, detail, value=None):
    return CheckResult(name, "pass", detail, "", value)


def _warn(name, detail, fix, value=None):
    return CheckResult(name, "warn", detail, fix, value)


def _fail(name, detail, fix, value=None):
    return CheckResult(name, "fail", detail, fix, value)


# ---------------------------------------------------------------------------- device checks
def check_device(
    proto: Protocol, device: str | None = None, window_s: float = 1.0, timeout_s: float = 10.0
) -> list[CheckResult]:
    """Open the sensor, read ``window_s`` of frames; returns [sensor, registration] results."""
    from capture.devices import open_device
    from capture.devices.base import DeviceStopped
    from capture.errors import CaptureError

    spec = device or proto.device_for(proto.plan()[0])
    try:
        dev = open_device(spec)
        info = dev.open()
    except CaptureError as exc:
        return [
            _fail(
                "sensor",
                f"{spec}: {exc}",
                "plug the sensor in (USB and power), check `lsusb` and the"
                " protocol's device:, then run the check again",
            ),
            _fail("registration", "not checked: no sensor", "fix the sensor first"),
        ]
    out: list[CheckResult] = []
    try:
        dev.start()
        virtual = bool(getattr(dev, "virtual_clock", False))
        times: list[int] = []  # host times (virtual clock) or arrival times, ns
        stamps: list[int] = []  # device timestamps, µs
        gaps = 0
        prev = None
        t_end = time.monotonic() + timeout_s
        stopped = ""
        while time.monotonic() < t_end:
            try:
                frames = dev.read(0.1)
            except DeviceStopped as exc:
                stopped = str(exc)
                break
            now = time.time_ns()
            for f in frames:
                if f.stream != "depth":
                    continue
                times.append(int(f.host_time_ns) if virtual and f.host_time_ns is not None else now)
                stamps.append(int(f.device_timestamp_us))
                if prev is not None and f.frame_index > prev + 1:
                    gaps += f.frame_index - prev - 1
                prev = f.frame_index
            if len(times) >= 2 and times[-1] - times[0] >= window_s * 1e9:
                break
        name = f"{info.name} {info.serial}".strip()
        if len(times) < 2:
            why = f"the device stopped ({stopped})" if stopped else f"no frame in {timeout_s:g} s"
            out.append(
                _fail(
                    "sensor",
                    f"{name} ({spec}) opens but does not stream: {why}",
                    "unplug and replug the sensor (USB and power); close other programs using it",
                )
            )
        else:
            # the rate on the device clock: frames the device skips (USB bandwidth) lower it; arrival
            # times are bunched by the driver's queue over a short window
            span_s = (stamps[-1] - stamps[0]) / 1e6
            rate = (len(stamps) - 1) / span_s if span_s > 0 else float("inf")
            detail = (
                f"{name}: depth at {rate:.1f} fps over {span_s:.1f} s (device clock)"
                + (", virtual clock" if virtual else "")
                + (f", {gaps} frames skipped by the device" if gaps else "")
            )
            if abs(rate - proto.fps) > RATE_TOLERANCE * proto.fps:
                out.append(
                    _fail(
                        "sensor",
                        f"{detail}; nominal {proto.fps:g} fps",
                        "the sensor is not at its nominal rate: use a USB 2 port of its own (no hub),"
                        " close other programs, check the protocol's fps:",
                        rate,
                    )
                )
            else:
                out.append(_ok("sensor", f"{detail} (nominal {proto.fps:g})", rate))
        reg = dict(info.notes).get("depth_registration", "")
        norm = reg.lower().replace("_", "-").replace("color", "colour")
        if proto.registration == "any":
            out.append(_ok("registration", f"not required by the protocol ({reg or 'not reported'})"))
        elif norm.startswith("depth-to-colour"):
            out.append(_ok("registration", f"depth registered to colour ({reg})"))
        else:
            out.append(
                _fail(
                    "registration",
                    f"depth registration is '{reg or 'not reported by the device'}',"
                    " the protocol needs depth-to-colour (thesis §6.4.1)",
                    "use a device that registers depth to colour (OpenNI2 PS1080 / freenect driver),"
                    " not a playback file; or set registration: any in the protocol",
                )
            )
    finally:
        try:
            dev.stop()
        finally:
            dev.close()
    return out


def check_mocap(proto: Protocol, window_s: float = 0.5) -> CheckResult:
    """Trigger the sync box briefly and count MOCAP frame reports (see module docstring)."""
    from capture.errors import CaptureError
    from capture.mocaplink import open_mocap_link

    spec = proto.mocap
    if not spec or spec == "none":
        return _ok("mocap", "no MOCAP link in the protocol (mocap: none)")
    try:
        link = open_mocap_link(spec)
        link.open()
    except CaptureError as exc:
        return _fail("mocap", str(exc), "connect the sync box (USB), check the port in the protocol's mocap:")
    try:
        trig = link.trigger()
        frames: list = []  # sync events
        other: list = []
        t_end = time.monotonic() + window_s
        while time.monotonic() < t_end:
            for ev in link.poll():
                (frames if ev.kind == "frame" else other).append(ev)
        for ev in link.stop():
            (frames if ev.kind == "frame" else other).append(ev)
    finally:
        link.close()
    bad = [e for e in [trig, *other] if e.kind in ("lost", "error")]
    if bad:
        return _fail("mocap", f"{spec}: {bad[0].kind}: {bad[0].text}", "check the sync box cable and power")
    if trig.kind != "trigger":
        return _fail(
            "mocap",
            f"{spec}: the trigger was not acknowledged ({trig.kind} {trig.text})",
            "check the trigger cable between the sync box and the MOCAP system",
        )
    if len(frames) < 2:
        return _fail(
            "mocap",
            f"{spec}: the sync box answers but reported {len(frames)} MOCAP frames in"
            f" {window_s:g} s after the trigger (expected ≈ {proto.mocap_rate_hz * window_s:.0f})",
            "the MOCAP system is not running or not armed for an external trigger: start it in the"
            " MOCAP software, then check again",
            0.0,
        )
    span = (frames[-1].host_time_ns - frames[0].host_time_ns) / 1e9
    rate = (len(frames) - 1) / span if span > 0 else float("inf")
    detail = f"{spec}: trigger acknowledged, {len(frames)} MOCAP frames at {rate:.0f} Hz"
    if abs(rate - proto.mocap_rate_hz) > RATE_TOLERANCE * proto.mocap_rate_hz:
        return _fail(
            "mocap",
            f"{detail}; the protocol expects {proto.mocap_rate_hz:g} Hz",
            "set the MOCAP system's frame rate (or mocap_rate_hz: in the protocol)",
            rate,
        )
    return _ok("mocap", detail + " (test trigger: discard that take in the MOCAP software)", rate)


# ---------------------------------------------------------------------------- fast checks
def _existing_parent(p: Path) -> Path:
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def measured_bytes_per_s(root: Path, last: int = 5) -> tuple[float, int]:
    """Median bytes/s of the newest ``last`` sessions under ``root`` (capture size / recording duration)."""
    import statistics

    caps = sorted(root.glob("*/capture.mcap"), key=lambda p: p.stat().st_mtime, reverse=True) if root.is_dir() else []
    rates = []
    for cap in caps[: 3 * last]:
        dur = _duration(cap)
        if dur and dur > 0.5:
            rates.append(cap.stat().st_size / dur)
        if len(rates) >= last:
            break
    return (statistics.median(rates), len(rates)) if rates else (NOMINAL_BYTES_PER_S, 0)


def _duration(cap: Path) -> float | None:
    from capture.errors import CaptureError
    from capture.sessionreader import SessionReader

    try:
        with SessionReader(cap) as r:
            if r.recovered:
                return None
            return float(r.metadata.get("recording", {}).get("duration_s") or 0) or None
    except (CaptureError, OSError, ValueError):
        return None


def check_output(proto: Protocol) -> CheckResult:
    root = Path(proto.output)
    if root.exists() and not root.is_dir():
        return _fail("output", f"{root} is a file", "name a folder as output: in the protocol")
    parent = _existing_parent(root)
    if not os.access(parent, os.W_OK):
        return _fail(
            "output",
            f"cannot write to {parent}",
            f"give the operator write access to {parent} or choose another output: folder",
        )
    return _ok("output", f"{root}" + ("" if root.exists() else " (will be created)"))


def check_disk(proto: Protocol) -> CheckResult:
    root = Path(proto.output)
    free = shutil.disk_usage(_existing_parent(root)).free
    bps, n = measured_bytes_per_s(root)
    durs = [t.duration_s for t in proto.plan() if t.duration_s is not None]
    trial_s = (max(durs) if durs else proto.trial_s_estimate) + proto.background_s
    per_trial = bps * trial_s
    fits = free / per_trial if per_trial > 0 else float("inf")
    src = f"measured on the last {n} sessions" if n else "nominal estimate"
    detail = (
        f"{free / 1e9:.1f} GB free = {fits:.0f} trials of {trial_s:.0f} s at {bps / 1e6:.1f} MB/s ({src});"
        f" need {proto.disk_trials}"
    )
    if fits < proto.disk_trials:
        return _fail(
            "disk",
            detail,
            f"free at least {(proto.disk_trials * per_trial - free) / 1e9:.1f} GB on"
            f" {_existing_parent(root)} (move finished sessions to the archive)",
            fits,
        )
    return _ok("disk", detail, fits)


def check_calibration(proto: Protocol, today: _dt.date | None = None) -> CheckResult:
    from calibration.calibfile import load_calibration
    from calibration.errors import CalibrationError

    if not proto.calibration:
        return _warn(
            "calibration",
            "no calibration named in the protocol",
            "calibrate (kinlab calibrate ...) and set calibration: in the protocol",
        )
    p = Path(proto.calibration)
    if p.is_dir():
        p = p / sessionfiles.CALIBRATION_YAML
    if not p.is_file():
        return _fail(
            "calibration",
            f"{p} not found",
            "run the calibration first (docs/calibration.md) or fix the protocol's calibration: path",
        )
    try:
        cal = load_calibration(p)
    except CalibrationError as exc:
        return _fail("calibration", str(exc), "calibrate again (docs/calibration.md)")
    try:
        when = _dt.datetime.fromisoformat(cal.date.replace("Z", "+00:00"))
    except ValueError:
        return _fail("calibration", f"{p}: date {cal.date!r} is not an ISO date", "calibrate again")
    if when.tzinfo is None:
        when = when.replace(tzinfo=_dt.timezone.utc)
    day = when.astimezone(_dt.timezone.utc).date()
    today = today or _dt.datetime.now(_dt.timezone.utc).date()
    age = (today - day).days
    detail = f"{p} from {day.isoformat()} (marker RMS {cal.marker_rms_mm:.1f} mm)"
    if age > 0:
        return _warn(
            "calibration",
            f"{detail}: {age} day(s) old",
            "calibrate again today unless the Kinect and the MOCAP cameras have not moved",
            float(age),
        )
    return _ok("calibration", detail + ", today", 0.0)


def check_subject(proto: Protocol) -> CheckResult:
    import yaml

    if not proto.subject_file:
        return _warn(
            "subject",
            f"no subject file named for {proto.subject}",
            "write the subject's data sheet (height, sex, ...) and set subject_file: in the protocol",
        )
    p = Path(proto.subject_file)
    if not p.is_file():
        return _fail(
            "subject", f"subject file {p} not found", f"write {p} (the subject's data sheet) before the first trial"
        )
    try:
        d = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, OSError, UnicodeDecodeError) as exc:
        return _fail("subject", f"{p}: not readable YAML ({str(exc).splitlines()[0]})", f"fix {p}")
    if not isinstance(d, dict):
        return _fail("subject", f"{p}: not a YAML mapping", f"fix {p} (name: ..., height_m: ..., sex: ...)")
    return _ok("subject", f"{p} ({', '.join(f'{k}: {v}' for k, v in list(d.items())[:3])})")


def fast_checks(proto: Protocol) -> list[CheckResult]:
    """The file-only checks, run before every trial."""
    return [check_output(proto), check_disk(proto), check_calibration(proto), check_subject(proto)]


def all_checks(
    proto: Protocol,
    *,
    device: str | None = None,
    window_s: float = 1.0,
    timeout_s: float = 10.0,
    mocap_window_s: float = 0.5,
) -> list[CheckResult]:
    """Every check, in the order of the table."""
    return [
        *check_device(proto, device=device, window_s=window_s, timeout_s=timeout_s),
        check_mocap(proto, mocap_window_s),
        *fast_checks(proto),
    ]


def render_table(results: list[CheckResult], title: str = "pre-trial checks"):
    from rich.table import Table

    t = Table(title=title, show_lines=False)
    t.add_column("check")
    t.add_column("result")
    t.add_column("measured")
    t.add_column("what to do")
    style = {"pass": "[green]PASS[/]", "warn": "[yellow]WARN[/]", "fail": "[bold red]FAIL[/]"}
    for r in results:
        t.add_row(r.name, style[r.status], r.detail, r.fix)
    return t
