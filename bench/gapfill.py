"""Gap-fill benchmark on real MOCAP files: fill RMSE (mm) per method vs gap length.

Gaps of 0.05–1 s are cut into measured samples (postproc.selftest), every method fills
every gap; RMSE is over the gaps all three methods could fill. Target (issue 5): for
gaps >= 0.2 s the rigid/pattern fill beats the cubic spline by >= 30 % RMSE.

    .venv/bin/python bench/gapfill.py [--seeds 3] [--gaps 40]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from postproc.mocapfile import read_mocap
from postproc.selftest import selftest

FILES = ["c3d/motion_analysis_evart_gaps.c3d", "c3d/qualisys_200hz_fullbody.c3d", "trc/DM_ngait_og1_new.trc"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--gaps", type=int, default=40, help="gaps cut per gap length and seed")
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    for rel in FILES:
        d = read_mocap(a.data / rel)
        t0 = time.perf_counter()
        acc: dict[tuple[float, str], list[np.ndarray]] = {}
        n_common: dict[float, int] = {}
        cov: dict[tuple[float, str], list[float]] = {}
        for seed in range(a.seeds):
            for r in selftest(d, np.random.default_rng(seed), n_gaps=a.gaps):
                acc.setdefault((r.gap_s, r.method), []).append(np.array([r.rmse_mm ** 2 * r.n_common, r.n_common]))
                n_common[r.gap_s] = n_common.get(r.gap_s, 0) + (r.n_common if r.method == "spline" else 0)
                cov.setdefault((r.gap_s, r.method), []).append(r.coverage)
        dt = time.perf_counter() - t0
        print(f"\n{rel}: {d.n_frames} frames x {d.n_markers} markers @ {d.rate_hz:g} Hz ({dt:.1f} s for {a.seeds} seeds)")
        print(f"{'gap s':>6} {'n':>4} {'spline':>8} {'rigid':>8} {'pattern':>8} {'best r/p':>9} {'gain %':>7}  coverage s/r/p")
        for g in sorted(n_common):
            rm = {}
            for m in ("spline", "rigid", "pattern"):
                s = np.sum([x for x in acc[(g, m)] if x[1] > 0], axis=0) if any(x[1] > 0 for x in acc[(g, m)]) else None
                rm[m] = float(np.sqrt(s[0] / s[1])) if s is not None and s[1] > 0 else float("nan")
            best = min(rm["rigid"], rm["pattern"])
            gain = 100 * (1 - best / rm["spline"]) if rm["spline"] == rm["spline"] else float("nan")
            cv = "/".join(f"{np.mean(cov[(g, m)]):.2f}" for m in ("spline", "rigid", "pattern"))
            flag = "" if g < 0.2 else ("  meets 30%" if gain >= 30 else "  BELOW 30%")
            print(f"{g:6.2f} {n_common[g]:4d} {rm['spline']:8.2f} {rm['rigid']:8.2f} {rm['pattern']:8.2f} "
                  f"{best:9.2f} {gain:7.1f}  {cv}{flag}")


if __name__ == "__main__":
    main()
