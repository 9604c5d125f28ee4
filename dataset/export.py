"""``kinlab dataset export ROOT OUT``: a de-identified, verifiable release of a dataset (docs/publishing.md).

OUT gets one folder per published trial, named by pseudonym, motion and trial (``P031_M02_T1/``),
holding ``capture.mcap`` (depth unchanged; colour with faces blurred, or dropped), ``groundtruth.mcap``,
``tracking.mcap`` (where present), ``calibration.yaml`` (the one the trial used: camera model,
T_world_camera, residual figures), ``subject.yaml`` (bone lengths and depth suppression only),
``mocap.trc`` (the MOCAP export with its file path removed; a C3D file is not published); at the
top ``README.md``, ``LICENCE``, ``trials.csv`` / ``trials.json`` (the index), ``export_report.json``
(every removed or rewritten field, every dropped colour frame and why) and ``SHA256SUMS``.

Atomic and resumable: state lives in ``OUT/.kinlab-export/`` (the options, the trials done); a trial
is written in ``OUT/.kinlab-export/work/`` and moved into place when complete, so an interrupted
export leaves no half-written trial under its real name, and running the same command again
resumes with the trials not done. The top-level files are written last, ``SHA256SUMS`` after all
others, then the state folder is removed. An OUT that exists and is not such an unfinished export
is refused; ``--force`` writes only into an *empty* existing folder.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from capture.sessionfiles import CALIBRATION_YAML, CAPTURE, GROUNDTRUTH, SUBJECT, TRACKING
from dataset import faceblur
from dataset.deident import Change, bones_only, clean_calibration, secret_re
from dataset.errors import ExportError

STATE_DIR = ".kinlab-export"
STATE_FILE = "state.json"
SUMS = "SHA256SUMS"
REPORT = "export_report.json"


@dataclass(frozen=True)
class ExportOptions:
    """select: 'best' (the selection of each subject × motion) or 'all'; colour: blur | drop | keep."""

    key: Path
    select: str = "best"
    colour: str = "blur"
    licence: Path | None = None
    force: bool = False
    add_to_key: bool = False
    face_model: Path | None = None
    progress: bool = True

    def fingerprint(self, root: Path) -> dict:
        return {
            "root": str(Path(root).resolve()),
            "select": self.select,
            "colour": self.colour,
            "licence": None if self.licence is None else str(Path(self.licence).resolve()),
            "face_model": None if self.face_model is None else str(self.face_model),
        }


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def sha256(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        for b in iter(lambda: fh.read(1 << 20), b""):
            h.update(b)
    return h.hexdigest()


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.part")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _check_out(out: Path, opt: ExportOptions) -> None:
    """Refuse an output folder that exists (unless it is an unfinished export, or empty with --force)."""
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out} exists and is not a folder; choose a new output folder")
    if (out / STATE_DIR / STATE_FILE).is_file() or not out.exists():
        return
    entries = sorted(os.listdir(out))
    if not opt.force:
        raise ExportError(
            f"{out} already exists; a release is written into a new folder (or, with --force, into an empty one)"
        )
    if entries:
        raise ExportError(
            f"--force writes only into an empty folder, and {out} holds {len(entries)} entr"
            f"{'y' if len(entries) == 1 else 'ies'} ({', '.join(entries[:5])}); choose a new folder"
        )


def _prepare_out(root: Path, out: Path, opt: ExportOptions) -> dict:
    """The state of an export into ``out``: a fresh one, or the unfinished one found there (resume)."""
    out = Path(out)
    st_path = out / STATE_DIR / STATE_FILE
    _check_out(out, opt)
    if st_path.is_file():
        st = json.loads(st_path.read_text())
        if st.get("options") != opt.fingerprint(root):
            raise ExportError(
                f"{out} holds an unfinished export made with other options ({st.get('options')}); resume it with "
                "those, or export into a new folder"
            )
        _say(f"kinlab: resuming the unfinished export in {out} ({len(st.get('done', {}))} trial(s) already done)")
        shutil.rmtree(out / STATE_DIR / "work", ignore_errors=True)
        return st
    (out / STATE_DIR).mkdir(parents=True, exist_ok=True)
    st = {"options": opt.fingerprint(root), "done": {}, "started": time.time()}
    _write_atomic(st_path, json.dumps(st, indent=1).encode())
    return st


def _trials(root: Path, select: str, progress: bool) -> tuple[list[dict], list[dict]]:
    """(catalog rows of the trials to publish, [{'session', 'reason'}] of those left out)."""
    from dataset.catalog import scan

    res = scan(root, progress=False)
    rows = {p: r for p, r in res.sessions.items() if r["kind"] == "trial"}
    left = []
    if select == "best":
        from dataset.selection import select as do_select

        sel = do_select(root, progress=False)
        keep = {p["session"] for p in sel["picks"]}
        left += [{"session": e["session"], "reason": e["reason"]} for e in sel["excluded"]]
        left += [
            {"session": p, "reason": "not the selected trial of its subject × motion"} for p in rows if p not in keep
        ]
        rows = {p: r for p, r in rows.items() if p in keep}
    elif select != "all":
        raise ExportError(f"--select {select!r}: choose best (the selected trial of each subject × motion) or all")
    out = []
    for p, r in sorted(rows.items()):
        if r["problem"] and "claimed by" in r["problem"]:
            left.append({"session": p, "reason": r["problem"]})
            continue
        out.append(r)
    if not out:
        raise ExportError(f"{root}: no trial to export ({len(left)} left out); run `kinlab dataset status {root}`")
    return out, left


def trial_name(pseudonym: str, motion: str, trial: int) -> str:
    return f"{pseudonym}_{motion}_T{int(trial)}"


def _clean_trc(src: Path, dst: Path, secrets) -> list[Change]:
    """The TRC with its header's file path replaced by ``mocap.trc``; a marker label prefix holding a
    secret name (Vicon's ``Name:LFHD``) loses the prefix."""
    text = src.read_bytes().decode("utf-8", errors="replace")
    lines = text.split("\n")
    changes = []
    f = lines[0].split("\t")
    if len(f) >= 4 and f[3].strip():
        f[3] = "mocap.trc" + ("\r" if f[3].endswith("\r") else "")
        lines[0] = "\t".join(f)
        changes.append(Change(dst.parent.name + "/mocap.trc", "header", "file path", "rewritten", "file path"))
    for i in range(1, min(len(lines), 6)):
        if secrets is not None and secrets.search(lines[i]):
            lines[i] = "\t".join(c.split(":", 1)[-1] for c in lines[i].split("\t"))
            changes.append(
                Change(dst.parent.name + "/mocap.trc", f"header line {i + 1}", "labels", "rewritten", "name")
            )
    if secrets is not None and secrets.search("\n".join(lines[:6])):
        raise ExportError(f"{src}: its header holds a name from the key file that kinlab cannot remove; edit a copy")
    dst.write_bytes("\n".join(lines).encode())
    return changes


class _Colour:
    """The colour policy of one trial: blur the head box (and detector hits), drop frames without a head."""

    def __init__(self, policy: str, cam, tracks, detector, label: str) -> None:
        self.policy, self.cam, self.tracks, self.detector, self.label = policy, cam, tracks, detector, label
        self.radius = {t.source: faceblur.head_radius_m(t.H, t.N) for t in tracks}  # per source: each has its own neck
        self.stats: dict[str, Any] = {
            "colour_frames": 0,
            "published": 0,
            "blurred": 0,
            "head_out_of_view": 0,
            "dropped": {},
            "head_source": {},
            "detector_hits_outside_head_box": 0,
        }
        self.dropped_frames: list[dict] = []

    def _drop(self, m, why: str):
        self.stats["dropped"][why] = self.stats["dropped"].get(why, 0) + 1
        self.dropped_frames.append({"topic": m.topic, "frame": int(m.sequence), "reason": why})
        return None

    def __call__(self, topic: str, m, img: np.ndarray):
        from capture import msgs, topics

        self.stats["colour_frames"] += 1
        if self.policy == "drop":
            return self._drop(m, "colour not published (--colour drop)")
        if self.policy == "keep":
            self.stats["published"] += 1
            return img
        if topic == topics.BG_COLOR:
            return self._drop(m, "background clip: no head position is known for it")
        if self.cam is None:
            return self._drop(m, "no calibration: the head cannot be placed in the image")
        hit = None
        from dataset.heads import head_for

        hit = head_for(self.tracks, msgs.time_ns(m.msg.header.stamp))
        if hit is None:
            why = "no head position (neither ground truth nor tracking has the head)"
            if not self.tracks:
                why = "no head position (the trial has neither groundtruth.mcap nor tracking.mcap)"
            return self._drop(m, why)
        H, tr = hit
        h, w = img.shape[:2]
        box = faceblur.head_box(H, self.radius[tr.source], faceblur.MARGIN[tr.source], self.cam.K, self.cam.D, w, h)
        out = img.copy()
        self.stats["head_source"][tr.source] = self.stats["head_source"].get(tr.source, 0) + 1
        if box is None or box.empty:
            self.stats["head_out_of_view"] += 1
        else:
            faceblur.pixelate(out, box)
            self.stats["blurred"] += 1
        if self.detector is not None:
            for x, y, bw, bh in self.detector(img):
                fb = faceblur.expand(faceblur._grid_box(x, y, x + bw, y + bh, w, h), 0.25, w, h)
                inside = (
                    box is not None
                    and not box.empty
                    and (box.x0 <= x + bw / 2 < box.x1 and box.y0 <= y + bh / 2 < box.y1)
                )
                if not inside:
                    self.stats["detector_hits_outside_head_box"] += 1
                faceblur.pixelate(out, fb)
        self.stats["published"] += 1
        return out


def _export_trial(root: Path, row: dict, work: Path, name: str, key, secrets, opt, detector, prog) -> dict:
    from capture.mocapfile.lookup import find_session_mocap
    from dataset.heads import trial_tracks
    from dataset.mcapcopy import copy_session_file

    sdir = root / row["path"]
    work.mkdir(parents=True)
    changes: list[Change] = []
    files = []
    cam = None
    cal_note = ""
    if row.get("calibration"):
        import yaml

        from calibration.calibfile import calibration_from_dict

        cp = root / row["calibration"]
        try:
            d = yaml.safe_load(cp.read_text())
            cam = calibration_from_dict(d, str(cp)).camera
            clean, ch = clean_calibration(f"{name}/{CALIBRATION_YAML}", d, secrets)
            changes += ch
            (work / CALIBRATION_YAML).write_text(yaml.safe_dump(clean, sort_keys=False))
            files.append(CALIBRATION_YAML)
        except Exception as exc:  # noqa: BLE001 - the calibration room's message names the file
            cam, cal_note = None, "calibration unusable: colour not published"
            _say(f"kinlab: {row['path']}: {cal_note}: {str(exc).splitlines()[0][:300]}")
    else:
        cal_note = "no calibration assigned: colour not published"
        _say(f"kinlab: {row['path']}: {cal_note}" + (f" ({row['problem']})" if row.get("problem") else ""))
    tracks = trial_tracks(sdir)
    colour = _Colour(opt.colour, cam, tracks, detector, name)
    pseudo = key.pseudonym

    def export_meta() -> dict[str, dict[str, str]]:
        from capture.version import version

        st = colour.stats
        return {
            "export": {
                "kinlab_version": version(),
                "colour": opt.colour,
                "colour_frames_published": str(st["published"]),
                "colour_frames_dropped": str(sum(st["dropped"].values())),
                "blur_grid_px": str(faceblur.GRID),
            }
        }

    for fname in (CAPTURE, GROUNDTRUTH, TRACKING):
        if not (sdir / fname).is_file():
            continue
        tick = prog.tick if fname == CAPTURE else None
        changes += copy_session_file(
            sdir / fname,
            work / fname,
            f"{name}/{fname}",
            pseudo,
            secrets,
            colour=colour if fname == CAPTURE else None,
            final_metadata=export_meta if fname == CAPTURE else None,
            tick=tick,
        )
        files.append(fname)
    if (sdir / SUBJECT).is_file():
        import yaml

        d = yaml.safe_load((sdir / SUBJECT).read_text())
        clean, ch = bones_only(f"{name}/{SUBJECT}", d if isinstance(d, dict) else {})
        changes += ch
        (work / SUBJECT).write_text(yaml.safe_dump(clean, sort_keys=False))
        files.append(SUBJECT)
    mocap_note = ""
    try:
        mf = find_session_mocap(sdir)
        if mf.suffix.lower() == ".trc":
            changes += _clean_trc(mf, work / "mocap.trc", secrets)
            files.append("mocap.trc")
        else:
            mocap_note = f"{mf.name} not published (only TRC exports are de-identified)"
    except ExportError:
        raise
    except Exception:  # noqa: BLE001 - no MOCAP export: nothing to publish
        mocap_note = "no MOCAP export"
    return {
        "trial": name,
        "subject": pseudo(row["subject"]),
        "motion": row["motion"],
        "trial_number": int(row["trial"]),
        "files": files,
        "frames": row.get("depth_frames"),
        "duration_s": row.get("duration_s"),
        "oae_cm": row.get("oae"),
        "mocap_quality": row.get("mocap_quality"),
        "calibration": CALIBRATION_YAML if cam is not None else "",
        "calibration_note": cal_note,
        "mocap_note": mocap_note,
        "colour": colour.stats,
        "dropped_colour_frames": colour.dropped_frames,
        "changes": [c.to_dict() for c in changes],
    }


class _Prog:
    def __init__(self, on: bool, total: int) -> None:
        self.p = None
        if on:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeRemainingColumn,
            )

            from dataset.status import console

            self.p = Progress(
                TextColumn("export {task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("messages {task.fields[fps]:.0f}/s"),
                TimeRemainingColumn(),
                console=console(stderr=True),
                transient=True,
            )
            self.p.start()
            self.task = self.p.add_task("trials", total=total, fps=0.0)
        self.n, self.t0 = 0, time.perf_counter()

    def tick(self) -> None:
        self.n += 1
        if self.p is not None and self.n % 25 == 0:
            self.p.update(self.task, fps=self.n / max(time.perf_counter() - self.t0, 1e-6))

    def trial_done(self, name: str) -> None:
        if self.p is not None:
            self.p.update(self.task, advance=1, description=name)

    def stop(self) -> None:
        if self.p is not None:
            self.p.stop()


def export(
    root: Path,
    out: Path,
    opt: ExportOptions,
    rng: np.random.Generator | None = None,
    detector: Callable[[np.ndarray], list[tuple[float, float, float, float]]] | None = None,
) -> dict:
    """Write the release (module docstring); returns the export report (also ``OUT/export_report.json``).
    ``detector``: a face detector in place of OpenCV's (:func:`dataset.facedetect.load_detector`)."""
    from dataset.facedetect import load_detector
    from dataset.keyfile import extend_key, load_key
    from dataset.release_docs import index_csv, licence_text, readme_text

    root, out = Path(root).resolve(), Path(out)
    if not root.is_dir():
        raise ExportError(f"{root}: not a folder (give the dataset root)")
    if opt.colour not in ("blur", "drop", "keep"):
        raise ExportError(f"--colour {opt.colour!r}: choose blur (default), drop or keep")
    if opt.licence is not None and not Path(opt.licence).is_file():
        raise ExportError(f"--licence {opt.licence}: no such file (the licence text to publish, e.g. CC BY 4.0)")
    if root == out.resolve() or root in out.resolve().parents:
        raise ExportError(
            f"{out} lies inside the dataset root {root}: the next scan would take the release's trials for "
            "sessions; write the release outside the root"
        )
    kp = Path(opt.key).resolve()
    if kp == out.resolve() or out.resolve() in kp.parents:
        raise ExportError(f"--key {kp} lies inside the release folder {out}; the key must stay with the lab")
    _check_out(out, opt)
    if not (opt.add_to_key and not kp.is_file()):
        load_key(kp)  # a bad key fails before any work
    rows, left = _trials(root, opt.select, opt.progress)
    if not opt.add_to_key:
        key = load_key(kp)
    else:
        key = extend_key(kp, sorted({r["subject"] for r in rows}), rng or np.random.default_rng())
    for r in rows:
        key.pseudonym(r["subject"])  # every subject must have one before anything is written
    secrets = secret_re(key.secret_names())
    if opt.colour != "blur":
        detector, det_note = None, "colour not blurred"
    elif detector is not None:
        det_note = f"given by the caller ({getattr(detector, '__name__', 'detector')})"
    else:
        detector, det_note = load_detector(opt.face_model)
    st = _prepare_out(root, out, opt)
    work = out / STATE_DIR / "work"
    prog = _Prog(opt.progress, len(rows))
    t0 = time.perf_counter()
    try:
        for r in rows:
            name = trial_name(key.pseudonym(r["subject"]), r["motion"], r["trial"])
            if name in st["done"] and (out / name).is_dir():
                prog.trial_done(name)
                continue
            shutil.rmtree(out / name, ignore_errors=True)
            ts = time.perf_counter()
            doc = _export_trial(root, r, work / name, name, key, secrets, opt, detector, prog)
            doc["export_seconds"] = round(time.perf_counter() - ts, 3)
            os.replace(work / name, out / name)
            st["done"][name] = doc
            _write_atomic(out / STATE_DIR / STATE_FILE, json.dumps(st, indent=1).encode())
            prog.trial_done(name)
            _say(f"kinlab: {name}: {', '.join(doc['files'])} ({doc['export_seconds']:.1f} s)")
    finally:
        prog.stop()
    trials = [st["done"][n] for n in sorted(st["done"])]
    report = {
        "kinlab_release": 1,
        "colour": opt.colour,
        "face_detector": det_note,
        "blur": {
            "grid_px": faceblur.GRID,
            "head_radius_per_neck": faceblur.HEAD_RADIUS_PER_NECK,
            "margin": faceblur.MARGIN,
        },
        "trials": len(trials),
        "left_out": len(left),
        "per_trial": trials,
    }
    _write_atomic(out / REPORT, json.dumps(report, indent=1).encode())
    _write_atomic(out / "trials.json", json.dumps([_index_row(t) for t in trials], indent=1).encode())
    _write_atomic(out / "trials.csv", index_csv([_index_row(t) for t in trials]).encode())
    _write_atomic(out / "README.md", readme_text(trials, report).encode())
    lic = Path(opt.licence).read_bytes() if opt.licence is not None else licence_text().encode()
    _write_atomic(out / "LICENCE", lic)
    _write_sums(out)
    shutil.rmtree(out / STATE_DIR)
    report["seconds"] = round(time.perf_counter() - t0, 3)
    report["left_out_sessions"] = left  # console only: these name the lab's own session folders
    return report


def _index_row(t: dict) -> dict:
    c = t["colour"]
    return {
        "trial": t["trial"],
        "subject": t["subject"],
        "motion": t["motion"],
        "trial_number": t["trial_number"],
        "depth_frames": t["frames"],
        "duration_s": t["duration_s"],
        "colour_frames_published": c["published"],
        "colour_frames_dropped": sum(c["dropped"].values()),
        "groundtruth": GROUNDTRUTH in t["files"],
        "tracking": TRACKING in t["files"],
        "mocap": "mocap.trc" in t["files"],
        "oae_cm": t["oae_cm"],
        "mocap_quality": t["mocap_quality"],
    }


def _write_sums(out: Path) -> None:
    lines = []
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out).as_posix()
        if p.is_file() and rel != SUMS and not rel.startswith(STATE_DIR + "/"):
            lines.append(f"{sha256(p)}  {rel}\n")
    _write_atomic(out / SUMS, "".join(lines).encode())
