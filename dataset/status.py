"""``kinlab dataset status``: what is missing or out of date per session and why."""

from __future__ import annotations

from pathlib import Path

from dataset.catalog import ScanResult
from dataset.stages import STAGES


def counts(res: ScanResult) -> dict:
    c = {
        "trials": 0,
        "calibration_sessions": 0,
        "calibrations": len(res.calibrations),
        "skipped": len(res.skipped),
        "done": 0,
        "todo": 0,
        "failed": 0,
        "blocked": 0,
        "problems": len(res.problems),
    }
    for row in res.sessions.values():
        c["trials" if row["kind"] == "trial" else "calibration_sessions"] += 1
        for d in row["stages"].values():
            c[d["state"]] += 1
    return c


def status_doc(res: ScanResult) -> dict:
    """JSON-able status: counts, per-session stage states and reasons, skipped folders, problems."""
    sess = []
    for _rel, r in sorted(res.sessions.items()):
        sess.append(
            {
                k: r[k]
                for k in (
                    "path",
                    "kind",
                    "subject",
                    "motion",
                    "trial",
                    "started_at",
                    "virtual_clock",
                    "duration_s",
                    "depth_frames",
                    "drops",
                    "calibration",
                    "calibration_reason",
                    "problem",
                    "mocap_file",
                    "mocap_quality",
                    "oae",
                )
            }
            | {
                "stages": {
                    s: {k: d.get(k) for k in ("state", "reason", "version", "finished")} for s, d in r["stages"].items()
                }
            }
        )
    return {
        "counts": counts(res),
        "sessions": sess,
        "skipped": [{"path": k, "reason": v} for k, v in sorted(res.skipped.items())],
        "calibrations": list(res.calibrations.values()),
        "problems": res.problems,
    }


def console(stderr: bool = False):
    """A rich console; 200 columns wide when not a terminal (logs, pipes), so tables stay readable."""
    import sys

    from rich.console import Console

    tty = (sys.stderr if stderr else sys.stdout).isatty()
    return Console(stderr=stderr, width=None if tty else 200)


def print_status(res: ScanResult, root: Path, all_rows: bool = False) -> None:
    from rich.table import Table

    con = console()
    c = counts(res)
    tab = Table(
        "session", "subject", "motion", "trial", "calibration", *STAGES, "why", title=f"{root}", show_lines=False
    )
    shown = 0
    style = {"done": "green", "todo": "yellow", "failed": "red", "blocked": "magenta"}
    for rel, r in sorted(res.sessions.items()):
        if r["kind"] != "trial":
            continue
        st = r["stages"]
        if not all_rows and all(d["state"] == "done" for d in st.values()):
            continue
        why = "; ".join(f"{s}: {d['reason']}" for s, d in st.items() if d["state"] != "done" and d["reason"])
        if r["problem"] and why.count(r["problem"]) > 1:
            why = r["problem"]
        tab.add_row(
            rel,
            r["subject"],
            r["motion"],
            str(r["trial"]),
            r["calibration"] or "-",
            *(f"[{style[st[s]['state']]}]{st[s]['state']}[/]" for s in STAGES),
            why,
        )
        shown += 1
    if shown:
        con.print(tab)
    for k, v in sorted(res.skipped.items()):
        con.print(f"skipped {k}: {v}")
    for p in res.problems:
        con.print(f"[red]problem:[/] {p}")
    con.print(
        f"{c['trials']} trials: stages done {c['done']}, to do {c['todo']}, failed {c['failed']}, "
        f"blocked {c['blocked']}; {c['skipped']} folders skipped; {c['calibrations']} calibration file(s)"
        + ("" if c["todo"] or c["failed"] or c["blocked"] else " — everything is up to date")
    )
