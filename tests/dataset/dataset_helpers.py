"""Helpers for the dataset room's tests: the real CLI in-process, tiny real sessions, simulated trials."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from kinlab.__main__ import main

REPO = Path(__file__).resolve().parents[2]
KINLAB = [sys.executable, "-m", "kinlab"]


def run_cli(args: list[str]) -> tuple[int, str, str]:
    """Run ``kinlab ARGS`` in-process; return (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(args)
        except SystemExit as exc:
            code = int(exc.code) if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return code, out.getvalue(), err.getvalue()


def run_sub(args: list[str], timeout: float = 240, **kw) -> subprocess.CompletedProcess:
    """``kinlab ARGS`` in a subprocess (a real process tree: LocalCluster workers are its children)."""
    return subprocess.run(KINLAB + args, capture_output=True, text=True, timeout=timeout, cwd=REPO, **kw)


def tiny_session(
    d: Path,
    subject: str = "S1",
    motion: str = "M2",
    trial: int = 1,
    started_at: str = "2026-12-12T10:00:00+00:00",
    clock: str = "host",
) -> Path:
    """A real (if frameless) capture.mcap written by capture's SessionWriter: session metadata only.
    Enough for the catalog (which reads metadata and summary), not for the stages."""
    from capture.sessionwriter import SessionWriter

    d.mkdir(parents=True, exist_ok=True)
    with SessionWriter(d / "capture.mcap", fsync=False) as w:
        w.add_metadata(
            "session",
            {
                "subject": subject,
                "motion": motion,
                "trial": trial,
                "started_at": started_at,
                "clock": clock,
                "software_version": "0.1.0",
            },
        )
        w.add_metadata("recording", {"duration_s": "1.0", "depth.expected": "30", "depth.delivered": "28"})
    return d


def calibration_yaml(path: Path, date: str = "", session: str = "", truth_json: Path | None = None) -> Path:
    """A calibration.yaml in the calibration room's layout; from a simulated trial's truth (test-only:
    an ideal calibration) or an identity pose."""
    import yaml

    if truth_json is not None:
        t = json.loads(Path(truth_json).read_text())
        i = t["intrinsics"]
        M = np.array(t["T_world_camera_mm"]).tolist()
        cam = {
            "image_width": i["width"],
            "image_height": i["height"],
            "camera_matrix": {"data": [i["fx"], 0, i["cx"], 0, i["fy"], i["cy"], 0, 0, 1]},
            "distortion_coefficients": {"data": i["dist_k1_k2_p1_p2_k3"]},
        }
    else:
        M = np.eye(4).tolist()
        cam = {
            "image_width": 640,
            "image_height": 480,
            "camera_matrix": {"data": [525.0, 0, 319.5, 0, 525.0, 239.5, 0, 0, 1]},
            "distortion_coefficients": {"data": [0.0] * 5},
        }
    doc = {**cam, "T_world_camera": {"matrix": M}}
    if date:
        doc["date"] = date
    if session:
        doc["session"] = session
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc))
    return path


def sim_trial(root: Path, name: str, motion: str, trial: int, seconds: float = 1.0, seed: int = 0) -> Path:
    d = root / name
    code, _, err = run_cli(
        [
            "sim",
            "trial",
            str(d),
            "--subject",
            "S1",
            "--motion",
            motion,
            "--trial",
            str(trial),
            "--seed",
            str(seed),
            "--seconds",
            str(seconds),
            "--background",
            "0.3",
        ]
    )
    assert code == 0, err[-2000:]
    return d


def copy_outputs(sdir: Path, dest: Path, names: list[str]) -> None:
    for n in names:
        if (sdir / n).exists():
            (dest / n).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(sdir / n, dest / n)
