"""``kinlab dataset select``: the best trial per subject × motion by MOCAP quality (thesis §6.4.3).

The thesis: "From the three trials for each motion, the best one is selected based on MOCAP
quality" — the trial whose markers are most complete and least filled. kinlab's score is
postproc's :func:`postproc.quality.trial_score` (the same number as ``kinlab mocap best`` and
``report/quality.json``'s ``score``): the percentage of joint-marker samples *measured* after
cleaning (rejected and gap-filled samples do not count), minus 10 points per second of the longest
gap left unfilled on any joint marker. Higher is better; a tie goes to the lower trial number.
The score is taken from the postproc stage's record where that stage is done, else computed from the
session's MOCAP file with the same functions. Overrides live in ``ROOT/overrides.yaml`` under
``selection:`` (``S1/M2: S1_M02_T3``); the catalog keeps the result (an index: recomputable).
"""

from __future__ import annotations

import json
from pathlib import Path

from dataset.errors import SelectionError


def mocap_score(session_dir: Path) -> float:
    """The trial score of the session's MOCAP export, computed as ``kinlab mocap best`` does."""
    from capture.mocapfile.lookup import find_session_mocap
    from postproc.clean import clean, is_unlabelled
    from postproc.markerset import choose_markerset
    from postproc.mocapfile import read_mocap
    from postproc.quality import trial_score

    f = find_session_mocap(session_dir)
    d = read_mocap(f)
    ms = choose_markerset(tuple(n for n in d.labels if not is_unlabelled(n)), str(f), None)
    return float(trial_score(clean(d, ms), ms))


def _key(subject: str, motion: str) -> str:
    return f"{subject}/{motion}"


def _write_overrides(root: Path, edits: list[str], res) -> None:
    import yaml

    from dataset.calibs import load_overrides
    from dataset.facts import normalise_motion
    from dataset.layout import OVERRIDES_FILE

    ov = load_overrides(root)
    for e in edits:
        if "=" not in e or "/" not in e.split("=", 1)[0]:
            raise SelectionError(
                f"--override {e!r}: write SUBJECT/MOTION=SESSION (e.g. S1/M2=S1_M02_T3), or "
                "SUBJECT/MOTION= to remove an override"
            )
        k, v = e.split("=", 1)
        su, mo = k.split("/", 1)
        k = _key(su.strip(), normalise_motion(mo))
        v = v.strip()
        if not v:
            ov["selection"].pop(k, None)
            continue
        row = res.sessions.get(v)
        if row is None or row["kind"] != "trial":
            raise SelectionError(
                f"--override {e!r}: {root / v} is not a trial session of the dataset "
                "(give its folder relative to the root)"
            )
        if _key(row["subject"], row["motion"]) != k:
            raise SelectionError(f"--override {e!r}: {v} is {row['subject']} {row['motion']}, not {k}")
        ov["selection"][k] = v
    p = root / OVERRIDES_FILE
    p.write_text(yaml.safe_dump({k: v for k, v in ov.items() if v}, sort_keys=True))


def select(root: Path, overrides: list[str] | None = None, progress: bool = True) -> dict:
    """Select per subject × motion; returns {'picks': [...], 'excluded': [...]}, stored in the catalog."""
    from dataset.calibs import load_overrides
    from dataset.catalog import open_catalog, scan

    root = Path(root).resolve()
    con = open_catalog(root)
    res = scan(root, con, progress=progress)
    if overrides:
        _write_overrides(root, overrides, res)
    ov = load_overrides(root)["selection"]
    groups: dict[tuple[str, str], list[dict]] = {}
    excluded = []
    todo = [r for r in res.sessions.values() if r["kind"] == "trial"]
    for r in sorted(todo, key=lambda r: r["path"]):
        if r["problem"] and "claimed by" in r["problem"]:
            excluded.append({"session": r["path"], "reason": r["problem"]})
            continue
        score, source = r["mocap_quality"], "postproc record"
        if score is None:
            try:
                score, source = mocap_score(root / r["path"]), "MOCAP file"
            except Exception as exc:  # noqa: BLE001 - the room's error names the file; the trial is left out
                excluded.append({"session": r["path"], "reason": f"no MOCAP quality score: {exc}"})
                continue
        groups.setdefault((r["subject"], r["motion"]), []).append(
            {
                "session": r["path"],
                "trial": r["trial"],
                "score": float(score),
                "source": source,
                "percent_measured": r["percent_measured"],
                "percent_filled": r["percent_filled"],
                "drops": r["drops"],
            }
        )
    from tracker.thesis import MOTIONS

    order = {m: i for i, m in enumerate(MOTIONS)}
    picks = []
    for (su, mo), cands in sorted(groups.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99), kv[0][1])):
        cands.sort(key=lambda c: (-c["score"], c["trial"]))
        best, runner = cands[0], (cands[1] if len(cands) > 1 else None)
        pick, how = best, "best score"
        k = _key(su, mo)
        if k in ov:
            hit = next((c for c in cands if c["session"] == ov[k]), None)
            if hit is None:
                raise SelectionError(
                    f"{root / 'overrides.yaml'}: selection {k}: {ov[k]} is not a scored trial of "
                    f"{k} ({', '.join(c['session'] for c in cands)}); fix or remove the override"
                )
            pick, how = hit, "override"
        picks.append(
            {
                "subject": su,
                "motion": mo,
                "session": pick["session"],
                "score": pick["score"],
                "how": how,
                "best_by_score": best["session"],
                "runner_up": runner["session"] if runner else None,
                "runner_score": runner["score"] if runner else None,
                "margin": (best["score"] - runner["score"]) if runner else None,
                "trials": len(cands),
                "candidates": cands,
            }
        )
    with con:
        con.execute("DELETE FROM selection")
        con.executemany(
            "INSERT INTO selection VALUES (?,?,?,?,?,?,?,?,?)",
            [
                (
                    p["subject"],
                    p["motion"],
                    p["session"],
                    p["score"],
                    p["runner_up"],
                    p["runner_score"],
                    p["margin"],
                    p["how"],
                    json.dumps(p["candidates"]),
                )
                for p in picks
            ],
        )
    con.close()
    return {
        "picks": picks,
        "excluded": excluded,
        "score": "percent of joint-marker samples measured after cleaning - 10 x longest unfilled gap (s)",
    }


def print_selection(sel: dict) -> None:
    from rich.table import Table

    from dataset.status import console

    con = console()
    tab = Table("subject", "motion", "selected", "score", "how", "runner-up", "score", "margin", "trials")
    for p in sel["picks"]:
        tab.add_row(
            p["subject"],
            p["motion"],
            p["session"],
            f"{p['score']:.2f}",
            p["how"],
            p["runner_up"] or "-",
            "-" if p["runner_score"] is None else f"{p['runner_score']:.2f}",
            "-" if p["margin"] is None else f"{p['margin']:.2f}",
            str(p["trials"]),
        )
    con.print(tab)
    for e in sel["excluded"]:
        con.print(f"left out {e['session']}: {e['reason']}")
    con.print(f"score = {sel['score']} (thesis §6.4.3; docs/dataset.md)")
