"""Crash benchmark (issue 2): SIGKILL the recorder at a random moment of a 30 s recording, repair,
and count the frames recovered against the frames received more than 1 s before the kill.

    .venv/bin/python bench/crash.py --runs 3 --seconds 30 --seed 1

The recorder runs as ``kinlab record OUT --device pattern`` in a subprocess; the
kill time is uniform in [3 s, seconds] after the file appears. Frames "older than
1 s before the kill" are the pattern frames whose index says they were captured
before kill − 1 s (frame i is due at t0 + i/30, t0 = the first frame's receive
time in the recovered file).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def one_run(tmp: Path, seconds: float, rng: np.random.Generator) -> dict:
    from capture.repair import repair
    from capture.sessionreader import SessionReader

    out = tmp / "s"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "kinlab",
            "record",
            str(out),
            "--device",
            "pattern",
            "--seconds",
            str(seconds + 5),
            "--no-status",
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    f = out / "capture.mcap"
    while not f.exists():
        time.sleep(0.01)
    delay = float(rng.uniform(3.0, seconds))
    time.sleep(delay)
    kill_ns = time.time_ns()
    p.send_signal(signal.SIGKILL)
    p.wait()
    size = f.stat().st_size
    rep = repair(f, tmp / "fixed.mcap")
    with SessionReader(tmp / "fixed.mcap") as r:
        st = r.frame_stamps("depth")
        n_img = sum(1 for _ in r.iter_messages(["/kinect/depth/image_raw"]))
    idx = np.array([s.frame_index for s in st])
    t0 = st[0].host_receive_ns - st[0].frame_index * 1e9 / 30
    due = t0 + np.arange(idx.max() + 100) * 1e9 / 30
    older = int(np.sum(due < kill_ns - 1e9))
    recovered_older = int(np.sum(idx < older))
    contiguous = bool(np.array_equal(idx, np.arange(idx.size)))
    last_age = (kill_ns - max(s.host_receive_ns for s in st)) / 1e9
    return {
        "kill_after_s": delay,
        "file_mb": size / 1e6,
        "unreadable_tail_bytes": rep.bytes_unreadable,
        "depth_frames_recovered": int(idx.size),
        "depth_images": n_img,
        "older_than_1s": older,
        "recovered_of_older": recovered_older,
        "contiguous": contiguous,
        "newest_recovered_age_s": last_age,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    print(f"machine: {os.uname().nodename} {os.cpu_count()} cores; load {os.getloadavg()[0]:.2f}")
    ok = True
    for i in range(a.runs):
        with tempfile.TemporaryDirectory(prefix="kinlab-crash-") as tmp:
            r = one_run(Path(tmp), a.seconds, rng)
        good = r["recovered_of_older"] == r["older_than_1s"] and r["contiguous"]
        ok &= good
        print(
            f"run {i + 1}: SIGKILL after {r['kill_after_s']:.1f} s ({r['file_mb']:.0f} MB):"
            f" recovered {r['depth_frames_recovered']} depth frames (contiguous {r['contiguous']});"
            f" of the {r['older_than_1s']} frames older than 1 s before the kill: {r['recovered_of_older']}"
            f" recovered; newest recovered frame {r['newest_recovered_age_s']:.2f} s before the kill;"
            f" unreadable tail {r['unreadable_tail_bytes']} bytes -> {'OK' if good else 'LOSS'}",
            flush=True,
        )
    print(f"all runs: {'every frame older than 1 s recovered' if ok else 'FRAMES LOST'}; load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
