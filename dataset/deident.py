"""De-identification of metadata records, message strings and side files for a published release.

An **allow list**, not a deny list: a metadata field is published only if its record and key are
listed in :data:`ALLOW` *and* its value has the listed form (a number, a timestamp, one of a few
lowercase words, a JSON object of numbers, …) *and* it contains none of the lab's secret names
(``PseudonymKey.secret_names``: subject ids, real names, operators, hosts). Everything else is
removed and reported with the reason; the subject id is rewritten to its pseudonym. So a name typed
into any field — a planted ``"Jane Doe"`` in ``device.vendor`` — is removed because it does not have
the field's form, whether or not the key file knows it.

Message strings: every ``str`` field of every message is kept only if it is an identifier
(``[A-Za-z0-9_]``, e.g. ``kinect_color_optical_frame``, ``16UC1``, marker labels) without a secret
name; free-text fields (event texts, sync-box replies, marker texts, mesh paths) are always emptied.

:data:`DENY_KEYS` is what ``kinlab dataset verify`` looks for in a release (operator, host, serials,
notes, paths): a key that the allow list would never let through.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass

_INT = re.compile(r"^-?\d{1,19}$")
_NUM = re.compile(r"^[-+]?(\d+\.?\d*([eE][-+]?\d+)?|\.\d+([eE][-+]?\d+)?|nan|inf|NaN|Infinity)$")
_ISO = re.compile(r"^\d{4}-\d\d-\d\d([T ]\d\d:\d\d(:\d\d(\.\d{1,9})?)?)?(Z|[+-]\d\d:?\d\d)?$")
_VERSION = re.compile(r"^\d{1,4}(\.\d{1,6}){0,3}([.+-][a-z0-9.]{1,20})?$")
_WORDS = re.compile(r"^[a-z][a-z0-9 ()_-]{0,40}$")  # lowercase words: codes and fixed phrases
_CODE = re.compile(r"^[a-z][a-z0-9_]{0,40}$")
_MOTION = re.compile(r"^M\d{1,2}$")
_IDENT = re.compile(r"^[A-Za-z0-9_]{0,64}$")
_STREAM_KEY = re.compile(r"^(background_)?(depth|color)\.(first_index|last_index|expected|delivered)$")
_PAIRING = re.compile(r"^([a-z_]{1,20}=[-+0-9.eEnaif]{1,24} ?){1,10}$")

Validator = Callable[[str], bool]


def _re(r: re.Pattern) -> Validator:
    return lambda v: v == "" or bool(r.match(v))


def _nums(v: str) -> bool:
    return v == "" or all(_NUM.match(p) for p in v.split())


def _one_of(*vals: str) -> Validator:
    s = set(vals)
    return lambda v: v in s


def _json_numbers(v: str) -> bool:
    """A JSON object (or list) whose keys are lowercase codes and whose leaves are numbers, booleans,
    null or lowercase code words (a stage's configuration, a clock fit)."""
    if v in ("", "{}"):
        return True
    try:
        d = json.loads(v)
    except ValueError:
        return False

    def ok(x) -> bool:
        if isinstance(x, dict):
            return all(isinstance(k, str) and _CODE.match(k) and ok(y) for k, y in x.items())
        if isinstance(x, list):
            return all(ok(y) for y in x)
        if isinstance(x, str):
            return bool(re.match(r"^[a-z][a-z0-9_-]{0,30}$", x))
        return x is None or isinstance(x, (bool, int, float))

    return isinstance(d, (dict, list)) and ok(d)


INT, NUM, ISO, VERSION, WORDS, CODE = _re(_INT), _re(_NUM), _re(_ISO), _re(_VERSION), _re(_WORDS), _re(_CODE)
NUMS, JSONNUM = _nums, _json_numbers
SUBJECT = "pseudonym"  # the subject field: rewritten to the pseudonym, not validated

#: record name -> field -> validator (or SUBJECT). Fields of records not listed here are removed.
ALLOW: dict[str, dict[str, Validator | str]] = {
    "session": {
        "subject": SUBJECT,
        "motion": _re(_MOTION),
        "trial": INT,
        "software_version": VERSION,
        "started_at": ISO,
        "clock": WORDS,
        "board_id": CODE,
    },
    "device": {
        "vendor": _one_of("PrimeSense", "Microsoft", "ASUS", "kinlab virtual lab"),
        "name": _one_of("PS1080", "Kinect", "Xtion", "Kinect v1 (simulated)"),
        "width": INT,
        "height": INT,
        "fps": NUM,
        "K": NUMS,
        "D": NUMS,
        "depth_registration": WORDS,
        "depth_color_sync": WORDS,
        "frame_sync": _one_of("on", "off", ""),
        "virtual_lab": _one_of("yes", "no", ""),
    },
    "mocap": {"mocap_rate_hz": NUM},
    "recorder": {
        "buffer_mb": NUM,
        "policy": _one_of("block", "drop", "drop_oldest", "drop_newest", ""),
        "compression": _re(re.compile(r"^(zstd(:\d{1,2})?|lz4|none)$")),
        "chunk_size": INT,
        "background_s": NUM,
        "seconds": NUM,
    },
    "recording": {
        "stop_reason": CODE,
        "ended_at": ISO,
        "duration_s": NUM,
        "sync_events": INT,
        "pairing": _re(_PAIRING),
        "peak_buffer_mb": NUM,
        _STREAM_KEY.pattern: INT,  # keys matched by pattern (see _validator)
    },
    "postproc": {"markerset": CODE, "clock": JSONNUM, "first_frame_clock": JSONNUM, "frames": INT},
    "tracker": {"config": JSONNUM, "init": CODE, "seed": INT, "frames": INT},
    "repair": {
        "messages_kept": INT,
        "messages_lost": _re(re.compile(r"^(\d+|unknown)$")),
        "bytes_unreadable": INT,
        "damaged_ranges": INT,
    },
    "export": {  # written by the export itself
        "kinlab_version": VERSION,
        "colour": _one_of("blur", "drop", "keep"),
        "colour_frames_published": INT,
        "colour_frames_dropped": INT,
        "blur_grid_px": INT,
    },
}

#: keys that must never be in a release (verify): the person, the machine, the device, notes, paths
DENY_KEYS = re.compile(
    r"(^|_|\.)(operator|host|hostname|user|username|serial|device_serial|notes?|comments?|remarks?|path|file|"
    r"filename|dir|folder|uri|url|spec|link|port|email|name_real|birth|address|mocap_file|subject_file|capture|"
    r"source|board_file|session)($|_|\.)",
    re.IGNORECASE,
)

FREE_TEXT_FIELDS = {"text", "mesh_resource", "stop_text", "reason_text"}


def _reason(record: str, key: str) -> str:
    k = key.lower()
    if "operator" in k or k in ("user", "username"):
        return "operator name"
    if "host" in k:
        return "host name"
    if "serial" in k:
        return "device serial"
    if any(w in k for w in ("note", "comment", "remark", "text")):
        return "free-text notes"
    if any(w in k for w in ("path", "file", "capture", "calibration", "source", "dir", "folder")):
        return "file path"
    if k in ("uri", "spec", "link", "device", "port", "url"):
        return "device address"
    if record not in ALLOW:
        return f"record {record!r} is not on the export allow list"
    return "not on the export allow list"


@dataclass(frozen=True)
class Change:
    """One removed or rewritten field: where (file, record or message path), what, why."""

    file: str
    where: str
    field: str
    action: str  # "removed" | "rewritten"
    reason: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Change:
        return cls(**{f.name: str(d[f.name]) for f in dataclasses.fields(cls)})


def secret_re(names: tuple[str, ...]) -> re.Pattern | None:
    """Case-insensitive whole-word match of any secret name (None when there are none)."""
    ns = sorted({n for n in names if n}, key=len, reverse=True)
    if not ns:
        return None
    return re.compile(r"(?<![A-Za-z0-9])(" + "|".join(re.escape(n) for n in ns) + r")(?![A-Za-z0-9])", re.IGNORECASE)


def _validator(record: str, key: str) -> Validator | str | None:
    rules = ALLOW.get(record)
    if rules is None:
        return None
    if key in rules:
        return rules[key]
    for pat, v in rules.items():
        if pat.startswith("^") and re.match(pat, key):
            return v
    return None


def clean_metadata(
    file: str, record: str, data: dict[str, str], pseudonym: Callable[[str], str], secrets: re.Pattern | None
) -> tuple[dict[str, str], list[Change]]:
    """The publishable fields of one metadata record and every change made (see module docstring)."""
    out: dict[str, str] = {}
    changes: list[Change] = []
    for k, v in sorted(data.items()):
        v = str(v)
        rule = _validator(record, k)
        if rule is None:
            changes.append(Change(file, f"metadata {record}", k, "removed", _reason(record, k)))
            continue
        if rule == SUBJECT:
            out[k] = pseudonym(v)
            changes.append(Change(file, f"metadata {record}", k, "rewritten", "subject id -> pseudonym"))
            continue
        if secrets is not None and secrets.search(v):
            changes.append(Change(file, f"metadata {record}", k, "removed", "contains a name from the key file"))
            continue
        if not rule(v):  # type: ignore[operator]
            changes.append(
                Change(file, f"metadata {record}", k, "removed", "value not of the field's form (free text?)")
            )
            continue
        out[k] = v
    return out, changes


def clean_message(msg, secrets: re.Pattern | None) -> tuple[object, list[tuple[str, str]]]:
    """A copy of a decoded message (rosbags dataclass) with every non-identifier string emptied;
    returns (message, [(field path, reason)])."""
    hits: list[tuple[str, str]] = []

    def walk(x, path: str):
        if isinstance(x, str):
            leaf = path.rsplit(".", 1)[-1].split("[")[0]
            if x == "":
                return x
            if leaf in FREE_TEXT_FIELDS:
                hits.append((path, "free text"))
                return ""
            if secrets is not None and secrets.search(x):
                hits.append((path, "contains a name from the key file"))
                return ""
            if not _IDENT.match(x):
                hits.append((path, "not an identifier (free text or a path?)"))
                return ""
            return x
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            ch = {}
            for f in dataclasses.fields(x):
                if f.name.startswith("__"):
                    continue
                old = getattr(x, f.name)
                new = walk(old, f"{path}.{f.name}" if path else f.name)
                if new is not old:
                    ch[f.name] = new
            return dataclasses.replace(x, **ch) if ch else x
        if isinstance(x, list):
            new = [walk(y, f"{path}[]") for y in x]
            return new if any(a is not b for a, b in zip(new, x, strict=True)) else x
        return x

    return walk(msg, ""), hits


def strings_of(msg) -> list[tuple[str, str]]:
    """Every (field path, string) in a decoded message (for verify)."""
    out: list[tuple[str, str]] = []

    def walk(x, path: str) -> None:
        if isinstance(x, str):
            out.append((path, x))
        elif dataclasses.is_dataclass(x) and not isinstance(x, type):
            for f in dataclasses.fields(x):
                if not f.name.startswith("__"):
                    walk(getattr(x, f.name), f"{path}.{f.name}" if path else f.name)
        elif isinstance(x, list):
            for y in x:
                walk(y, f"{path}[]")

    walk(msg, "")
    return out


# ------------------------------------------------------------------ side files

_CAL_KEEP = {
    "kinlab_calibration": None,
    "image_width": None,
    "image_height": None,
    "camera_name": "code",
    "camera_matrix": None,
    "distortion_model": "code",
    "distortion_coefficients": None,
    "rectification_matrix": None,
    "projection_matrix": None,
    "software_version": "version",
    "date": "iso",
    "board_id": "code",
    "method": "code",
    "T_world_camera": None,
    "T_camera_world": None,
    "kinect_latency": "numeric",
    "residuals": "numeric",
}


def _numeric_tree(x) -> bool:
    if isinstance(x, dict):
        return all(isinstance(k, str) and _IDENT.match(k) and _numeric_tree(v) for k, v in x.items())
    if isinstance(x, list):
        return all(_numeric_tree(v) for v in x)
    if isinstance(x, str):
        return bool(_CODE.match(x))
    return x is None or isinstance(x, (bool, int, float))


def clean_calibration(file: str, d: dict, secrets: re.Pattern | None) -> tuple[dict, list[Change]]:
    """The publishable part of a calibration.yaml: camera model, T_world_camera, residual figures."""
    out: dict = {}
    changes: list[Change] = []
    for k, v in d.items():
        kind = _CAL_KEEP.get(k, "absent") if k in _CAL_KEEP else "absent"
        ok = kind != "absent"
        if ok and kind in ("code", "version", "iso"):
            rule = {"code": CODE, "version": VERSION, "iso": ISO}[kind]
            ok = isinstance(v, (str, int, float)) and rule(str(v))
        elif ok:
            ok = _numeric_tree(v)
        if ok and secrets is not None and secrets.search(json.dumps(v, default=str)):
            ok = False
        if ok:
            out[k] = v
        else:
            why = _reason("calibration", k) if kind == "absent" else "value not of the field's form"
            changes.append(Change(file, "calibration", k, "removed", why))
    return out, changes


def bones_only(file: str, d: dict) -> tuple[dict, list[Change]]:
    """A subject.yaml reduced to its body measures (mm): bone lengths and the depth-suppression values
    (the tracker's body model reads both: ``tracker.skeleton.BodyDims.from_yaml``); no subject id, no
    sources, no spreads or counts, no notes."""
    out: dict = {"kinlab_subject": 1, "units": "mm", "joints": [str(j) for j in d.get("joints") or []]}
    for group, key in (("bones", "length"), ("depth_suppression", "value")):
        g = {}
        for name, b in (d.get(group) or {}).items():
            v = b.get(key) if isinstance(b, dict) else None
            if isinstance(v, (int, float)) and math.isfinite(v) and _IDENT.match(str(name).replace("-", "_")):
                g[str(name)] = {key: float(v)}
        out[group] = g
    changes = [
        Change(file, "subject", k, "removed", "only bone lengths and depth suppression are published")
        for k in d
        if k not in ("kinlab_subject", "units", "joints", "bones", "depth_suppression")
    ]
    changes.append(Change(file, "subject", "bones.*.spread, .n, notes", "removed", "only the values are published"))
    return out, changes
