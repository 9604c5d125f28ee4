"""Gap-fill benchmark on real MOCAP files: fill RMSE (mm) per method vs gap length.

Gaps of 0.05–1 s are cut into measured samples (postproc.selftest), every method (spline, rigid,
pattern, pca = low-rank reconstruction from the other markers, and the cleaning policy "auto") fills
every gap; RMSE is compared on the **same** gaps for all methods (those every method accepted), and
each method's accepted share is printed, with which rigid fills were used (rigid3+ = three or more
rigid donors, rigid2+1 = two rigid donors + one looser marker fixing the rotation, rigid2 = two
donors, no twist) and what the policy chose.
Target (issue 5): for gaps >= 0.2 s the rigid/pattern (here also pca) fill beats the cubic spline by
>= 30 % RMSE.

    .venv/bin/python bench/gapfill.py [--seeds 3] [--seed0 0] [--gaps 40] [--csv gaps.csv] [--plot fig.png]
                                      [--pca-in-auto]

Seeds seed0 .. seed0+seeds-1 (use e.g. --seed0 100 for held-out seeds).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import time
from pathlib import Path

import numpy as np

from postproc.gapfill import FillParams
from postproc.mocapfile import read_mocap
from postproc.selftest import METHODS, GapResult, format_table, selftest_gaps, summarize

FILES = ["c3d/motion_analysis_evart_gaps.c3d", "c3d/qualisys_200hz_fullbody.c3d", "trc/DM_ngait_og1_new.trc"]


def _plot(results: dict[str, list], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, len(results), figsize=(5 * len(results), 4), squeeze=False)
    for ax, (rel, rows) in zip(axs[0], results.items()):
        for m, st in zip(METHODS, ("o-", "s-", "^-", "d-", "x--")):
            rs = [r for r in rows if r.method == m]
            ax.plot([r.gap_s for r in rs], [r.rmse_mm for r in rs], st, label=f"{m}")
        acc = {r.gap_s: r for r in rows if r.method == "rigid"}
        for g, r in acc.items():
            ax.annotate(
                f"{100 * r.coverage:.0f}%",
                (g, r.rmse_mm),
                textcoords="offset points",
                xytext=(0, -12),
                fontsize=7,
                ha="center",
                color="C1",
            )
        ax.set_yscale("log")
        ax.set_xlabel("gap length (s)")
        ax.set_ylabel("RMSE on the common gaps (mm)")
        ax.set_title(Path(rel).name, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("gap fill RMSE per method (same gaps for all; % = rigid accepted share)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seed0", type=int, default=0, help="first seed (held-out check: e.g. 100)")
    ap.add_argument("--gaps", type=int, default=40, help="gaps cut per gap length and seed")
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1] / "tests" / "data")
    ap.add_argument("--csv", type=Path, default=None, help="write every cut gap (file, seed, method RMSEs, fills)")
    ap.add_argument("--plot", type=Path, default=None, help="write RMSE vs gap length PNG")
    ap.add_argument("--pca-in-auto", action="store_true", help="the policy (auto) also considers the pca fill")
    a = ap.parse_args()
    print(
        f"machine: {os.cpu_count()} cores, load {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
        f"(1/5/15 min); seeds {a.seed0}..{a.seed0 + a.seeds - 1}, {a.gaps} gaps per length and seed; "
        f"pca in auto: {a.pca_in_auto}"
    )
    allrows: dict[str, list] = {}
    per_gap: list[tuple[str, int, GapResult]] = []
    for rel in FILES:
        d = read_mocap(a.data / rel)
        t0 = time.perf_counter()
        gaps: list[GapResult] = []
        for seed in range(a.seed0, a.seed0 + a.seeds):
            gs = selftest_gaps(
                d, np.random.default_rng(seed), n_gaps=a.gaps, params=FillParams(pca_in_policy=a.pca_in_auto)
            )
            gaps += gs
            per_gap += [(rel, seed, g) for g in gs]
        dt = time.perf_counter() - t0
        rows = summarize(gaps)
        allrows[rel] = rows
        print()
        print(
            format_table(
                rows,
                f"{rel}: {d.n_frames} frames x {d.n_markers} markers @ {d.rate_hz:g} Hz "
                f"({dt:.1f} s for {a.seeds} seeds)",
            )
        )
        short = []
        for g in sorted({r.gap_s for r in rows if r.gap_s >= 0.2}):
            best = max(
                (r for r in rows if r.gap_s == g and r.method in ("rigid", "pattern", "pca")), key=lambda r: r.gain_pct
            )
            short.append(f"{g:g}s {best.method} {best.gain_pct:.0f}%{'' if best.gain_pct >= 30 else ' BELOW'}")
        print("  >= 0.2 s, best of rigid/pattern/pca vs spline on the common gaps: " + ", ".join(short))
        allg = []
        for g in sorted({r.gap_s for r in rows if r.gap_s >= 0.2}):
            rs = {r.method: r for r in rows if r.gap_s == g}
            allg.append(f"{g:g}s {100 * (1 - rs['auto'].rmse_own_mm / rs['spline'].rmse_own_mm):.0f}%")
        print("  >= 0.2 s, auto (the cleaning policy) vs spline on every cut gap (both fill all): " + ", ".join(allg))
    if a.csv:
        with a.csv.open("w", newline="") as f:
            w = csv.writer(f)
            names = [fl.name for fl in dataclasses.fields(GapResult)]
            w.writerow(["file", "seed"] + names)
            for rel, seed, g in per_gap:
                w.writerow([rel, seed] + [getattr(g, n) for n in names])
        print(f"per-gap results: {a.csv}")
    if a.plot:
        _plot(allrows, a.plot)
        print(f"figure: {a.plot}")


if __name__ == "__main__":
    main()
