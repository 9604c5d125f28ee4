"""Catalog scan time for 1000 synthetic session folders (issue 12 target: < 5 s incremental).

Each folder holds a real capture.mcap written by capture's SessionWriter (session metadata, no frames)
and a small mocap.trc stand-in; one calibration.yaml at the root. Times the first scan (reads every
capture's metadata, hashes every file), then ``--runs`` incremental scans with nothing changed
(median, wall and CPU time: on a loaded machine the wall time is mostly waiting for a core), then one after touching 10 sessions' captures (they are re-read and re-hashed).

    .venv/bin/python bench/dataset_scan.py [--sessions 1000] [--runs 3] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "dataset"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sessions", type=int, default=1000)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--keep", type=Path, default=None, help="build the folders here and keep them")
    a = ap.parse_args()
    from dataset_helpers import calibration_yaml, tiny_session

    from dataset.catalog import scan

    root = a.keep or Path(tempfile.mkdtemp(prefix="kinlab_scan_")) / "ds"
    try:
        t = time.perf_counter()
        calibration_yaml(root / "calibration" / "calibration.yaml", date="2026-12-12T06:00:00+00:00")
        n_sub = max(1, a.sessions // 66)
        k = 0
        for s in range(1, n_sub + 2):
            for m in range(1, 23):
                for tr in range(1, 4):
                    if k >= a.sessions:
                        break
                    d = root / f"S{s}_M{m:02d}_T{tr}"
                    if not (d / "capture.mcap").exists():
                        tiny_session(d, f"S{s}", f"M{m}", tr, started_at="2026-12-12T10:00:00+00:00")
                        (d / "mocap.trc").write_text("PathFileType\t4\t(X/Y/Z)\tmocap.trc\n" + "0\t" * 200 + "\n")
                    k += 1
        t_make = time.perf_counter() - t
        t = time.perf_counter()
        r0 = scan(root, progress=False)
        t_first = time.perf_counter() - t
        inc, cpu = [], []
        for _ in range(a.runs):
            t, c = time.perf_counter(), time.process_time()
            r = scan(root, progress=False)
            inc.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
            assert r.hashed_bytes == 0, r.hashed_bytes
        for d in sorted(root.glob("S*_M*_T*"))[:10]:
            st = (d / "capture.mcap").stat()
            os.utime(d / "capture.mcap", ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
        t = time.perf_counter()
        r1 = scan(root, progress=False)
        t_touch = time.perf_counter() - t
        print(
            f"machine: {platform.node()} {os.cpu_count()} cores; load {os.getloadavg()[0]:.2f} "
            f"{os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}"
        )
        print(
            f"{len(r0.sessions)} session folders (made in {t_make:.1f} s); first scan {t_first:.2f} s "
            f"({r0.hashed_bytes / 1e6:.1f} MB hashed); incremental (nothing changed) median {statistics.median(inc):.3f} s "
            f"of {a.runs} ({', '.join(f'{x:.3f}' for x in inc)}; CPU user+sys median {statistics.median(cpu):.3f} s); after touching 10 captures {t_touch:.3f} s "
            f"({r1.hashed_bytes / 1e6:.2f} MB re-hashed); target < 5 s incremental"
        )
    finally:
        if a.keep is None:
            shutil.rmtree(root.parent, ignore_errors=True)


if __name__ == "__main__":
    main()
