"""Gap-fill benchmark on real MOCAP files: fill RMSE (mm) per method vs gap length.

Gaps of 0.05–1 s are cut into measured samples (postproc.selftest), every method fills
every gap. Two comparisons: (a) spline / rigid / pattern on the gaps all three could fill
(rigid declines where its donors do not predict the marker across the gap, so this set
shrinks for sparse marker sets); (b) the cleaning policy ("auto": spline <= 0.1 s, else rigid,
else pattern) against the spline on every gap both filled. Target (issue 5): for gaps >= 0.2 s
the rigid/pattern fill beats the cubic spline by >= 30 % RMSE.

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
        pair: dict[float, list[np.ndarray]] = {}
        n_common: dict[float, int] = {}
        n_gaps: dict[float, int] = {}
        cov: dict[tuple[float, str], list[float]] = {}
        for seed in range(a.seeds):
            for r in selftest(d, np.random.default_rng(seed), n_gaps=a.gaps):
                g = r.gap_s
                if r.method != "auto":
                    acc.setdefault((g, r.method), []).append(np.array([r.rmse_mm ** 2 * r.n_common, r.n_common]))
                else:
                    w = r.coverage * r.n_gaps
                    pair.setdefault(g, []).append(np.array([r.rmse_pair_mm ** 2 * w, r.spline_pair_mm ** 2 * w, w]))
                if r.method == "spline":
                    n_common[g] = n_common.get(g, 0) + r.n_common
                    n_gaps[g] = n_gaps.get(g, 0) + r.n_gaps
                cov.setdefault((g, r.method), []).append(r.coverage)
        dt = time.perf_counter() - t0
        print(f"\n{rel}: {d.n_frames} frames x {d.n_markers} markers @ {d.rate_hz:g} Hz ({dt:.1f} s for {a.seeds} seeds)")
        print(f"{'gap s':>6} {'n':>4} {'spline':>8} {'rigid':>8} {'pattern':>8} {'gain%':>6} | {'n':>4} "
              f"{'auto':>7} {'spline':>7} {'gain%':>6} | coverage s/r/p/auto")
        for g in sorted(n_common):
            rm = {}
            for m in ("spline", "rigid", "pattern"):
                s = np.nansum([x for x in acc[(g, m)] if x[1] > 0], axis=0) if any(x[1] > 0 for x in acc[(g, m)]) else None
                rm[m] = float(np.sqrt(s[0] / s[1])) if s is not None and s[1] > 0 else float("nan")
            best = min(rm["rigid"], rm["pattern"])
            gain = 100 * (1 - best / rm["spline"]) if rm["spline"] == rm["spline"] else float("nan")
            ps = np.nansum(pair.get(g, [np.zeros(3)]), axis=0)
            au, sp = (float(np.sqrt(ps[0] / ps[2])), float(np.sqrt(ps[1] / ps[2]))) if ps[2] > 0 else (float("nan"),) * 2
            gain_a = 100 * (1 - au / sp) if sp == sp else float("nan")
            cv = "/".join(f"{np.mean(cov[(g, m)]):.2f}" for m in ("spline", "rigid", "pattern", "auto"))
            flag = "" if g < 0.2 else ("  meets 30%" if gain >= 30 else "  BELOW 30%") + \
                ("" if g < 0.2 else (" / auto meets" if gain_a >= 30 else " / auto BELOW"))
            print(f"{g:6.2f} {n_common[g]:4d} {rm['spline']:8.2f} {rm['rigid']:8.2f} {rm['pattern']:8.2f} {gain:6.1f} | "
                  f"{int(ps[2]):4d} {au:7.2f} {sp:7.2f} {gain_a:6.1f} | {cv}{flag}")

if __name__ == "__main__":
    main()
