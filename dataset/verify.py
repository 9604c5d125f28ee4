"""``kinlab dataset verify OUT``: is a release complete, intact and de-identified? (docs/publishing.md)

Checks, each problem named with its file (and frame):

1. ``SHA256SUMS``: every listed file exists and matches; no unlisted file; no unfinished export
   (``.kinlab-export/`` left by an interrupted ``kinlab dataset export``);
2. every trial's MCAP files open with their index and every message decodes (a half-written file
   has no summary: it is reported, not silently streamed);
3. no metadata key on the deny list (:data:`dataset.deident.DENY_KEYS`), no free-text message field
   filled, and — with ``--key`` — no name from the lab's key file in any metadata record, message
   string, or text file of the release;
4. every published colour frame has a head position (ground truth, else tracking) and, where the
   head is in view, its head box (:func:`dataset.faceblur.head_box`, recomputed from the release's
   own calibration and joints) is blurred (:func:`dataset.faceblur.is_blurred`).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from capture import topics
from capture.sessionfiles import CALIBRATION_YAML, CAPTURE, GROUNDTRUTH, SUBJECT, TRACKING
from dataset import faceblur
from dataset.deident import DENY_KEYS, FREE_TEXT_FIELDS, secret_re, strings_of
from dataset.errors import VerifyError
from dataset.export import REPORT, STATE_DIR, SUMS, sha256

TEXT_FILES = ("README.md", "trials.csv", "trials.json", REPORT, "LICENCE")


def _sums(out: Path, problems: list[str]) -> set[str]:
    listed: dict[str, str] = {}
    for i, line in enumerate((out / SUMS).read_text().splitlines(), 1):
        if not line.strip():
            continue
        m = re.match(r"^([0-9a-f]{64})  (.+)$", line)
        if not m:
            problems.append(f"{out / SUMS} line {i}: not `SHA256  PATH`")
            continue
        listed[m.group(2)] = m.group(1)
    for rel, h in sorted(listed.items()):
        p = out / rel
        if not p.is_file():
            problems.append(f"{p}: listed in {SUMS} but missing")
        elif sha256(p) != h:
            problems.append(f"{p}: checksum mismatch (the file changed or was damaged since the export)")
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out).as_posix()
        if p.is_file() and rel != SUMS and rel not in listed and not rel.startswith(STATE_DIR + "/"):
            problems.append(f"{p}: not listed in {SUMS} (added after the export?)")
    return set(listed)


def _check_names(where: str, text: str, secrets, problems: list[str]) -> None:
    if secrets is not None:
        m = secrets.search(text)
        if m:
            problems.append(f"{where}: contains {m.group(0)!r}, a name from the key file")


def _check_mcap(p: Path, secrets, problems: list[str], colour_check) -> None:
    from capture.images import image_array
    from capture.sessionreader import SessionReader

    try:
        r = SessionReader(p)
    except Exception as exc:  # noqa: BLE001 - the session room's message names the file
        problems.append(f"{p}: does not open ({exc})")
        return
    with r:
        if r.recovered:
            problems.append(
                f"{p}: has no index/summary (half-written: the export was interrupted or the file truncated); "
                "export again"
            )
            return
        try:
            for name, rec in r.metadata.items():
                for k, v in rec.items():
                    if DENY_KEYS.search(k):
                        problems.append(f"{p}: metadata {name}.{k} is on the deny list")
                    _check_names(f"{p}: metadata {name}.{k}", f"{k} {v}", secrets, problems)
            exp = r.metadata.get("export", {})
            if "colour_frames_published" in exp:
                n = sum(r.topics[t].count for t in (topics.COLOR, topics.BG_COLOR) if t in r.topics)
                if str(n) != exp["colour_frames_published"]:
                    problems.append(
                        f"{p}: {n} colour frames, the export wrote {exp['colour_frames_published']} (frames lost or added)"
                    )
            if r.attachments():
                problems.append(f"{p}: has attachments (a release publishes none)")
            free_hits: dict[str, int] = {}
            for m in r.iter_messages():
                if m.typename == "sensor_msgs/msg/Image" and colour_check is not None and "color" in m.topic:
                    colour_check(m, image_array(m.msg))
                for path, s in strings_of(m.msg):
                    if not s:
                        continue
                    leaf = path.rsplit(".", 1)[-1].split("[")[0]
                    if leaf in FREE_TEXT_FIELDS:
                        free_hits[f"{m.topic} {path}"] = free_hits.get(f"{m.topic} {path}", 0) + 1
                    if secrets is not None and secrets.search(s):
                        problems.append(f"{p}: {m.topic} {path} (frame {m.sequence}) holds a name from the key file")
            for k, n in sorted(free_hits.items()):
                problems.append(f"{p}: free-text field {k} filled in {n} message(s)")
        except Exception as exc:  # noqa: BLE001 - damage: named with the file and where
            problems.append(f"{p}: cannot be decoded ({str(exc)[:300]})")


class _ColourCheck:
    def __init__(self, tdir: Path, problems: list[str], allow_faces: bool) -> None:
        from dataset.heads import read_track

        self.tdir, self.problems, self.allow_faces = tdir, problems, allow_faces
        self.cam = None
        if (tdir / CALIBRATION_YAML).is_file():
            import yaml

            from calibration.calibfile import calibration_from_dict

            try:
                self.cam = calibration_from_dict(
                    yaml.safe_load((tdir / CALIBRATION_YAML).read_text()), str(tdir / CALIBRATION_YAML)
                ).camera
            except Exception as exc:  # noqa: BLE001
                problems.append(f"{tdir / CALIBRATION_YAML}: unusable ({str(exc)[:200]})")
        self.tracks = []
        for name, src in ((GROUNDTRUTH, "groundtruth"), (TRACKING, "tracking")):
            try:
                t = read_track(tdir / name, src)
            except Exception:  # noqa: BLE001 - a damaged file: _check_mcap reports it
                continue
            if t is not None:
                self.tracks.append(t)
        self.radius = {t.source: faceblur.head_radius_m(t.H, t.N) for t in self.tracks}
        self.frames = self.checked = self.unblurred = 0

    def __call__(self, m, img) -> None:
        from capture import msgs
        from dataset.heads import head_for

        self.frames += 1
        if self.allow_faces:
            return
        where = f"{self.tdir / CAPTURE}: colour frame {m.sequence} ({m.topic})"
        if self.cam is None:
            self.problems.append(f"{where}: published without a calibration (the head cannot be placed)")
            return
        hit = head_for(self.tracks, msgs.time_ns(m.msg.header.stamp))
        if hit is None:
            self.problems.append(f"{where}: published without a head position (ground truth and tracking have none)")
            return
        H, tr = hit
        h, w = img.shape[:2]
        box = faceblur.head_box(H, self.radius[tr.source], faceblur.MARGIN[tr.source], self.cam.K, self.cam.D, w, h)
        if box is None or box.empty:
            return
        self.checked += 1
        if not faceblur.is_blurred(img, box):
            self.unblurred += 1
            self.problems.append(f"{where}: the head box {box.to_list()} is not blurred")


def verify(out: Path, key: Path | None = None, allow_faces: bool = False, progress: bool = False) -> dict:
    """{'problems': [...], 'warnings': [...], 'trials': n, 'colour_frames': n, 'head_boxes_checked': n}."""
    from dataset.keyfile import load_key

    out = Path(out)
    if not out.is_dir():
        raise VerifyError(f"{out}: no such folder (give a release made by `kinlab dataset export`)")
    if not (out / SUMS).is_file() or not (out / "trials.json").is_file():
        if (out / STATE_DIR).is_dir():
            return {
                "problems": [
                    f"{out}: an unfinished export ({STATE_DIR}/ is there, no {SUMS}); run the same "
                    "`kinlab dataset export` again to resume it"
                ],
                "warnings": [],
                "trials": 0,
                "colour_frames": 0,
                "head_boxes_checked": 0,
            }
        raise VerifyError(f"{out}: no {SUMS} or trials.json; not a release made by `kinlab dataset export`")
    problems: list[str] = []
    warnings: list[str] = []
    if (out / STATE_DIR).exists():
        problems.append(f"{out / STATE_DIR}: left by an unfinished export; run the export again to finish it")
    secrets = None
    if key is not None:
        secrets = secret_re(load_key(Path(key)).secret_names())
    else:
        warnings.append("no --key given: names from the lab's key file were not looked for")
    _sums(out, problems)
    for n in TEXT_FILES:
        if (out / n).is_file():
            _check_names(str(out / n), (out / n).read_text(errors="replace"), secrets, problems)
    if "No licence was chosen" in (
        (out / "LICENCE").read_text(errors="replace") if (out / "LICENCE").is_file() else ""
    ):
        warnings.append(f"{out / 'LICENCE'}: no licence chosen (export with --licence FILE)")
    try:
        trials = json.loads((out / "trials.json").read_text())
    except ValueError as exc:
        problems.append(f"{out / 'trials.json'}: not valid JSON ({exc})")
        trials = []
    colour_frames = checked = 0
    bar = None
    if progress and trials:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from dataset.status import console

        bar = Progress(
            TextColumn("verify {task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            console=console(stderr=True),
            transient=True,
        )
        bar.start()
        task = bar.add_task("trials", total=len(trials))
    try:
        for t in trials:
            colour_frames, checked = _verify_trial(out, t, secrets, allow_faces, problems, colour_frames, checked)
            if bar is not None:
                bar.update(task, advance=1, description=str(t.get("trial", "")))
    finally:
        if bar is not None:
            bar.stop()
    return {
        "problems": problems,
        "warnings": warnings,
        "trials": len(trials),
        "colour_frames": colour_frames,
        "head_boxes_checked": checked,
    }


def _verify_trial(
    out: Path, t: dict, secrets, allow_faces: bool, problems: list[str], colour_frames: int, checked: int
) -> tuple[int, int]:
    """Check one trial folder of the release; returns the updated (colour frames, head boxes checked)."""
    import yaml

    tdir = out / str(t.get("trial", ""))
    if not tdir.is_dir():
        problems.append(f"{tdir}: listed in trials.json but missing")
        return colour_frames, checked
    for n in (CALIBRATION_YAML, SUBJECT, "mocap.trc"):
        if not (tdir / n).is_file():
            continue
        text = (tdir / n).read_text(errors="replace")
        _check_names(str(tdir / n), text, secrets, problems)
        if n == "mocap.trc":
            continue
        try:
            d = yaml.safe_load(text)
        except yaml.YAMLError:
            problems.append(f"{tdir / n}: not valid YAML")
            continue
        for k in d if isinstance(d, dict) else {}:
            if DENY_KEYS.search(str(k)):
                problems.append(f"{tdir / n}: key {k!r} is on the deny list")
    if not (tdir / CAPTURE).is_file():
        problems.append(f"{tdir / CAPTURE}: missing")
    cc = _ColourCheck(tdir, problems, allow_faces)
    for n in (CAPTURE, GROUNDTRUTH, TRACKING):
        if (tdir / n).is_file():
            _check_mcap(tdir / n, secrets, problems, cc if n == CAPTURE else None)
    colour_frames += cc.frames
    checked += cc.checked
    return colour_frames, checked
