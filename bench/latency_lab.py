"""The virtual session days of bench/latency.py: calibration runs and trials, simulated once (slow).

``python bench/latency_lab.py DIR [--only calib|trials] [--seed-offset N]``: for each calibration seed a
calibration run of its own Kinect (serial per seed) on its own host; for the first seed's device and host, the
12 trials of TRIALS — the same device and host, so the calibration's latency applies to them. Existing sessions
are kept. ``--seed-offset N`` adds N to every seed (calibration and trial: a fresh lab on seeds not used before);
it is stored in DIR/lab.json, which bench/latency.py reads.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

CALIB_SEEDS = (200, 201, 202, 203, 204, 205)
#: (subject, motion, seconds, seed) — seeds not used before in this project's benches/tests
TRIALS = (
    ("S2", "M15", 20, 221),
    ("S2", "M16", 20, 222),
    ("S2", "M15", 90, 223),
    ("S2", "M16", 90, 224),
    ("S1", "M02", 10, 225),
    ("S3", "M04", 10, 226),
    ("S4", "M14", 10, 227),
    ("S5", "M18", 10, 228),
    ("S1", "M15", 20, 229),
    ("S3", "M16", 20, 230),
    ("S4", "M02", 12, 231),
    ("S5", "M04", 12, 232),
)


def plan(offset: int = 0) -> tuple[tuple[int, ...], tuple[tuple[str, str, int, int], ...]]:
    """(calibration seeds, trials) of a lab whose seeds are shifted by ``offset``."""
    return tuple(s + offset for s in CALIB_SEEDS), tuple((a, b, c, s + offset) for a, b, c, s in TRIALS)


def lab_plan(lab: Path) -> tuple[tuple[int, ...], tuple[tuple[str, str, int, int], ...]]:
    """The plan of the lab in ``lab`` (its lab.json's seed offset; 0 without one)."""
    f = lab / "lab.json"
    return plan(int(json.loads(f.read_text()).get("seed_offset", 0)) if f.exists() else 0)


def device(seed: int) -> dict[str, str]:
    """The virtual lab of calibration seed ``seed``: its Kinect's serial and its recording host."""
    return {"device_serial": f"A00366A{seed:05d}045A", "host": f"lab-pc-{seed}"}


def trial_name(subject: str, motion: str, seconds: int, seed: int) -> str:
    return f"{subject}_{motion}_{seconds}s_seed{seed}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--only", choices=["calib", "trials", "gestures"], default=None)
    ap.add_argument("--reverse", action="store_true", help="trials from the last (a second process beside the first)")
    ap.add_argument("--seed-offset", type=int, default=None, help="added to every seed (default: DIR/lab.json's, or 0)")
    a = ap.parse_args(argv)
    from capture.simsession import simulate_calibration, simulate_gesture, simulate_trial

    a.dir.mkdir(parents=True, exist_ok=True)
    if a.seed_offset is not None:
        (a.dir / "lab.json").write_text(json.dumps({"seed_offset": a.seed_offset}))
    calib_seeds, trials = lab_plan(a.dir)
    if a.only in (None, "calib"):
        for s in calib_seeds:
            out = a.dir / f"calib_seed{s}"
            if (out / "extrinsics" / "capture.mcap").exists():
                continue
            t = time.perf_counter()
            simulate_calibration(out, seed=s, status=False, world_options=device(s))
            print(f"calibration seed {s}: {time.perf_counter() - t:.0f} s", file=sys.stderr, flush=True)
    if a.only in (None, "gestures"):  # a 4 s sync gesture of each calibration seed's device
        for s in calib_seeds:
            out = a.dir / f"gesture_seed{s}"
            if not (out / "capture.mcap").exists():
                simulate_gesture(out, seed=s + 1000, seconds=4.0, status=False, world_options=device(s))
                print(f"gesture seed {s}: done", file=sys.stderr, flush=True)
    if a.only in (None, "trials"):
        for subj, mot, sec, seed in trials[::-1] if a.reverse else trials:
            out = a.dir / trial_name(subj, mot, sec, seed)
            if (out / "capture.mcap").exists():
                continue
            t = time.perf_counter()
            simulate_trial(
                out,
                subject=subj,
                motion=mot,
                seed=seed,
                seconds=float(sec),
                status=False,
                world_options=device(calib_seeds[0]),
            )
            print(f"{out.name}: {time.perf_counter() - t:.0f} s", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
