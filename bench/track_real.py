"""Tracking benchmark on real Kinect v1 depth of people (UTD-MHAD, imported with ``kinlab import``).

Every session of a folder made by ``kinlab import utd-mhad`` is tracked with kinlab's own
``kinlab track`` code (``tracker.track_session.run``; no video) and scored against the
reference skeleton it carries (the Kinect SDK's, ``groundtruth.mcap``). Beside each OAE:

* ``still``: the tracker's own first-frame estimate held for every frame (same model, same
  bone lengths: the model's fitting error counts for both) — the baseline a tracker must beat;
* ``ref``: the first frame's reference pose held;
* the same on the moving joints alone (reference moving > 10 cm within the sequence);
* ``offset``: OAE after removing a constant per-joint offset (tracked − reference, camera frame)
  fitted on the *other* subject (what the SDK's own joint placement differs by, systematically).

    .venv/bin/python bench/track_real.py /tmp/utd [--init truth|auto] [--subject-from reference|depth]
        [--sessions S1_A05_T1,...] [--json out.json] [--seed 0]
    .venv/bin/python bench/track_real.py --compare BEFORE.json AFTER.json [BEFORE2.json AFTER2.json ...]

``--compare`` tracks nothing: it prints the per-action table (OAE before → after per subject, for
each pair of ``--json`` outputs, e.g. one pair per seed), each pair's means, wins over the still
pose and worst action, and the actions above 12 cm.

``/tmp/utd`` from ``kinlab import utd-mhad ../shared/data/utd_mhad -o /tmp/utd``. Prints the machine
and its load; speed is frames per CPU second of detection + filter (one thread).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def machine() -> str:
    return f"{platform.node()} {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}"


def compare(paths: list[Path], bound: float = 0.12) -> int:
    """Per-action table of pairs of ``--json`` outputs (before, after); see the module docstring."""
    if not paths or len(paths) % 2:
        print("--compare needs pairs of JSON files: BEFORE AFTER [BEFORE AFTER ...]", file=sys.stderr)
        return 2
    runs = []
    for p in paths:
        try:
            doc = json.loads(Path(p).read_text())
            rows = {(r["subject"], r["motion"]): r for r in doc["rows"]}
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"{p}: not a bench/track_real.py --json output ({e})", file=sys.stderr)
            return 2
        seed = doc.get("args", {}).get("seed", "?")
        runs.append((Path(p).name, seed, rows))
    pairs = [(runs[i], runs[i + 1]) for i in range(0, len(runs), 2)]
    subs = sorted({k[0] for _, _, rows in runs for k in rows})
    motions = sorted({k[1] for _, _, rows in runs for k in rows})
    cm = lambda r: "-" if r is None or r.get("oae") is None else f"{r['oae'] * 100:.1f}"  # noqa: E731
    head = [f"{sub} seed {b[1]}" for b, _ in pairs for sub in subs]
    print("| action | " + " | ".join(head) + " |")
    print("|---|" + "---|" * len(head))
    for m in motions:
        cells = []
        for b, a in pairs:
            for sub in subs:
                rb, ra = b[2].get((sub, m)), a[2].get((sub, m))
                mark = " **>12**" if ra is not None and ra.get("oae") is not None and ra["oae"] > bound else ""
                cells.append(f"{cm(rb)} → {cm(ra)}{mark}")
        print(f"| {m} | " + " | ".join(cells) + " |")
    print()
    for b, a in pairs:
        for sub in subs:
            for name, seed, rows in (b, a):
                R = [r for (s_, _m), r in rows.items() if s_ == sub and r.get("oae") is not None]
                if not R:
                    continue
                wins = sum(r["oae"] < r["oae_still"] for r in R)
                worst = max(R, key=lambda r: r["oae"])
                over = [r["motion"] for r in R if r["oae"] > bound]
                print(
                    f"{name} (seed {seed}) {sub}: mean OAE {np.mean([r['oae'] for r in R]) * 100:.2f} cm, "
                    f"beats the still pose {wins}/{len(R)}, worst {worst['motion']} {worst['oae'] * 100:.1f}, "
                    f"above {bound * 100:.0f} cm: {', '.join(over) or 'none'}"
                )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path, nargs="?")
    ap.add_argument("--compare", type=Path, nargs="+", metavar="JSON", help="per-action table of --json pairs")
    ap.add_argument("--init", default="truth", choices=("truth", "auto"))
    ap.add_argument("--subject-from", default="reference", choices=("reference", "depth"))
    ap.add_argument("--sessions", default="")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    ap.add_argument(
        "--static-background",
        action="store_true",
        help="remove the static scene estimated from each sequence (kinlab track --static-background)",
    )
    ap.add_argument(
        "--sdk-factors",
        type=Path,
        help="with --subject-from depth: JSON {subject: Kinect SDK joint-convention factors} used for that "
        "subject's sessions instead of the shipped ones (bench/bodyfit_real.py --factors-out: fitted on the other "
        "subject, so no subject is scored with factors fitted on itself)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a PFConfig field for this run, e.g. --set coverage_points=160, or a DetectConfig field, e.g. "
        "--set hand_source=scored (repeatable)",
    )
    args = ap.parse_args(argv)
    if args.compare:
        return compare(args.compare)
    if args.root is None:
        ap.error("the session folder (root) is needed unless --compare is given")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from threadpoolctl import threadpool_limits

    from tracker import inputs as tin
    from tracker import metrics, track_session
    from tracker.outputs import read_tracked_joints

    over, det_over = {}, {}
    from tracker.detect import DetectConfig
    from tracker.pf import PFConfig

    for kv in args.set:
        k, v = kv.split("=", 1)
        if not hasattr(PFConfig(), k) and hasattr(DetectConfig(), k):  # a detector field, e.g. hand_source=scored
            cur = getattr(DetectConfig(), k)
            det_over[k] = (v.lower() in ("1", "true", "yes")) if isinstance(cur, bool) else type(cur)(v)
            continue
        if not hasattr(PFConfig(), k):
            print(f"--set {kv}: neither PFConfig nor DetectConfig has a field {k!r}", file=sys.stderr)
            return 2
        cur = getattr(PFConfig(), k)
        if isinstance(cur, tuple):  # e.g. particles=0.6: every count scaled
            over[k] = tuple(max(1, round(c * float(v))) for c in cur)
        else:
            over[k] = type(cur)(float(v) if "." in v else int(v))
    want = set(filter(None, args.sessions.split(",")))
    sessions = sorted(p for p in args.root.iterdir() if (p / "capture.mcap").is_file() and (not want or p.name in want))
    if not sessions:
        print(f"no sessions in {args.root}", file=sys.stderr)
        return 2
    print(
        f"# bench/track_real.py {args.root} init={args.init} subject-from={args.subject_from} seed={args.seed} "
        f"static-background={args.static_background} "
        f"set={over} detect={det_over}; "
        f"{machine()}",
        flush=True,
    )
    rows, per = [], {}
    t0 = time.time()
    from tracker import bodyfit

    sdk_factors = json.loads(args.sdk_factors.read_text()) if args.sdk_factors else None
    shipped = dict(bodyfit.CONVENTIONS["kinect-sdk"])
    with threadpool_limits(1):
        for k, s in enumerate(sessions, 1):
            if sdk_factors is not None:
                sub = tin.session_facts(s).get("subject", "?")
                bodyfit.CONVENTIONS["kinect-sdk"] = dict(sdk_factors.get(sub, shipped))
            doc = track_session.run(
                s,
                init=args.init,
                seed=args.seed,
                video=False,
                progress=False,
                force=True,
                subject_from=args.subject_from,
                pf_overrides=over or None,
                static_background=args.static_background,
                detect_overrides=det_over or None,
            )
            frames, J = read_tracked_joints(s)
            gt = tin.read_ground_truth(s) or {}
            G = np.stack([gt.get(int(f), np.full((14, 3), np.nan)) for f in frames])
            facts = tin.session_facts(s)
            r = {
                "session": s.name,
                "subject": facts.get("subject", "?"),
                "motion": facts.get("motion", "?"),
                "frames": doc["frames"],
                "fps_cpu": doc["fps_cpu"],
                **{
                    k2: doc.get(k2)
                    for k2 in (
                        "oae",
                        "oae_still",
                        "oae_ref_still",
                        "oae_moving",
                        "oae_still_moving",
                        "oae_ref_still_moving",
                        "moving_joints",
                    )
                },
                "jae": doc.get("jae"),
            }
            rows.append(r)
            per[s.name] = (J, G)
            f = lambda v: "  -  " if v is None else f"{v * 100:5.1f}"  # noqa: E731
            print(
                f"{s.name:12s} OAE {f(r['oae'])} still {f(r['oae_still'])} ref {f(r['oae_ref_still'])} | moving "
                f"{f(r['oae_moving'])} still {f(r['oae_still_moving'])}  {r['fps_cpu']:.0f} fps/CPU  "
                f"[{k}/{len(sessions)}, {time.time() - t0:.0f} s]",
                flush=True,
            )
    # per-joint offset fitted on the other subject
    subs = sorted({r["subject"] for r in rows})
    off = {}
    for sub in subs:
        E = [per[r["session"]][0] - per[r["session"]][1] for r in rows if r["subject"] == sub]
        off[sub] = np.nanmean(np.concatenate(E), axis=0) if E else np.zeros((14, 3))
    for r in rows:
        others = [o for o in subs if o != r["subject"]]
        J, G = per[r["session"]]
        if others:
            o = np.mean([off[x] for x in others], axis=0)
            r["oae_offset"] = float(metrics.score(J - o[None], G).oae)
        else:
            r["oae_offset"] = None
    print()
    print(
        "| subject | OAE | offset-corrected | still pose | first reference held | beats still (all) | "
        "beats still (moving joints) | worst action | fps/CPU |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for sub in subs + ["all"]:
        R = [r for r in rows if sub == "all" or r["subject"] == sub]
        m = lambda key: np.mean([r[key] for r in R if r[key] is not None]) * 100  # noqa: E731
        wins = sum(r["oae"] < r["oae_still"] for r in R)
        mv = [r for r in R if r["oae_moving"] is not None]
        wins_m = sum(r["oae_moving"] < r["oae_still_moving"] for r in mv)
        worst = max(R, key=lambda r: r["oae"])
        fps = np.median([r["fps_cpu"] for r in R])
        print(
            f"| {sub} | {m('oae'):.2f} | {m('oae_offset') if any(r['oae_offset'] is not None for r in R) else float('nan'):.2f} "
            f"| {m('oae_still'):.2f} | {m('oae_ref_still'):.2f} | {wins}/{len(R)} | {wins_m}/{len(mv)} | "
            f"{worst['session']} {worst['oae'] * 100:.1f} | {fps:.0f} |"
        )
    losers = [r["session"] for r in rows if r["oae"] >= r["oae_still"]]
    print(f"\nloses to the still pose: {', '.join(losers) or 'none'}")
    print(f"machine at the end: {machine()}; wall {time.time() - t0:.0f} s")
    if args.json:
        args.json.write_text(
            json.dumps({"rows": rows, "machine": machine(), "args": vars(args)}, default=str, indent=1)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
