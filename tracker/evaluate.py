"""``kinlab evaluate``: OAE of tracked sessions, laid out like the thesis' Table 6.3 (motions × subjects).

Scores are recomputed from each session's tracking.mcap against its groundtruth.mcap
(§4.2.4 definitions, :mod:`tracker.metrics`); subject and motion come from the capture's
session metadata. The thesis' value for the same motion and subject is printed beside ours, and
the still-pose baseline (:func:`tracker.metrics.baselines`) beside each motion's mean.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from capture import sessionfiles
from tracker import inputs, metrics, outputs, thesis
from tracker.errors import TrackerError


def _sessions(paths: list[Path]) -> list[Path]:
    out = []
    for p in paths:
        p = Path(p)
        if (p / sessionfiles.CAPTURE).is_file():
            out.append(p)
        elif p.is_dir():
            out += sorted(q.parent for q in p.glob("*/" + outputs.TRACK_FILE))
        else:
            raise TrackerError(f"{p}: not a session folder or a dataset folder")
    if not out:
        raise TrackerError(f"no tracked sessions in {', '.join(map(str, paths))}; run `kinlab track SESSION` first")
    return out


def session_facts(session: Path) -> tuple[str, str]:
    from capture.sessionreader import SessionReader

    with SessionReader(session) as r:
        m = r.metadata.get("session", {})
    subj = m.get("subject") or "?"
    mot = thesis.normalise_motion(m.get("motion") or "?")
    return subj, mot


def score_session(session: Path) -> dict:
    session = Path(session)
    if not (session / outputs.TRACK_FILE).is_file():
        raise TrackerError(f"{session}: no {outputs.TRACK_FILE}; run `kinlab track {session}` first")
    from capture.integrity import check_inputs

    incomplete = check_inputs([session / sessionfiles.GROUNDTRUTH], "evaluate")  # a cut file: a loud warning
    gt = inputs.read_ground_truth(session)
    if not gt:
        raise TrackerError(f"{session}: {inputs.no_ground_truth(session)}; run `kinlab postproc {session}` (again)")
    frames, J = outputs.read_tracked_joints(session)
    G = np.full_like(J, np.nan)
    for i, k in enumerate(frames):
        if int(k) in gt:
            G[i] = gt[int(k)]
    s = metrics.score(J, G)
    subj, mot = session_facts(session)
    return {
        "session": str(session),
        "subject": subj,
        "motion": mot,
        "oae": s.oae,
        "oae_std": s.oae_std,
        "within_10cm": s.within_10cm,
        "n_scored": s.n_scored,
        "n_gt_missing": s.n_gt_missing,
        "n_untracked": s.n_untracked,
        **metrics.baselines(J, G),
        "incomplete_inputs": incomplete,
    }


def evaluate(paths: list[Path]) -> dict:
    rows = [score_session(s) for s in _sessions(paths)]
    cells: dict[str, dict[str, list[float]]] = {}
    still: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        cells.setdefault(r["motion"], {}).setdefault(r["subject"], []).append(r["oae"])
        if r.get("oae_still") is not None:
            still.setdefault(r["motion"], {}).setdefault(r["subject"], []).append(r["oae_still"])
    oaes = np.array([r["oae"] for r in rows if np.isfinite(r["oae"])])
    st = [r for r in rows if r.get("oae_still") is not None and np.isfinite(r["oae"])]
    return {
        "sessions": rows,
        "table_cm": {m: {s: float(np.mean(v) * 100) for s, v in d.items()} for m, d in cells.items()},
        "still_cm": {m: {s: float(np.mean(v) * 100) for s, v in d.items()} for m, d in still.items()},
        "mean_still_cm": float(np.mean([r["oae_still"] for r in st]) * 100) if st else None,
        "beats_still": sum(r["oae"] < r["oae_still"] for r in st),
        "n_with_still": len(st),
        "mean_oae_cm": float(oaes.mean() * 100) if oaes.size else None,
        "std_oae_cm": float(oaes.std() * 100) if oaes.size else None,
        "thesis_mean_cm": thesis.OAE_MEAN_CM,
        "thesis_std_cm": thesis.OAE_STD_CM,
    }


def format_table(t: dict) -> str:
    subjects = sorted({s for d in t["table_cm"].values() for s in d})
    order = [m for m in thesis.MOTIONS if m in t["table_cm"]] + sorted(set(t["table_cm"]) - set(thesis.MOTIONS))
    head = "OAE cm  " + " ".join(f"{s:>12}" for s in subjects) + f" {'mean':>7} {'thesis':>7}"
    lines = [head, "        " + " ".join(f"{'ours/thesis':>12}" for _ in subjects)]
    for m in order:
        row = t["table_cm"][m]
        cells = []
        for s in subjects:
            v = row.get(s)
            th = (
                thesis.TABLE_6_3.get(m, (None,) * 5)[thesis.SUBJECTS.index(s)]
                if s in thesis.SUBJECTS and m in thesis.TABLE_6_3
                else None
            )
            cells.append(f"{'' if v is None else f'{v:.1f}':>6}/{'' if th is None else f'{th:.1f}':<5}")
        mean = np.mean(list(row.values()))
        th_mean = f"{thesis.motion_mean(m):.1f}" if m in thesis.TABLE_6_3 else ""
        srow = t.get("still_cm", {}).get(m, {})
        still = f"   still pose {np.mean(list(srow.values())):.1f}" if srow else ""
        lines.append(f"{m:<8}" + " ".join(cells) + f" {mean:7.1f} {th_mean:>7}{still}")
    if t["mean_oae_cm"] is not None:
        lines.append(
            f"all {len(t['sessions'])} sessions: mean OAE {t['mean_oae_cm']:.1f} cm (std {t['std_oae_cm']:.1f}); "
            f"thesis (110 real videos): {t['thesis_mean_cm']} cm (std {t['thesis_std_cm']})"
        )
    if t.get("mean_still_cm") is not None:
        lines.append(
            f"still-pose baseline (each session's own first-frame estimate held): mean "
            f"{t['mean_still_cm']:.1f} cm; the tracker beats it on {t['beats_still']} of "
            f"{t['n_with_still']} sessions"
        )
    return "\n".join(lines)
