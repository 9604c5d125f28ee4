"""The thesis' Table 6.3 layout (motions × subjects, OAE cm) from bench/track_sim.py --json rows.

    .venv/bin/python bench/track_sim.py DATASET --configs default,thesis --json rows.json
    .venv/bin/python bench/track_table.py rows.json [--config ext] [--compare] [--markdown]

Each cell: ours / thesis (Table 6.3, real videos). Ours comes from simulated trials
(virtual lab), so the two columns are not the same data; the thesis numbers are
there for scale. Beside them the still pose: the configuration's own first-frame estimate held
for every frame (``tracker.metrics.baselines``); a result counts only where it beats it.

``--compare``: the configurations side by side, each one's still pose beside it and the first
true pose held — per motion the mean over subjects, then the mean over all trials, the worst
motion, the moving joints alone, the subject groups S1–S2 (where constants were tuned) and
S3–S5 (held out), the worst trial, the wins over the still pose (motions, trials, moving joints)
and the median frames per CPU second; ``--markdown``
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
        still = {(r["motion"], r["subject"]): r.get("oae_still_cm", np.nan) for r in rr}
        print(f"{'':6}" + "".join(f"{s:>13}" for s in subjects) + f"{'mean':>13}{'still pose':>11}")
        for m in thesis.MOTIONS:
            vals = [cell.get((m, s), np.nan) for s in subjects]
            if np.all(np.isnan(vals)):
                continue
            th = [thesis.TABLE_6_3[m][thesis.SUBJECTS.index(s)] for s in subjects]
            print(
                f"{m:6}"
                + "".join(f"{v:6.1f} /{t:5.1f}" for v, t in zip(vals, th))
                + f"{np.nanmean(vals):6.1f} /{np.mean(th):5.1f}"
                + f"{np.nanmean([still.get((m, s), np.nan) for s in subjects]):11.1f}"
            )
        sv = [[still.get((m, s), np.nan) for m in thesis.MOTIONS if (m, s) in cell] for s in subjects]
        print(
            f"{'still':6}"
            + "".join(f"{np.nanmean(v) if v else np.nan:13.1f}" for v in sv)
            + "   (the configuration's own first-frame estimate held, mean over the motions)"
        )
        ours = np.array([r["oae_cm"] for r in rr])
        per_motion = [
            np.nanmean([cell.get((m, s), np.nan) for s in subjects])
            for m in thesis.MOTIONS
            if any((m, s) in cell for s in subjects)
        ]
        print(
            f"all {len(ours)} trials: mean {ours.mean():.2f} cm, std {ours.std():.2f}, worst trial {ours.max():.1f} cm"
            f" ({rr[int(ours.argmax())]['trial']}); worst motion mean {max(per_motion):.1f} cm;"
            f" thesis {thesis.OAE_MEAN_CM} ± {thesis.OAE_STD_CM} cm over its 110 real videos"
        )
        st = np.array([r.get("oae_still_cm", np.nan) for r in rr])
        print(
            f"still pose: mean {np.nanmean(st):.2f} cm; beaten on {int(np.sum(ours < st))}/{len(ours)} trials, "
            f"{sum(np.nanmean([cell.get((m, s), np.nan) for s in subjects]) < np.nanmean([still.get((m, s), np.nan) for s in subjects]) for m in thesis.MOTIONS if any((m, s) in cell for s in subjects))}"
            f"/{len(per_motion)} motions"
        )
        fk = "fps_cpu" if all("fps_cpu" in r for r in rr) else "fps"
        print(
            f"frames/s ({'per CPU second' if fk == 'fps_cpu' else 'detect+filter time'}, one core): median {np.median([r[fk] for r in rr]):.1f},"
            f" min {np.min([r[fk] for r in rr]):.1f}"
        )


def compare(rows: list[dict], markdown: bool = False) -> None:
    """Configurations side by side, each one's still pose beside it (see the module docstring)."""
    order = [
        "default",
        "thesis",
        "+cov",
        "+refine",
        "+ik",
        "+elbow",
        "+vel",
        "+reinit",
        "ext",
        "+ik+elbow",
        "old",
        "all",
        "auto",
    ]
    configs = sorted({r["config"] for r in rows}, key=lambda c: (order.index(c) if c in order else 99, c))
    cell = {(r["config"], r["motion"], r["subject"]): r for r in rows}
    motions = [m for m in thesis.MOTIONS if any(k[1] == m for k in cell)]
    motions += sorted({k[1] for k in cell} - set(motions))
    has_still = any("oae_still_cm" in r for r in rows)
    # (header, config, key): each configuration's OAE, then its still pose; the first true pose held once
    series = []
    for c in configs:
        series.append((c, c, "oae_cm"))
        if has_still:
            series.append((f"still ({c})", c, "oae_still_cm"))
    if has_still:
        series.append(("first truth held", configs[0], "oae_ref_still_cm"))

    def val(r, key):
        v = r.get(key)
        return float("nan") if v is None else float(v)

    def mm(c, m, key="oae_cm", subjects=thesis.SUBJECTS):
        v = [val(cell[(c, m, s)], key) for s in subjects if (c, m, s) in cell]
        return float(np.nanmean(v)) if v and not np.all(np.isnan(v)) else float("nan")

    def group(c, key, subjects):
        v = [val(r, key) for r in rows if r["config"] == c and r["subject"] in subjects]
        return float(np.nanmean(v)) if v and not np.all(np.isnan(v)) else float("nan")

    def th(m):
        return f"{thesis.motion_mean(m):.1f}" if m in thesis.MOTIONS else ""

    head = ["motion"] + [h for h, _, _ in series] + ["thesis (real)"]
    lines = [[m] + [f"{mm(c, m, k):.1f}" for _, c, k in series] + [th(m)] for m in motions]
    summary = []
    subjects_present = sorted({r["subject"] for r in rows})
    summary.append(
        ["**mean**"]
        + [f"**{group(c, k, thesis.SUBJECTS + tuple(subjects_present)):.2f}**" for _, c, k in series]
        + [f"{thesis.OAE_MEAN_CM}"]
    )
    worst = {(c, k): max(motions, key=lambda m: np.nan_to_num(mm(c, m, k), nan=-1)) for _, c, k in series}
    summary.append(
        ["worst motion"]
        + [f"{mm(c, worst[(c, k)], k):.1f} ({worst[(c, k)]})" for _, c, k in series]
        + [f"{max(thesis.motion_mean(m) for m in thesis.MOTIONS):.1f} (M14)"]
    )
    if has_still:
        summary.append(
            ["mean, moving joints"]
            + [
                f"{group(c, {'oae_cm': 'oae_moving_cm'}.get(k, k.replace('_cm', '_moving_cm')), thesis.SUBJECTS):.2f}"
                for _, c, k in series
            ]
            + [""]
        )
    for label, subs in (("S1–S2 (tuned on)", ("S1", "S2")), ("S3–S5 (held out)", ("S3", "S4", "S5"))):
        if any(s in subjects_present for s in subs):
            summary.append(
                [f"{label}: {','.join(s for s in subs if s in subjects_present)}"]
                + [f"{group(c, k, subs):.2f}" for _, c, k in series]
                + [""]
            )
    wt = {
        (c, k): max((r for r in rows if r["config"] == c), key=lambda r: np.nan_to_num(val(r, k), nan=-1))
        for _, c, k in series
    }
    summary.append(
        ["worst trial"]
        + [f"{val(wt[(c, k)], k):.1f} ({wt[(c, k)]['subject']} {wt[(c, k)]['motion']})" for _, c, k in series]
        + [""]
    )
    summary.append(["motions > 12 cm"] + [str(sum(mm(c, m, k) > 12 for m in motions)) for _, c, k in series] + [""])
    if has_still:

        def wins(c, k):
            if k != "oae_cm":
                return ""
            rr = [r for r in rows if r["config"] == c]
            wm = sum(mm(c, m) < mm(c, m, "oae_still_cm") for m in motions)
            wt_ = sum(val(r, "oae_cm") < val(r, "oae_still_cm") for r in rr)
            return f"{wm}/{len(motions)} motions, {wt_}/{len(rr)} trials"

        def wins_moving(c, k):
            if k != "oae_cm":
                return ""
            rr = [r for r in rows if r["config"] == c and np.isfinite(val(r, "oae_moving_cm"))]
            return f"{sum(val(r, 'oae_moving_cm') < val(r, 'oae_still_moving_cm') for r in rr)}/{len(rr)} trials"

        summary.append(["beats its still pose"] + [wins(c, k) for _, c, k in series] + [""])
        summary.append(["… on the moving joints"] + [wins_moving(c, k) for _, c, k in series] + [""])
    n = {c: sum(r["config"] == c for r in rows) for c in configs}
    summary.append(["trials"] + [str(n[c]) if k == "oae_cm" else "" for _, c, k in series] + ["110"])
    fkey = "fps_cpu" if all("fps_cpu" in r for r in rows) else "fps"
    summary.append(
        [f"frames/s (median; {'per CPU s' if fkey == 'fps_cpu' else 'detect+filter time'})"]
        + [
            f"{np.median([r[fkey] for r in rows if r['config'] == c]):.0f}" if k == "oae_cm" else ""
            for _, c, k in series
        ]
        + ["3–4"]
    )
    if markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for row in lines + summary:
            print("| " + " | ".join(row) + " |")
    else:
        w = [max(len(str(x)) for x in col) for col in zip(head, *lines, *summary)]
        for row in [head] + lines + summary:
            print("  ".join(str(x).rjust(k) for x, k in zip(row, w)))
    print(
        "\n(mean over subjects per motion, OAE cm; still (c) = configuration c's own first-frame estimate held for"
        " every frame; first truth held = the first frame's true pose held; thesis = Table 6.3 motion means over its"
        " 110 real videos)"
    )


if __name__ == "__main__":
    main()
