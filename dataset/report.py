"""``kinlab dataset report ROOT -o OUT``: one static HTML page with PNGs and CSVs.

Sections: the thesis' Table 6.3 layout (motions × subjects OAE, ours / thesis, computed by
``kinlab evaluate``'s :func:`tracker.evaluate.evaluate` over the selected trial of each subject ×
motion, or every tracked trial with ``all_trials``), with the still-pose baseline beside where the
tracker's metrics carry it (``oae_still``, ``oae_still_moving``); per-joint JAE over the dataset (Fig. 6.6
style, :func:`tracker.metrics.plot_jae`); per-motion AE curves (Fig. 6.7 style); MOCAP quality and
drops of every trial with the selection; calibration residuals per day; missing and unfinished sessions.
"""

from __future__ import annotations

import csv
import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from dataset.errors import DatasetError


def _csv(path: Path, head: list[str], rows: list[list]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for r in rows:
            w.writerow(["" if v is None else (f"{v:.4g}" if isinstance(v, float) else v) for v in r])
    return path


def _f(v, fmt: str = "{:.1f}") -> str:
    return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) else fmt.format(v)


def _table(head: list[str], rows: list[list[str]], cls: str = "") -> str:
    h = "".join(f"<th>{html.escape(x)}</th>" for x in head)
    b = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table>'


def _metrics(sdir: Path) -> dict:
    try:
        return json.loads((sdir / "report" / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}


def write_report(root: Path, out: Path, all_trials: bool = False, progress: bool = True) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dataset.calibs import CalibInfo, day_of
    from dataset.catalog import open_catalog, scan
    from dataset.selection import select
    from tracker import evaluate as ev
    from tracker import inputs as tin
    from tracker import metrics, outputs, thesis
    from tracker.errors import TrackerError

    root = Path(root).resolve()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DatasetError(f"-o {out}: is a file; give a folder for the report")
    out.mkdir(parents=True, exist_ok=True)
    con = open_catalog(root)
    res = scan(root, con, progress=progress)
    con.close()
    sel = select(root, None, progress=progress)
    chosen = {p["session"] for p in sel["picks"]}
    trials = {k: r for k, r in res.sessions.items() if r["kind"] == "trial"}
    tracked = sorted(k for k, r in trials.items() if r["stages"]["track"]["state"] == "done")
    use = tracked if all_trials else [k for k in tracked if k in chosen]
    parts: list[str] = []
    files: list[str] = []

    # 1. Table 6.3
    if use:
        try:
            t = ev.evaluate([root / k for k in use])
        except TrackerError as exc:
            raise DatasetError(f"report: {exc}") from None
        subjects = sorted({s for d in t["table_cm"].values() for s in d})
        motions = [m for m in thesis.MOTIONS if m in t["table_cm"]] + sorted(set(t["table_cm"]) - set(thesis.MOTIONS))
        still: dict[tuple[str, str], list[tuple]] = {}
        for k in use:
            m = _metrics(root / k)
            if m.get("oae_still") is not None or m.get("oae_still_moving") is not None:
                still.setdefault((trials[k]["motion"], trials[k]["subject"]), []).append(
                    (m.get("oae_still"), m.get("oae_still_moving"))
                )
        has_still = bool(still)
        head = ["motion"] + [f"{s} ours / thesis" for s in subjects] + ["mean ours", "mean thesis"]
        if has_still:
            head += ["still-pose baseline", "still-pose (moving frames)"]
        rows, crow = [], []
        for mo in motions:
            row = t["table_cm"][mo]
            cells = []
            for s in subjects:
                th = (
                    thesis.TABLE_6_3[mo][thesis.SUBJECTS.index(s)]
                    if mo in thesis.TABLE_6_3 and s in thesis.SUBJECTS
                    else None
                )
                cells.append(f"<b>{_f(row.get(s))}</b> / {_f(th)}")
                crow.append([mo, s, row.get(s), th])
            vals = [v for v in row.values() if v is not None]
            line = (
                [mo]
                + cells
                + [
                    _f(float(np.mean(vals)) if vals else None),
                    _f(thesis.motion_mean(mo) if mo in thesis.TABLE_6_3 else None),
                ]
            )
            if has_still:
                held = [x for s in subjects for x in still.get((mo, s), [])]
                a = [x[0] for x in held if x[0] is not None]
                b = [x[1] for x in held if x[1] is not None]
                line += [_f(100 * float(np.mean(a)) if a else None), _f(100 * float(np.mean(b)) if b else None)]
            rows.append(line)
        files.append(_csv(out / "table_6_3.csv", ["motion", "subject", "oae_cm", "thesis_cm"], crow).name)
        what = "every tracked trial" if all_trials else "the selected trial (best of the trials by MOCAP quality)"
        parts.append(
            f"<h2>Table 6.3 layout: OAE (cm), motions × subjects</h2><p>{len(use)} trial(s), {what} of "
            f"each subject × motion; <b>ours</b> / thesis (Li 2013, Table 6.3, 110 real videos). Ours: "
            f"mean {_f(t['mean_oae_cm'])} cm (std {_f(t['std_oae_cm'])}); thesis {t['thesis_mean_cm']} cm "
            f"(std {t['thesis_std_cm']}). Simulated trials are not the thesis' data: its numbers are there "
            "for scale."
            + (
                " Still-pose baseline: the OAE of holding the first frame's pose (the tracker's "
                "metrics, <code>oae_still</code>; on moving frames <code>oae_still_moving</code>)."
                if has_still
                else ""
            )
            + "</p>"
            + _table(head, rows, "t63")
            + f'<pre class="txt">{html.escape(ev.format_table(t))}</pre>'
        )
    else:
        parts.append(
            "<h2>Table 6.3 layout</h2><p class='warn'>No tracked trials yet: run "
            f"<code>kinlab dataset run {html.escape(str(root))}</code>.</p>"
        )

    # 2. JAE over the dataset, 3. AE curves per motion
    per_motion: dict[str, list[tuple[str, np.ndarray]]] = {}
    allJ, allG = [], []
    for k in use:
        frames, J = outputs.read_tracked_joints(root / k)
        gt = tin.read_ground_truth(root / k) or {}
        G = np.full_like(J, np.nan)
        for i, f in enumerate(frames):
            if int(f) in gt:
                G[i] = gt[int(f)]
        allJ.append(J)
        allG.append(G)
        s = metrics.score(J, G)
        per_motion.setdefault(trials[k]["motion"], []).append(
            (f"{trials[k]['subject']} T{trials[k]['trial']}", np.array(s.ae) * 100)
        )
    if allJ:
        pooled = metrics.score(np.concatenate(allJ), np.concatenate(allG))
        metrics.plot_jae(pooled, out / "jae.png", f"JAE over {len(use)} trials (OAE {pooled.oae * 100:.1f} cm)")
        files.append(
            _csv(
                out / "jae.csv",
                ["joint", "jae_cm", "jae_std_cm"],
                [[j, 100 * a, 100 * b] for j, a, b in zip(pooled.joints, pooled.jae, pooled.jae_std)],
            ).name
        )
        order = [m for m in thesis.MOTIONS if m in per_motion] + sorted(set(per_motion) - set(thesis.MOTIONS))
        n = len(order)
        cols = min(4, n)
        rws = -(-n // cols)
        fig, axs = plt.subplots(rws, cols, figsize=(3.6 * cols, 2.4 * rws), dpi=90, squeeze=False)
        for ax in axs.flat[n:]:
            ax.axis("off")
        for ax, mo in zip(axs.flat, order):
            for lab, ae in per_motion[mo]:
                ax.plot(np.arange(ae.size), ae, lw=1.0, label=lab)
            ax.set_title(mo, fontsize=9)
            ax.set_xlabel("frame", fontsize=8)
            ax.set_ylabel("AE [cm]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, loc="upper right")
        fig.suptitle("AE over frames per motion (Fig. 6.7 style)", fontsize=10)
        fig.tight_layout()
        fig.savefig(out / "ae_per_motion.png")
        plt.close(fig)
        parts.append(
            "<h2>Per-joint error (JAE, Fig. 6.6 style)</h2><img src='jae.png' alt='JAE per joint'>"
            "<h2>Error over time per motion (AE, Fig. 6.7 style)</h2><img src='ae_per_motion.png' "
            "alt='AE per motion'>"
        )

    # 4. MOCAP quality and drops, selection
    trow, hrow = [], []
    for k, r in sorted(trials.items()):
        pick = next((p for p in sel["picks"] if p["session"] == k), None)
        cand = next((c for p in sel["picks"] for c in p["candidates"] if c["session"] == k), None)
        score = cand["score"] if cand else r["mocap_quality"]
        m = _metrics(root / k) if r["stages"]["track"]["state"] == "done" else {}
        st = {s: d["state"] for s, d in r["stages"].items()}
        trow.append(
            [
                k,
                r["subject"],
                r["motion"],
                r["trial"],
                score,
                r["percent_measured"],
                r["percent_filled"],
                r["drops"],
                r["depth_frames"],
                bool(pick),
                st["postproc"],
                st["track"],
                r["oae"],
                m.get("oae_still"),
                m.get("oae_still_moving"),
                r["calibration"],
            ]
        )
        hrow.append(
            [
                html.escape(k),
                r["subject"],
                r["motion"],
                str(r["trial"]),
                _f(score, "{:.2f}"),
                _f(r["percent_measured"], "{:.2f}"),
                _f(r["percent_filled"], "{:.2f}"),
                str(r["drops"]),
                str(r["depth_frames"]),
                "&#9733;" if pick else "",
                st["postproc"],
                st["track"],
                _f(None if r["oae"] is None else 100 * r["oae"]),
                _f(None if m.get("oae_still") is None else 100 * m["oae_still"]),
                html.escape(r["calibration"] or r["problem"][:80]),
            ]
        )
    files.append(
        _csv(
            out / "trials.csv",
            [
                "session",
                "subject",
                "motion",
                "trial",
                "mocap_score",
                "percent_measured",
                "percent_filled",
                "drops",
                "depth_frames",
                "selected",
                "postproc",
                "track",
                "oae_m",
                "oae_still_m",
                "oae_still_moving_m",
                "calibration",
            ],
            trow,
        ).name
    )
    if trow:
        fig, ax = plt.subplots(figsize=(max(6, 0.28 * len(trow) + 2), 3.2), dpi=90)
        x = np.arange(len(trow))
        sc = np.array([np.nan if r[4] is None else r[4] for r in trow], float)
        ax.bar(x, np.nan_to_num(sc), color=["#2ca02c" if r[9] else "#9aa5b1" for r in trow])
        ax2 = ax.twinx()
        ax2.plot(x, [r[7] for r in trow], "o", color="#d62728", ms=4, label="drops")
        ax2.set_ylabel("dropped frames", color="#d62728")
        ax2.set_ylim(bottom=0, top=max(1, max(r[7] for r in trow)) * 1.3)
        ax.set_xticks(x, [r[0] for r in trow], rotation=90, fontsize=6)
        ax.set_ylabel("MOCAP quality score")
        ax.set_ylim(bottom=min(0, np.nanmin(sc) if np.isfinite(sc).any() else 0))
        ax.set_title("MOCAP quality per trial (green: selected) and Kinect frame drops")
        fig.tight_layout()
        fig.savefig(out / "mocap_quality.png")
        plt.close(fig)
    sel_rows = [
        [
            p["subject"],
            p["motion"],
            html.escape(p["session"]),
            _f(p["score"], "{:.2f}"),
            p["how"],
            html.escape(p["runner_up"] or "-"),
            _f(p["runner_score"], "{:.2f}"),
            _f(p["margin"], "{:.2f}"),
        ]
        for p in sel["picks"]
    ]
    files.append(
        _csv(
            out / "selection.csv",
            ["subject", "motion", "selected", "score", "how", "runner_up", "runner_score", "margin"],
            [
                [
                    p["subject"],
                    p["motion"],
                    p["session"],
                    p["score"],
                    p["how"],
                    p["runner_up"],
                    p["runner_score"],
                    p["margin"],
                ]
                for p in sel["picks"]
            ],
        ).name
    )
    parts.append(
        "<h2>MOCAP quality, drops and best-of-3 selection</h2><p>Score: "
        + html.escape(sel["score"])
        + " (thesis §6.4.3; docs/dataset.md).</p>"
        + ("<img src='mocap_quality.png' alt='MOCAP quality'>" if trow else "")
        + _table(["subject", "motion", "selected", "score", "how", "runner-up", "score", "margin"], sel_rows)
        + _table(
            [
                "session",
                "subject",
                "motion",
                "trial",
                "MOCAP score",
                "% measured",
                "% filled",
                "drops",
                "depth frames",
                "selected",
                "postproc",
                "track",
                "OAE cm",
                "still-pose cm",
                "calibration",
            ],
            hrow,
            "small",
        )
    )

    # 5. calibration residuals per day
    crows: list[list[Any]] = []
    chtml: list[list[str]] = []
    cal_use: dict[str, int] = {}
    for r in trials.values():
        if r["calibration"]:
            cal_use[r["calibration"]] = cal_use.get(r["calibration"], 0) + 1
    for k, d in sorted(res.calibrations.items()):
        c = CalibInfo.from_dict(d)
        crows.append(
            [
                day_of(c),
                k,
                c.recorded_at,
                c.marker_rms_mm,
                c.reprojection_rms_px,
                c.intrinsics_rms_px,
                cal_use.get(k, 0),
                c.error,
            ]
        )
        chtml.append(
            [
                day_of(c) or "?",
                html.escape(k),
                _f(c.marker_rms_mm, "{:.2f}"),
                _f(c.reprojection_rms_px, "{:.3f}"),
                _f(c.intrinsics_rms_px, "{:.3f}"),
                str(cal_use.get(k, 0)),
                html.escape(c.time_source or c.error),
            ]
        )
    files.append(
        _csv(
            out / "calibrations.csv",
            [
                "day",
                "calibration",
                "recorded_at",
                "marker_rms_mm",
                "reprojection_rms_px",
                "intrinsics_rms_px",
                "sessions",
                "error",
            ],
            crows,
        ).name
    )
    parts.append(
        "<h2>Calibration residuals per day</h2>"
        + _table(
            [
                "day",
                "calibration",
                "marker RMS mm",
                "reprojection RMS px",
                "intrinsics RMS px",
                "sessions",
                "time from",
            ],
            chtml,
        )
        + (
            "<p>Empty residuals: the file carries none (e.g. an ideal calibration written by hand).</p>"
            if any(not np.isfinite(float(r[3])) for r in crows)
            else ""
        )
    )

    # 6. missing sessions
    subs = sorted({r["subject"] for r in trials.values()})
    n_tr = max([r["trial"] for r in trials.values()] + [3])
    have = {(r["subject"], r["motion"], r["trial"]) for r in trials.values()}
    motions_all = list(thesis.MOTIONS)
    missing = [[s, m, t] for s in subs for m in motions_all for t in range(1, n_tr + 1) if (s, m, t) not in have]
    unfinished = [
        [k, s, d["state"], d["reason"]]
        for k, r in sorted(trials.items())
        for s, d in r["stages"].items()
        if d["state"] != "done"
    ]
    files.append(_csv(out / "missing.csv", ["subject", "motion", "trial"], missing).name)
    files.append(_csv(out / "unfinished.csv", ["session", "stage", "state", "reason"], unfinished).name)
    by_sub = {s: sum(1 for x in missing if x[0] == s) for s in subs}
    parts.append(
        "<h2>Missing and unfinished sessions</h2>"
        f"<p>Expected: {len(subs)} subject(s) × {len(motions_all)} motions × {n_tr} trials. Missing "
        f"recordings: {len(missing)} ("
        + ", ".join(f"{s}: {n}" for s, n in by_sub.items())
        + "), listed in <a href='missing.csv'>missing.csv</a>.</p>"
        + (
            _table(
                ["session", "stage", "state", "why"],
                [[html.escape(a), b, c, html.escape(d)] for a, b, c, d in unfinished],
            )
            if unfinished
            else "<p>Every recorded trial is post-processed and tracked.</p>"
        )
        + (
            "".join(
                f"<p class='warn'>skipped {html.escape(k)}: {html.escape(v)}</p>"
                for k, v in sorted(res.skipped.items())
            )
        )
        + "".join(f"<p class='warn'>problem: {html.escape(p)}</p>" for p in res.problems)
    )
    links = " · ".join(f"<a href='{f}'>{f}</a>" for f in files)
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>kinlab dataset report: {html.escape(root.name)}</title>
<style>body{{font-family:sans-serif;margin:24px;max-width:1300px;color:#222}} table{{border-collapse:collapse;margin:8px 0}}
td,th{{border:1px solid #ccc;padding:3px 7px;font-size:13px;text-align:right}} th{{background:#eef2f6}}
td:first-child{{text-align:left}} table.small td{{font-size:11px}} img{{max-width:100%;border:1px solid #ddd;margin:6px 0}}
pre.txt{{font-size:11px;background:#f7f7f7;padding:6px}} .warn{{color:#a33}} h2{{border-bottom:1px solid #ccc;margin-top:28px}}</style>
</head><body><h1>kinlab dataset report: {html.escape(str(root))}</h1>
<p>{len(trials)} trials ({len(tracked)} tracked, {len(sel["picks"])} subject × motion groups selected),
{len(res.calibrations)} calibration file(s), {len(res.skipped)} skipped folder(s). CSVs: {links}</p>
{"".join(parts)}</body></html>"""
    (out / "index.html").write_text(page)
    return out / "index.html"
