"""The thesis' Table 6.3 layout (motions × subjects, OAE cm) from bench/track_sim.py --json rows.

    .venv/bin/python bench/track_sim.py DATASET --configs thesis,ext --json rows.json
    .venv/bin/python bench/track_table.py rows.json [--config ext] [--compare] [--markdown]

Each cell: ours / thesis (Table 6.3, real videos). Ours comes from simulated trials
(virtual lab), so the two columns are not the same data; the thesis numbers are
there for scale.

``--compare``: the configurations side by side — per motion the mean over subjects, then the
mean over all trials, the worst motion, M5, M14, the subject groups S1–S2 (where constants
were tuned) and S3–S5 (held out), the worst trial and the median frames/s; ``--markdown``
prints that table as Markdown (for docs/tracker.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tracker import thesis  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("rows", type=Path)
    ap.add_argument("--config", default=None, help="one configuration (default: each in the file)")
    ap.add_argument("--compare", action="store_true", help="configurations side by side")
    ap.add_argument("--markdown", action="store_true", help="with --compare: Markdown")
    a = ap.parse_args()
    rows = []
    for f in a.rows.parent.glob(a.rows.name) if any(ch in a.rows.name for ch in "*?[") else [a.rows]:
        rows += json.loads(Path(f).read_text())
    if a.compare:
        compare(rows, a.markdown)
        return
    configs = [a.config] if a.config else sorted({r["config"] for r in rows}, key=lambda c: (c != "thesis", c))
    for c in configs:
        rr = [r for r in rows if r["config"] == c]
        cell = {(r["motion"], r["subject"]): r["oae_cm"] for r in rr}
        subjects = [s for s in thesis.SUBJECTS if any(k[1] == s for k in cell)]
        print(f"\nconfiguration {c}: OAE cm, ours / thesis Table 6.3")
        print(f"{'':6}" + "".join(f"{s:>13}" for s in subjects) + f"{'mean':>13}")
        for m in thesis.MOTIONS:
            vals = [cell.get((m, s), np.nan) for s in subjects]
            if np.all(np.isnan(vals)):
                continue
            th = [thesis.TABLE_6_3[m][thesis.SUBJECTS.index(s)] for s in subjects]
            print(f"{m:6}" + "".join(f"{v:6.1f} /{t:5.1f}" for v, t in zip(vals, th))
                  + f"{np.nanmean(vals):6.1f} /{np.mean(th):5.1f}")
        ours = np.array([r["oae_cm"] for r in rr])
        per_motion = [np.nanmean([cell.get((m, s), np.nan) for s in subjects]) for m in thesis.MOTIONS
                      if any((m, s) in cell for s in subjects)]
        print(f"all {len(ours)} trials: mean {ours.mean():.2f} cm, std {ours.std():.2f}, worst trial {ours.max():.1f} cm"
              f" ({rr[int(ours.argmax())]['trial']}); worst motion mean {max(per_motion):.1f} cm;"
              f" thesis {thesis.OAE_MEAN_CM} ± {thesis.OAE_STD_CM} cm over its 110 real videos")
        print(f"frames/s (one core, detection + filter): median {np.median([r['fps'] for r in rr]):.1f},"
              f" min {np.min([r['fps'] for r in rr]):.1f}")


def compare(rows: list[dict], markdown: bool = False) -> None:
    """Configurations side by side (see the module docstring)."""
    order = ["thesis", "+ik", "+elbow", "+vel", "+reinit", "ext", "+ik+elbow", "old", "all", "auto"]
    configs = sorted({r["config"] for r in rows}, key=lambda c: (order.index(c) if c in order else 99, c))
    cell = {(r["config"], r["motion"], r["subject"]): r for r in rows}
    motions = [m for m in thesis.MOTIONS if any(k[1] == m for k in cell)]

    def mm(c, m, subjects=thesis.SUBJECTS):
        v = [cell[(c, m, s)]["oae_cm"] for s in subjects if (c, m, s) in cell]
        return float(np.mean(v)) if v else float("nan")

    def group(c, subjects):
        v = [r["oae_cm"] for r in rows if r["config"] == c and r["subject"] in subjects]
        return (float(np.mean(v)) if v else float("nan")), len(v)

    head = ["motion"] + configs + ["thesis (real)"]
    lines = []
    for m in motions:
        lines.append([m] + [f"{mm(c, m):.1f}" for c in configs] + [f"{thesis.motion_mean(m):.1f}"])
    summary = []
    n = {c: sum(r["config"] == c for r in rows) for c in configs}
    summary.append(["**mean**"] + [f"**{group(c, thesis.SUBJECTS)[0]:.2f}**" for c in configs] + [f"{thesis.OAE_MEAN_CM}"])
    worst = {c: max(motions, key=lambda m: mm(c, m)) for c in configs}
    summary.append(["worst motion"] + [f"{mm(c, worst[c]):.1f} ({worst[c]})" for c in configs]
                   + [f"{max(thesis.motion_mean(m) for m in thesis.MOTIONS):.1f} (M14)"])
    summary.append(["S1–S2 (tuned on)"] + [f"{group(c, ('S1', 'S2'))[0]:.2f}" for c in configs] + [""])
    summary.append(["S3–S5 (held out)"] + [f"{group(c, ('S3', 'S4', 'S5'))[0]:.2f}" for c in configs] + [""])
    wt = {c: max((r for r in rows if r["config"] == c), key=lambda r: r["oae_cm"]) for c in configs}
    summary.append(["worst trial"] + [f"{wt[c]['oae_cm']:.1f} ({wt[c]['subject']} {wt[c]['motion']})" for c in configs] + [""])
    summary.append(["motions > 12 cm"] + [str(sum(mm(c, m) > 12 for m in motions)) for c in configs] + [""])
    summary.append(["trials"] + [str(n[c]) for c in configs] + ["110"])
    summary.append(["frames/s (median)"] + [f"{np.median([r['fps'] for r in rows if r['config'] == c]):.0f}" for c in configs]
                   + ["3–4"])
    if markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for row in lines + summary:
            print("| " + " | ".join(row) + " |")
    else:
        w = [max(len(str(x)) for x in col) for col in zip(head, *lines, *summary)]
        for row in [head] + lines + summary:
            print("  ".join(str(x).rjust(k) for x, k in zip(row, w)))
    print(f"\n(mean over subjects per motion, OAE cm; thesis = Table 6.3 motion means over its 110 real videos)")


if __name__ == "__main__":
    main()
