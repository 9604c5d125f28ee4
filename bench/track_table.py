"""The thesis' Table 6.3 layout (motions × subjects, OAE cm) from bench/track_sim.py --json rows.

    .venv/bin/python bench/track_sim.py DATASET --configs thesis,ext --json rows.json
    .venv/bin/python bench/track_table.py rows.json [--config ext]

Each cell: ours / thesis (Table 6.3, real videos). Ours comes from simulated trials
(virtual lab), so the two columns are not the same data; the thesis numbers are
there for scale.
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
    a = ap.parse_args()
    rows = json.loads(a.rows.read_text())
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


if __name__ == "__main__":
    main()
