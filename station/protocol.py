"""Protocol files (YAML): who is recorded, which motions, how many trials, with which devices.

::

    kinlab_protocol: 1
    subject: S1                  # session names S1_M02_T1 (subject_motion_trial)
    subject_file: S1.yaml        # optional; the subject's data sheet (checked present)
    operator: ana
    output: sessions             # output root (relative paths: to this file's folder)
    device: openni               # as `kinlab record --device`; {subject} {motion} {trial} are filled in
    mocap: none                  # or serial:/dev/ttyUSB0 (the sync box)
    mocap_rate_hz: 200           # the MOCAP system's frame rate (sync events expected per second)
    fps: 30                      # the sensor's nominal frame rate
    registration: depth-to-colour  # expected depth registration (or: any)
    calibration: calib_2026-12-17/calibration.yaml   # optional: the Camera-to-World calibration that applies
    background_s: 2              # empty-room clip before each trial
    duration_s: null             # fixed trial length in s; null = the operator stops the trial with a key
    trials: 3                    # trials per motion (thesis §6.4.3: three)
    disk_trials: 10              # pre-trial check: free disk for at least this many more trials
    trial_s_estimate: 60         # length assumed for a key-stopped trial in the disk check
    preview: 127.0.0.1:8765      # optional: live preview to Foxglove while recording (kinlab record --preview)
    track: false                 # with preview: also the tracker's live skeleton (kinlab record --track)
    motions:                     # thesis ids M01..M22 (M2 = M02), each a plain id or a mapping:
      - M01
      - {motion: M02, trials: [1, 3], duration_s: 20, instruction: "..."}

Every malformed input is a :class:`ProtocolError` naming the file, the line and the key:
unknown keys, wrong types, an unknown motion, a duplicate trial (the same motion and trial
number twice), a placeholder in ``device`` other than {subject} {motion} {trial}.
"""

from __future__ import annotations

import re
import string
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from station.errors import ProtocolError
from station.motions import THESIS_MOTIONS, instruction, normalise_motion

VERSION = 1
TOP_KEYS = (
    "kinlab_protocol",
    "subject",
    "subject_file",
    "operator",
    "output",
    "device",
    "mocap",
    "mocap_rate_hz",
    "fps",
    "registration",
    "calibration",
    "background_s",
    "duration_s",
    "trials",
    "disk_trials",
    "trial_s_estimate",
    "preview",
    "track",
    "motions",
)
MOTION_KEYS = ("motion", "trials", "duration_s", "instruction")
REGISTRATIONS = ("depth-to-colour", "any")
_SUBJECT_RE = re.compile(r"^[A-Za-z0-9-]+$")


@dataclass(frozen=True)
class TrialPlan:
    """One planned trial: motion id, trial number, instruction text, fixed length (None = stop on a key)."""

    motion: str
    trial: int
    instruction: str
    duration_s: float | None

    def session_name(self, subject: str) -> str:
        """Folder name as the lab names sessions: S1_M02_T1."""
        return f"{subject}_{self.motion}_T{self.trial}"


@dataclass(frozen=True)
class MotionSpec:
    motion: str
    trials: tuple[int, ...]
    instruction: str
    duration_s: float | None
    line: int = 0


@dataclass(frozen=True)
class Protocol:
    """A parsed protocol (paths absolute). ``source`` is the file it came from ('' for the default)."""

    subject: str
    output: str
    device: str
    motions: tuple[MotionSpec, ...]
    subject_file: str = ""
    operator: str = ""
    mocap: str = "none"
    mocap_rate_hz: float = 200.0
    fps: float = 30.0
    registration: str = "depth-to-colour"
    calibration: str = ""
    background_s: float = 2.0
    duration_s: float | None = None
    disk_trials: int = 10
    trial_s_estimate: float = 60.0
    preview: str = ""
    source: str = ""
    track: bool = False

    def plan(self) -> list[TrialPlan]:
        """Trials in recording order: motion by motion, trial by trial."""
        return [
            TrialPlan(m.motion, t, m.instruction, m.duration_s if m.duration_s is not None else self.duration_s)
            for m in self.motions
            for t in m.trials
        ]

    def device_for(self, t: TrialPlan) -> str:
        return self.device.format(subject=self.subject, motion=t.motion, trial=t.trial)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["motions"] = [asdict(m) for m in self.motions]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Protocol:
        d = dict(d)
        d["motions"] = tuple(MotionSpec(**{**m, "trials": tuple(m["trials"])}) for m in d["motions"])
        return cls(**d)


# ---------------------------------------------------------------------------- YAML with line numbers
def _plain(node, path: str, src: str):
    """A composed YAML node -> (python value, line of each mapping key) keeping 1-based lines."""
    import yaml

    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        lines: dict[str, int] = {}
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k.value)
            if key in out:
                raise ProtocolError(
                    f"{src}:{k.start_mark.line + 1}: key '{path}{key}' appears twice"
                    f" (first at line {lines[key]}); keep one"
                )
            out[key] = _plain(v, f"{path}{key}.", src)
            lines[key] = k.start_mark.line + 1
        return _Map(out, lines, node.start_mark.line + 1)
    if isinstance(node, yaml.SequenceNode):
        return _Seq([_plain(v, path, src) for v in node.value], [v.start_mark.line + 1 for v in node.value])
    return yaml.safe_load(yaml.serialize(node))  # a scalar, with YAML's own typing


class _Map(dict):
    def __init__(self, d: dict, lines: dict[str, int], line: int) -> None:
        super().__init__(d)
        self.lines, self.line = lines, line


class _Seq(list):
    def __init__(self, items: list, lines: list[int]) -> None:
        super().__init__(items)
        self.lines = lines


# ---------------------------------------------------------------------------- validation
class _Ctx:
    def __init__(self, src: str) -> None:
        self.src = src

    def fail(self, line: int, key: str, what: str) -> ProtocolError:
        return ProtocolError(f"{self.src}:{line}: key '{key}': {what}")


def _num(
    ctx: _Ctx,
    m: _Map,
    key: str,
    default,
    *,
    lo: float | None = None,
    integer: bool = False,
    none_ok: bool = False,
    path: str = "",
):
    if key not in m:
        return default
    v, line = m[key], m.lines[key]
    if v is None and none_ok:
        return None
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok:
        kind = "an integer" if integer else "a number"
        raise ctx.fail(line, path + key, f"{v!r} is not {kind}" + (" (or null)" if none_ok else ""))
    if lo is not None and not v > lo:
        raise ctx.fail(line, path + key, f"{v!r} must be > {lo:g}")
    return int(v) if integer else float(v)


def _str(ctx: _Ctx, m: _Map, key: str, default: str, path: str = "") -> str:
    if key not in m or m[key] is None:
        return default
    v = m[key]
    if isinstance(v, (dict, list)) or isinstance(v, bool):
        raise ctx.fail(m.lines[key], path + key, f"must be a text value, got {type(v).__name__}")
    return str(v)


def _unknown_keys(ctx: _Ctx, m: _Map, allowed: tuple[str, ...], path: str = "") -> None:
    for k in m:
        if k not in allowed:
            import difflib

            near = difflib.get_close_matches(k, allowed, 1)
            hint = f"did you mean '{near[0]}'?" if near else f"known keys: {', '.join(allowed)}"
            raise ctx.fail(m.lines[k], path + k, f"unknown key; {hint}")


def _trials(ctx: _Ctx, v, line: int, key: str) -> tuple[int, ...]:
    if isinstance(v, bool):
        raise ctx.fail(line, key, f"{v!r}: give a count (3) or a list of trial numbers ([1, 3])")
    if isinstance(v, int):
        if v < 1:
            raise ctx.fail(line, key, f"{v}: need at least 1 trial")
        return tuple(range(1, v + 1))
    if isinstance(v, list):
        if not v:
            raise ctx.fail(line, key, "an empty list: give at least one trial number")
        seen: dict[int, int] = {}
        lines = getattr(v, "lines", [line] * len(v))
        for t, ln in zip(v, lines):
            if isinstance(t, bool) or not isinstance(t, int) or t < 1:
                raise ctx.fail(ln, key, f"trial number {t!r} is not an integer >= 1")
            if t in seen:
                raise ctx.fail(ln, key, f"duplicate trial {t} (already listed at line {seen[t]}); list each trial once")
            seen[t] = ln
        return tuple(v)
    raise ctx.fail(line, key, f"{v!r}: give a count (3) or a list of trial numbers ([1, 3])")


def protocol_from_mapping(m: _Map, src: str, base: Path) -> Protocol:
    ctx = _Ctx(src)
    if not isinstance(m, _Map):
        raise ProtocolError(f"{src}: a protocol is a YAML mapping (subject:, motions:, ...); see docs/recording.md")
    _unknown_keys(ctx, m, TOP_KEYS)
    ver = m.get("kinlab_protocol", VERSION)
    if ver != VERSION:
        raise ctx.fail(
            m.lines["kinlab_protocol"], "kinlab_protocol", f"version {ver!r}: this kinlab reads version {VERSION}"
        )
    if "subject" not in m:
        raise ProtocolError(f"{src}: key 'subject' is missing: name the subject (e.g. subject: S1)")
    subject = _str(ctx, m, "subject", "")
    if not _SUBJECT_RE.match(subject):
        raise ctx.fail(
            m.lines["subject"], "subject", f"{subject!r}: use letters, digits and '-' only (it names the sessions)"
        )

    def path(key: str) -> str:
        v = _str(ctx, m, key, "")
        return "" if not v else str((base / Path(v).expanduser()).resolve())

    device = _str(ctx, m, "device", "openni")
    try:
        names = {f for _, f, _, _ in string.Formatter().parse(device) if f is not None}
    except ValueError as exc:
        raise ctx.fail(m.lines.get("device", m.line), "device", f"{device!r}: {exc}") from None
    bad = names - {"subject", "motion", "trial"}
    if bad:
        raise ctx.fail(
            m.lines["device"],
            "device",
            f"unknown placeholder {{{sorted(bad)[0]}}}; use {{subject}}, {{motion}} or {{trial}}",
        )
    registration = _str(ctx, m, "registration", "depth-to-colour")
    if registration not in REGISTRATIONS:
        raise ctx.fail(m.lines["registration"], "registration", f"{registration!r}: use {' or '.join(REGISTRATIONS)}")
    duration = _num(ctx, m, "duration_s", None, lo=0, none_ok=True)
    default_trials: tuple[int, ...] = (1, 2, 3)
    if "trials" in m:
        default_trials = _trials(ctx, m["trials"], m.lines["trials"], "trials")
    if "motions" not in m:
        raise ProtocolError(f"{src}: key 'motions' is missing: list the motions to record (M01 ... M22)")
    mots = m["motions"]
    if not isinstance(mots, _Seq) or not mots:
        raise ctx.fail(m.lines["motions"], "motions", "must be a non-empty list of motions (M01 ... M22)")
    specs: list[MotionSpec] = []
    seen: dict[tuple[str, int], int] = {}
    for i, (item, line) in enumerate(zip(mots, mots.lines)):
        key = f"motions[{i}]"
        if isinstance(item, _Map):
            _unknown_keys(ctx, item, MOTION_KEYS, key + ".")
            if "motion" not in item:
                raise ctx.fail(line, key, "a mapping needs 'motion: Mxx'")
            raw, mline = item["motion"], item.lines["motion"]
            trials = (
                _trials(ctx, item["trials"], item.lines["trials"], key + ".trials")
                if "trials" in item
                else default_trials
            )
            dur = _num(ctx, item, "duration_s", None, lo=0, none_ok=True, path=key + ".")
            text = _str(ctx, item, "instruction", "", key + ".")
        elif isinstance(item, (str, int)) and not isinstance(item, bool):
            raw, mline, trials, dur, text = item, line, default_trials, None, ""
        else:
            raise ctx.fail(line, key, f"{item!r}: give a motion id (M02) or a mapping {{motion: M02, trials: 2}}")
        mid = normalise_motion(raw)
        if mid is None:
            raise ctx.fail(
                mline,
                key + ".motion" if isinstance(item, _Map) else key,
                f"unknown motion {raw!r}; the thesis motions are M01 ... M22 ({len(THESIS_MOTIONS)})",
            )
        for t in trials:
            if (mid, t) in seen:
                raise ctx.fail(
                    mline,
                    key,
                    f"duplicate trial: {mid} trial {t} is already planned at line"
                    f" {seen[(mid, t)]}; list each motion once or give disjoint trial numbers",
                )
            seen[(mid, t)] = mline
        specs.append(MotionSpec(mid, trials, text or instruction(mid), dur, mline))
    out = path("output") or str((base / "sessions").resolve())
    return Protocol(
        subject=subject,
        output=out,
        device=device,
        motions=tuple(specs),
        subject_file=path("subject_file"),
        operator=_str(ctx, m, "operator", ""),
        mocap=_str(ctx, m, "mocap", "none"),
        mocap_rate_hz=_num(ctx, m, "mocap_rate_hz", 200.0, lo=0),
        fps=_num(ctx, m, "fps", 30.0, lo=0),
        registration=registration,
        calibration=path("calibration"),
        background_s=_num(ctx, m, "background_s", 2.0, lo=-1e-12),
        duration_s=duration,
        disk_trials=_num(ctx, m, "disk_trials", 10, lo=-1, integer=True),
        trial_s_estimate=_num(ctx, m, "trial_s_estimate", 60.0, lo=0),
        preview=_preview(ctx, m),
        source=src,
        track=_track(ctx, m),
    )


def _track(ctx: _Ctx, m: _Map) -> bool:
    if "track" not in m or m["track"] is None:
        return False
    v = m["track"]
    if not isinstance(v, bool):
        raise ctx.fail(m.lines["track"], "track", f"{v!r}: give true or false")
    if v and not m.get("preview"):
        raise ctx.fail(m.lines["track"], "track", "the live skeleton is shown in the preview: set 'preview' too")
    return v


def _preview(ctx: _Ctx, m: _Map) -> str:
    v = _str(ctx, m, "preview", "")
    if not v:
        return ""
    from capture.errors import CaptureError
    from capture.preview import parse_address

    try:
        host, port = parse_address(v)
    except CaptureError:
        raise ctx.fail(m.lines["preview"], "preview", f"{v!r}: give HOST:PORT, e.g. 127.0.0.1:8765") from None
    return f"{host}:{port}"


def parse_protocol(text: str, src: str = "<protocol>", base: Path | None = None) -> Protocol:
    import yaml

    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        raise ProtocolError(f"{src}{where}: not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
    if node is None:
        raise ProtocolError(f"{src}: the file is empty; start from `kinlab protocol init {src}`")
    return protocol_from_mapping(_plain(node, "", src), src, base or Path.cwd())


def load_protocol(path: str | Path) -> Protocol:
    p = Path(path)
    if not p.is_file():
        raise ProtocolError(f"protocol file {p} not found; write one with `kinlab protocol init {p}`")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"{p}: cannot read it ({exc})") from None
    return parse_protocol(text, str(p), p.resolve().parent)


def default_protocol_text(
    subject: str = "S1", device: str = "openni", mocap: str = "none", output: str = "sessions"
) -> str:
    """The thesis protocol (§6.4.3: 22 motions, three trials each) as a commented YAML file."""
    lines = [
        "# kinlab station protocol (docs/recording.md). Relative paths are relative to this file.",
        "kinlab_protocol: 1",
        f"subject: {subject}",
        f"# subject_file: {subject}.yaml   # the subject's data sheet (height, sex, ...), checked present",
        "operator: ''",
        f"output: {output}",
        f"device: {device}                # as kinlab record --device; {{subject}} {{motion}} {{trial}} are filled in",
        f"mocap: {mocap}                  # serial:/dev/ttyUSB0 for the sync box",
        "mocap_rate_hz: 200",
        "fps: 30",
        "registration: depth-to-colour",
        "# calibration: calib_2026-12-17/calibration.yaml",
        "background_s: 2",
        "duration_s: null             # null: start and stop each trial with a key",
        "trials: 3",
        "disk_trials: 10",
        "trial_s_estimate: 60",
        "# preview: 127.0.0.1:8765   # live preview in Foxglove while recording",
        "motions:",
    ]
    for mid, title in THESIS_MOTIONS.items():
        lines.append(f"  - {mid}    # {title}")
    return "\n".join(lines) + "\n"


def default_protocol(base: Path | None = None) -> Protocol:
    return parse_protocol(default_protocol_text(), "<default protocol>", base or Path.cwd())
