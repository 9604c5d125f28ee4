"""Simulated sessions: the virtual lab recorded through the real recorder and session writer.

``kinlab sim trial|calibration|dataset`` land here. A simulated trial directory
looks like a real one (ARCHITECTURE.md) plus the hidden ground truth, which
labsim writes into the ``truth`` sub-folder (read by tests and benchmarks only):

    S1_M02_T1/capture.mcap   recorded by capture.recorder from the ``sim`` device + ``sim`` MOCAP link
    S1_M02_T1/mocap.trc      the virtual MOCAP system's export (or mocap.c3d)

A simulated calibration run is a folder with two sessions — ``intrinsics/``
(the board waved before the camera) and ``extrinsics/`` (the board at K
placements in the MOCAP volume, with ``mocap.trc``) — and ``board.yaml``, the
board's definition as its maker would supply it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from capture.devices.sim import SimDevice, SimMocapLink, make_trial_world
from capture.errors import CaptureError
from capture.recorder import Recorder, RecordOptions, RecordResult
from capture.sessionfiles import CAPTURE as CAPTURE_FILE


@dataclass(frozen=True)
class SimRecord:
    """What one simulated recording produced."""

    session: Path
    capture: Path
    mocap: Path | None
    truth: Path
    result: RecordResult


def _prepare(out_dir: Path) -> None:
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise CaptureError(f"output {out_dir} is a file, not a folder: give a new session folder")
    if (out_dir / CAPTURE_FILE).exists():
        raise CaptureError(
            f"{out_dir} already holds a capture; kinlab never overwrites a recording: choose a new session folder"
        )
    out_dir.mkdir(parents=True, exist_ok=True)


def _record(
    device: SimDevice,
    out_dir: Path,
    link: SimMocapLink | None,
    *,
    background_s: float,
    session: dict[str, Any],
    compression: str,
    status: bool,
) -> RecordResult:
    opts = RecordOptions(
        seconds=None,
        background_s=background_s,
        compression=compression,
        status=status,
        session=tuple((k, str(v)) for k, v in session.items() if v not in (None, "")),
    )
    rec = Recorder(
        device,
        out_dir / CAPTURE_FILE,
        link=link,
        options=opts,
        device_spec=device.label,
        mocap_spec="sim" if link is not None else "none",
    )
    result = rec.run(handle_signals=True)
    if result.stop_reason not in ("device_end",):
        raise CaptureError(f"simulated recording {out_dir} stopped early ({result.stop_reason}: {result.stop_text})")
    return result


def simulate_trial(
    out_dir: str | Path,
    *,
    subject: str = "S1",
    motion: str = "M02",
    trial: int = 1,
    seed: int = 0,
    seconds: float | None = None,
    mocap_format: str = "trc",
    background_s: float = 1.0,
    compression: str = "zstd",
    status: bool = True,
    operator: str = "virtual-lab",
    world_options: dict[str, Any] | None = None,
) -> SimRecord:
    """Simulate and record one trial into ``out_dir`` (see module docstring)."""
    out_dir = Path(out_dir)
    if mocap_format not in ("trc", "c3d"):
        raise CaptureError(f"--mocap-format {mocap_format!r}: use trc or c3d")
    if background_s < 0:
        raise CaptureError(f"--background {background_s}: must be >= 0 seconds")
    _prepare(out_dir)
    # Two extra background frames: the recorder switches to the trial by host time,
    # the subject enters only after that (SimDevice keeps the room empty until then).
    world = make_trial_world(
        subject=subject,
        motion=motion,
        trial=trial,
        seed=seed,
        seconds=seconds,
        background=background_s + (2 / 30.0 if background_s > 0 else 0.0),
        **(world_options or {}),
    )
    warn = getattr(world.motion, "view_warning", None)
    msg = warn() if warn is not None else None
    if msg:
        print(f"kinlab: warning: {msg}", file=sys.stderr)
    dev = SimDevice(
        world, label=f"sim:subject={world.subject.name},motion={world.motion_name},trial={trial},seed={seed}"
    )
    link = SimMocapLink(world, dev)
    session = {"subject": world.subject.name, "motion": world.motion_name, "trial": trial, "operator": operator}
    result = _record(
        dev, out_dir, link, background_s=background_s, session=session, compression=compression, status=status
    )
    mocap = world.write_mocap(out_dir / f"mocap.{mocap_format}", mocap_format)
    truth = world.write_truth(out_dir / "truth")
    return SimRecord(out_dir, out_dir / CAPTURE_FILE, mocap, truth, result)


def simulate_calibration(
    out_dir: str | Path,
    *,
    seed: int = 0,
    placements: int = 4,
    views: int = 24,
    compression: str = "zstd",
    status: bool = True,
    world_options: dict[str, Any] | None = None,
) -> dict[str, SimRecord | Path]:
    """Simulate a calibration run: ``out_dir/intrinsics``, ``out_dir/extrinsics``, ``out_dir/board.yaml``."""
    from labsim.calibscene import CalibrationWorld
    from labsim.errors import LabsimError

    out_dir = Path(out_dir)
    if placements < 1:
        raise CaptureError(f"--placements {placements}: need at least 1 board placement")
    out: dict[str, SimRecord | Path] = {}
    for kind in ("intrinsics", "extrinsics"):
        sess = out_dir / kind
        _prepare(sess)
        try:
            opts = dict(world_options or {})
            if kind == "intrinsics":
                opts.setdefault("views", views)
            world = CalibrationWorld(kind=kind, seed=seed, placements=placements, **opts)
        except LabsimError as exc:
            raise CaptureError(f"virtual lab: {exc}") from None
        dev = SimDevice(world, label=f"sim:calibration={kind},seed={seed}")
        meta = {
            "motion": f"calibration-{kind}",
            "operator": "virtual-lab",
            "board_id": world.board.board_id if hasattr(world.board, "board_id") else "",
        }
        # the board run is recorded with the MOCAP link, like a trial: its sync events let calibration
        # measure the Kinect's stamp latency (calibration/latency.py)
        link = SimMocapLink(world, dev) if kind == "extrinsics" else None
        result = _record(dev, sess, link, background_s=0.0, session=meta, compression=compression, status=status)
        mocap = world.write_mocap(sess / "mocap.trc", "trc") if kind == "extrinsics" else None
        truth = world.write_truth(sess / "truth")
        out[kind] = SimRecord(sess, sess / CAPTURE_FILE, mocap, truth, result)
        if kind == "extrinsics":
            out["board"] = world.write_board_yaml(out_dir / "board.yaml")
    return out


def simulate_gesture(
    out_dir: str | Path,
    *,
    seed: int = 0,
    seconds: float = 4.0,
    compression: str = "zstd",
    status: bool = True,
    world_options: dict[str, Any] | None = None,
) -> SimRecord:
    """Simulate a sync gesture: the calibration board swept before the Kinect for ``seconds`` while the MOCAP
    system records it through the link (``out_dir/capture.mcap``, ``mocap.trc``, ``truth/``) — what a lab that
    calibrates rarely records at the start of a session day to measure the Kinect's stamp latency."""
    from labsim.calibscene import CalibrationWorld
    from labsim.errors import LabsimError

    out_dir = Path(out_dir)
    _prepare(out_dir)
    try:
        world = CalibrationWorld(kind="gesture", seed=seed, gesture_s=seconds, **dict(world_options or {}))
    except LabsimError as exc:
        raise CaptureError(f"virtual lab: {exc}") from None
    dev = SimDevice(world, label=f"sim:gesture,seed={seed}")
    meta = {"motion": "sync-gesture", "operator": "virtual-lab", "board_id": world.board.board_id}
    result = _record(
        dev, out_dir, SimMocapLink(world, dev), background_s=0.0, session=meta, compression=compression, status=status
    )
    mocap = world.write_mocap(out_dir / "mocap.trc", "trc")
    truth = world.write_truth(out_dir / "truth")
    world.write_board_yaml(out_dir / "board.yaml")
    return SimRecord(out_dir, out_dir / CAPTURE_FILE, mocap, truth, result)


def simulate_dataset(
    out_dir: str | Path,
    *,
    subjects: list[str],
    motions: list[str],
    trials: int = 3,
    seed: int = 0,
    seconds: float | None = None,
    mocap_format: str = "trc",
    background_s: float = 1.0,
    placements: int = 4,
    status: bool = True,
    progress: Callable[[str], None] | None = None,
) -> list[Path]:
    """A calibration run plus subjects × motions × trials trials, named ``S1_M02_T1`` etc."""
    out_dir = Path(out_dir)
    say = progress or (lambda s: print(s, file=sys.stderr))
    made: list[Path] = []
    calib = out_dir / "calibration"
    if not (calib / "extrinsics" / CAPTURE_FILE).exists():
        say(f"[sim dataset] calibration run -> {calib}")
        simulate_calibration(calib, seed=seed, placements=placements, status=status)
    made.append(calib)
    total = len(subjects) * len(motions) * trials
    k = 0
    for s in subjects:
        for m in motions:
            for t in range(1, trials + 1):
                k += 1
                name = f"{s}_{_motion_id(m)}_T{t}"
                sess = out_dir / name
                if (sess / CAPTURE_FILE).exists():
                    say(f"[sim dataset] {k}/{total} {name}: exists, kept")
                    made.append(sess)
                    continue
                say(f"[sim dataset] {k}/{total} {name}")
                simulate_trial(
                    sess,
                    subject=s,
                    motion=m,
                    trial=t,
                    seed=seed,
                    seconds=seconds,
                    mocap_format=mocap_format,
                    background_s=background_s,
                    status=status,
                )
                made.append(sess)
    return made


def _motion_id(m: str) -> str:
    """'M2' -> 'M02'; AMC motions -> the motion file's stem."""
    if m.lower().startswith("amc:"):
        return Path(m.split(":")[-1]).stem
    if m.upper().startswith("M") and m[1:].isdigit():
        return f"M{int(m[1:]):02d}"
    return m
