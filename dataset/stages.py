"""The stages a batch runs on a session, their inputs and outputs, and their provenance records.

Each stage is the same public function the one-session CLI calls (``kinlab postproc`` →
:func:`postproc.groundtruth.run`, ``kinlab track`` → :func:`tracker.track_session.run`); nothing
here copies a stage. After a stage finished, :func:`run_stage` writes its provenance record
``SESSION/.kinlab/<stage>.json`` (software version, the calibration used, every input's and
output's size, mtime and sha256, the equivalent CLI command), written to a temporary name and
renamed. A stage counts as done only if its record exists and still matches the files: a stage
killed at any point leaves no record (the old one is removed before the stage starts), so it is
redone. The catalog (kinlab.sqlite) only indexes these records; deleting it loses nothing.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from capture import sessionfiles as sf
from dataset.fileinfo import FileSig, signature

STAGES = ("postproc", "track")
RECORD_DIR = ".kinlab"
REPORT = sf.REPORT_DIR

#: outputs each stage must leave (relative to the session folder), then those it may leave
OUTPUTS = {
    "postproc": ((sf.GROUNDTRUTH, sf.SUBJECT, f"{REPORT}/quality.json"), (f"{REPORT}/marker_availability.png",)),
    "track": (
        (sf.TRACKING, f"{REPORT}/metrics.json"),
        (f"{REPORT}/jae.png", f"{REPORT}/ae.png", f"{REPORT}/overlay.mp4", f"{REPORT}/overlay_last.png"),
    ),
}
PRIMARY = {"postproc": sf.GROUNDTRUTH, "track": sf.TRACKING}
DEPENDS = {"postproc": None, "track": "postproc"}


def version() -> str:
    from capture.version import version as v

    return v()


@dataclass(frozen=True)
class StageTask:
    """One stage of one session, as sent to a worker. root: absolute dataset root; session: folder
    relative to it; calibration: relative path of the assigned calibration.yaml; inputs: name →
    FileSig dict as planned; video: track writes report/overlay.mp4 (as ``kinlab track``)."""

    root: str
    session: str
    stage: str
    calibration: str
    inputs: dict = field(default_factory=dict)
    video: bool = True
    version: str = ""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> StageTask:
        return cls(**d)


@dataclass(frozen=True)
class StageResult:
    """What a worker returns. status: 'done', 'failed' or 'skipped' (already done: by another run, or before a worker died).
    kind (failed): 'input' (the stage rejected its input: the room's own error), 'disk_full', 'crash'."""

    session: str
    stage: str
    status: str
    message: str = ""
    kind: str = ""
    frames: int = 0
    wall_s: float = 0.0
    stage_s: float = 0.0
    cpu_s: float = 0.0  # CPU time (user + system) of this worker process inside the stage function
    host: str = ""
    pid: int = 0

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> StageResult:
        return cls(**d)


def record_path(sdir: Path, stage: str, suffix: str = "") -> Path:
    return Path(sdir) / RECORD_DIR / f"{stage}{suffix}.json"


def read_record(sdir: Path, stage: str, suffix: str = "") -> dict | None:
    p = record_path(sdir, stage, suffix)
    try:
        d = json.loads(p.read_text())
    except (FileNotFoundError, NotADirectoryError):
        return None
    except (OSError, ValueError):
        return {"corrupt": True}
    return d if isinstance(d, dict) else {"corrupt": True}


def write_json_atomic(path: Path, doc: dict, durable: bool = True) -> None:
    """``path`` holds ``doc`` completely or not at all (temporary name, fsync, rename). durable=False
    skips the fsync: for a marker that only says what runs now (``<stage>.running.json``, which no
    decision reads), so after a power cut it may be missing or empty."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as fh:
            fh.write(json.dumps(doc, indent=1, allow_nan=False, default=str))
            fh.flush()
            if durable:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def stage_inputs(root: Path, session: str, stage: str, calibration: str) -> dict[str, Path]:
    """Input name → path. Raises the capture room's MocapFileError if the MOCAP export is missing/ambiguous."""
    sdir = Path(root) / session
    ins = {sf.CAPTURE: sdir / sf.CAPTURE, "calibration": Path(root) / calibration}
    if stage == "postproc":
        from capture.mocapfile.lookup import find_session_mocap

        m = find_session_mocap(sdir)
        ins[m.name] = m
    else:
        ins[sf.GROUNDTRUTH] = sdir / sf.GROUNDTRUTH
        ins[sf.SUBJECT] = sdir / sf.SUBJECT
    return ins


def command(root: Path, session: str, stage: str, calibration: str, video: bool = True) -> list[str]:
    """The one-session CLI command that does what this stage does (``--force`` aside)."""
    sdir, cal = str(Path(root) / session), str(Path(root) / calibration)
    if stage == "postproc":
        return ["postproc", sdir, "--calibration", cal]
    return ["track", sdir, "--calibration", cal] + ([] if video else ["--no-video"])


def _call_stage(task: StageTask) -> tuple[int, dict]:
    """Run the stage's public function; (frames, summary)."""
    sdir = Path(task.root) / task.session
    cal = Path(task.root) / task.calibration
    if task.stage == "postproc":
        from postproc.groundtruth import Options, run

        rep = run(sdir, Options(calibration=cal, force=True, progress=False))
        q = rep.get("quality", {})
        ref = rep.get("refinement") or {}
        return int(rep["kinect"]["frames"]), {
            "quality_score": q.get("score"),
            "percent_measured": q.get("percent_measured"),
            "percent_filled": q.get("percent_filled"),
            "refinement_applied": ref.get("applied"),
            "warnings": len(rep.get("warnings", [])),
        }
    if task.stage == "track":
        from tracker import track_session

        doc = track_session.run(sdir, calibration=cal, progress=False, force=True, video=task.video)
        keep = ("oae", "oae_std", "within_10cm", "oae_still", "oae_still_moving", "fps", "n_scored")
        return int(doc["frames"]), {k: doc.get(k) for k in keep if k in doc}
    raise ValueError(f"unknown stage {task.stage!r}")


def _disk_full(exc: BaseException) -> bool:
    e: BaseException | None = exc
    while e is not None:
        if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            return True
        if type(e).__name__ == "DiskFullError":  # capture.errors: the session writer's own
            return True
        e = e.__cause__ or e.__context__
    return False


def _room_error(exc: BaseException) -> bool:
    import importlib

    for mod, cls in (
        ("capture.errors", "CaptureError"),
        ("calibration.errors", "CalibrationError"),
        ("postproc.errors", "PostprocError"),
        ("tracker.errors", "TrackerError"),
        ("dataset.errors", "DatasetError"),
    ):
        try:
            if isinstance(exc, getattr(importlib.import_module(mod), cls)):
                return True
        except (ImportError, AttributeError):
            continue
    return False


def outputs_sigs(sdir: Path, stage: str) -> dict[str, dict]:
    req, opt = OUTPUTS[stage]
    out = {}
    for name in req + opt:
        s = signature(Path(sdir) / name)
        if s is not None:
            out[name] = s.to_dict()
    return out


def run_stage(task: StageTask) -> StageResult:
    """Run one stage of one session (in a Dask worker or in-process) and write its record.

    BLAS/OpenMP pools are limited to one thread (threadpoolctl) — a worker is one core. A lock
    file in SESSION/.kinlab keeps two runs from working on one session at once.
    """
    import fcntl

    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    sdir = Path(task.root) / task.session
    host, pid = socket.gethostname(), os.getpid()
    base: dict[str, Any] = dict(session=task.session, stage=task.stage, host=host, pid=pid)
    try:
        (sdir / RECORD_DIR).mkdir(exist_ok=True)
        lock = open(sdir / RECORD_DIR / "lock", "a")
    except OSError as exc:
        kind = "disk_full" if _disk_full(exc) else "crash"
        return StageResult(status="failed", kind=kind, message=f"{sdir / RECORD_DIR}: {exc}", **base)
    with lock, threadpool_limits(limits=1):
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            sigs = _input_sigs(task)
        except Exception as exc:  # noqa: BLE001 - an input vanished or became ambiguous since the plan
            return StageResult(status="failed", kind="input", message=str(exc), **base)
        rec = read_record(sdir, task.stage)
        if (
            rec
            and not rec.get("corrupt")
            and rec.get("inputs") == sigs
            and rec.get("version") == task.version
            and rec.get("calibration") == task.calibration
            and _outputs_match(sdir, task.stage, rec) is None
        ):
            return StageResult(
                status="skipped", message="already done: its record matches its inputs and outputs", **base
            )
        started = time.time()
        try:
            for suffix in ("", ".failed"):
                try:
                    record_path(sdir, task.stage, suffix).unlink()
                except FileNotFoundError:
                    pass
            write_json_atomic(
                record_path(sdir, task.stage, ".running"), {"host": host, "pid": pid, "started": started}, durable=False
            )
            ts, tc = time.perf_counter(), time.process_time()
            frames, summary = _call_stage(task)
            stage_s, cpu_s = time.perf_counter() - ts, time.process_time() - tc
            doc: dict[str, Any] = {
                "stage": task.stage,
                "version": task.version,
                "calibration": task.calibration,
                "inputs": sigs,
                "outputs": outputs_sigs(sdir, task.stage),
                "command": "kinlab "
                + " ".join(command(Path(task.root), task.session, task.stage, task.calibration, task.video)),
                "options": {"video": task.video} if task.stage == "track" else {},
                "started": started,
                "finished": time.time(),
                "stage_s": round(stage_s, 3),
                "cpu_s": round(cpu_s, 3),
                "frames": frames,
                "host": host,
                "pid": pid,
                "summary": _finite(summary),
            }
            missing = [n for n in OUTPUTS[task.stage][0] if n not in doc["outputs"]]
            if missing:
                raise RuntimeError(f"{task.stage} finished without writing {', '.join(missing)} in {sdir}")
            write_json_atomic(record_path(sdir, task.stage), doc)
            return StageResult(
                status="done", frames=frames, wall_s=time.perf_counter() - t0, stage_s=stage_s, cpu_s=cpu_s, **base
            )
        except Exception as exc:  # noqa: BLE001 - every failure is reported per session, never stops the batch
            if _disk_full(exc):
                kind, msg = "disk_full", f"disk full while writing {task.stage} outputs in {sdir}: {exc}"
            elif _room_error(exc):
                kind, msg = "input", str(exc)
            else:
                kind = "crash"
                msg = f"{type(exc).__name__}: {exc}\n" + "".join(traceback.format_exception(exc)[-6:])
            try:
                write_json_atomic(
                    record_path(sdir, task.stage, ".failed"),
                    {
                        "kind": kind,
                        "message": msg,
                        "inputs": sigs,
                        "version": task.version,
                        "calibration": task.calibration,
                        "time": time.time(),
                        "host": host,
                        "pid": pid,
                    },
                )
            except OSError:
                pass
            return StageResult(status="failed", kind=kind, message=msg, wall_s=time.perf_counter() - t0, **base)
        finally:
            try:
                record_path(sdir, task.stage, ".running").unlink()
            except OSError:
                pass


def chained_inputs(task: StageTask, prev: StageTask) -> StageTask:
    """``task`` with the signatures of the inputs ``prev`` (the stage before it, same session) just
    recorded — its inputs and its outputs — added where the plan had none: a file whose size and
    mtime still match its record is then not hashed again (:func:`_input_sigs`)."""
    rec = read_record(Path(prev.root) / prev.session, prev.stage)
    if not rec or rec.get("corrupt"):
        return task
    known = {**(rec.get("inputs") or {}), **(rec.get("outputs") or {})}
    add = {k: v for k, v in known.items() if k not in task.inputs and isinstance(v, dict)}
    return replace(task, inputs={**task.inputs, **add}) if add else task


def _input_sigs(task: StageTask) -> dict[str, dict]:
    """Signatures of the stage's inputs now (sha256 reused from the plan where size and mtime match)."""
    out = {}
    for name, p in stage_inputs(Path(task.root), task.session, task.stage, task.calibration).items():
        known = FileSig.from_dict(task.inputs[name]) if name in task.inputs else None
        s = signature(p, known=known)
        if s is None:
            from dataset.errors import DatasetError

            raise DatasetError(f"input {p} missing; run the earlier stage first")
        out[name] = s.to_dict()
    return out


def _finite(d: dict) -> dict:
    import math

    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def _outputs_match(sdir: Path, stage: str, rec: dict, cache: Callable | None = None) -> str | None:
    """None if every output the record lists is still as written, else why not."""
    outs = rec.get("outputs") or {}
    for name in OUTPUTS[stage][0]:
        if name not in outs:
            return f"{name} not in its record"
    for name, d in outs.items():
        p = Path(sdir) / name
        known = FileSig.from_dict(d)
        s = signature(p, known=known)
        if s is None:
            return f"{name} missing"
        if s.sha256 != known.sha256:
            return f"{name} modified after {stage} wrote it"
    return None


@dataclass(frozen=True)
class StageState:
    """state: 'done', 'todo', 'failed' (failed before on these very inputs; not retried unless asked),
    'blocked' (cannot run: reason says what to do). inputs: name → FileSig dict (todo only)."""

    state: str
    reason: str
    inputs: dict = field(default_factory=dict)


def evaluate(
    root: Path,
    session: str,
    stage: str,
    calibration: str,
    upstream: StageState | None,
    cache: Callable[[str], FileSig | None] | None = None,
    ver: str | None = None,
) -> StageState:
    """Is ``stage`` of ``session`` done and current, and if not, why (module docstring)."""
    ver = ver or version()
    sdir = Path(root) / session
    prim = PRIMARY[stage]
    if upstream is not None and upstream.state in ("blocked", "failed"):
        return StageState("blocked", f"waits for {DEPENDS[stage]} ({upstream.state})")
    try:
        ins = stage_inputs(root, session, stage, calibration)
    except Exception as exc:  # noqa: BLE001 - the capture room's MocapFileError names folder and fix
        return StageState("blocked", str(exc))
    rec = read_record(sdir, stage)
    upstream_todo = upstream is not None and upstream.state == "todo"
    sigs: dict[str, dict] = {}
    changed = []
    for name, p in ins.items():
        if upstream_todo and name in (sf.GROUNDTRUTH, sf.SUBJECT):
            continue
        known = None
        if rec and not rec.get("corrupt") and name in (rec.get("inputs") or {}):
            known = FileSig.from_dict(rec["inputs"][name])
        s = signature(p, known=known, cache=cache if known is None else None)
        if s is None:
            if upstream_todo:
                continue
            return StageState("blocked", f"input {p} missing")
        sigs[name] = s.to_dict()
        if known is not None and known.sha256 != s.sha256:
            changed.append((name, p, known))
    if upstream_todo:
        return StageState("todo", f"{DEPENDS[stage]} is to be (re)done first", sigs)
    failed = read_record(sdir, stage, ".failed")
    if (
        failed
        and not failed.get("corrupt")
        and failed.get("kind") == "input"
        and failed.get("inputs") == sigs
        and failed.get("version") == ver
        and failed.get("calibration") == calibration
    ):
        return StageState("failed", str(failed.get("message", "")), sigs)
    if rec is None:
        if (sdir / prim).exists():
            return StageState(
                "todo",
                f"{prim} has no provenance record (made outside `kinlab dataset run`, or the "
                "run was killed before it finished)",
                sigs,
            )
        why = (
            "failed before: " + str(failed.get("message", ""))[:200]
            if failed and not failed.get("corrupt")
            else f"no {prim}"
        )
        return StageState("todo", why, sigs)
    if rec.get("corrupt"):
        return StageState("todo", f"{record_path(sdir, stage)} is unreadable", sigs)
    if rec.get("version") != ver:
        return StageState("todo", f"{prim} made by kinlab {rec.get('version')}, this is {ver}", sigs)
    if rec.get("calibration") != calibration:
        return StageState("todo", f"{prim} made with {rec.get('calibration')}, now assigned {calibration}", sigs)
    if changed:
        name, p, known = changed[0]
        label = sf.CALIBRATION_YAML if name == "calibration" else name
        out = (rec.get("outputs") or {}).get(prim)
        older = out is not None and os.stat(p).st_mtime_ns > int(out["mtime_ns"])
        return StageState(
            "todo",
            f"{prim} {'older than' if older else 'made before a change of'} {label} "
            f"({label} changed since: sha256 differs)",
            sigs,
        )
    if set(rec.get("inputs") or {}) != set(sigs):
        return StageState(
            "todo", f"{prim}'s inputs differ ({', '.join(sorted(set(sigs) ^ set(rec.get('inputs') or {})))})", sigs
        )
    bad = _outputs_match(sdir, stage, rec)
    if bad:
        return StageState("todo", bad, sigs)
    return StageState("done", "", sigs)
