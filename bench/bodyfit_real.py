"""Bone lengths from depth alone (tracker/bodyfit.py) against the reference skeleton's median bones.

For every imported session (``kinlab import utd-mhad``) the bones are fitted from its first depth
frames and compared, bone by bone, with the median over all of that subject's sessions of the
reference skeleton's (Kinect SDK) bone lengths (tracker/bodymodel.py). Prints per subject the
median fitted length, the reference, and the relative error; and the share of bones within 10 %:
for the anatomical fit (the capsule model's joints), for the Kinect SDK joint convention with its
factors fitted on the *other* subject (the honest score: the factors never see the subject scored),
and with the factors shipped in tracker/bodyfit.py (fitted on S1, so only S2's row is held out).
Also prints the factors fitted on each subject (the code form of CONVENTIONS["kinect-sdk"]).

    .venv/bin/python bench/bodyfit_real.py /tmp/utd [--sessions S1_A01_T1,...] [--json fits.json] [--from-json fits.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

MEASURED = ("P-RH", "P-N", "N-H", "N-RS", "RS-RE", "RE-RW", "RH-RK", "RK-RA", "LS-LE", "LE-LW", "LH-LK", "LK-LA")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path)
    ap.add_argument("--sessions", default="")
    ap.add_argument("--json", type=Path, help="write the per-session anatomical fits and reference bones here")
    ap.add_argument("--from-json", type=Path, help="score the fits of an earlier --json run (no fitting)")
    ap.add_argument(
        "--factors-out",
        type=Path,
        help="write {subject: SDK factors fitted on the other subject} (for bench/track_real.py --sdk-factors)",
    )
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from tracker import bodyfit, bodymodel
    from tracker import inputs as tin

    want = set(filter(None, args.sessions.split(",")))
    t0 = time.time()
    if args.from_json:
        doc = json.loads(args.from_json.read_text())
        fitted, refb = doc["fitted"], doc["reference"]
    else:
        sessions = sorted(
            p for p in args.root.iterdir() if (p / "capture.mcap").is_file() and (not want or p.name in want)
        )
        print(
            f"# bench/bodyfit_real.py {args.root}: {len(sessions)} sessions; load {os.getloadavg()[0]:.1f}", flush=True
        )
        fitted, ref = {}, {}
        with threadpool_limits(1):
            for s in sessions:
                sub = tin.session_facts(s).get("subject", "?")
                gt = tin.read_ground_truth(s) or {}
                if gt:
                    ref.setdefault(sub, []).append(np.stack([gt[k] for k in sorted(gt)]))
                K, D = tin.capture_camera(s)
                t1 = time.time()
                dims = bodyfit.dims_from_session(s, K, D, sub, convention="anatomical")
                fitted.setdefault(sub, []).append({b: float(v) for b, v in dims.length.items()})
                print(
                    f"{s.name}: "
                    + " ".join(f"{b} {dims.length[b] * 1000:.0f}" for b in MEASURED)
                    + f"  ({time.time() - t1:.1f} s)",
                    flush=True,
                )
        refb = {sub: bodymodel.bone_lengths_from_reference(np.concatenate(ref[sub])) for sub in ref}
        if args.json:
            args.json.write_text(json.dumps({"fitted": fitted, "reference": refb}, indent=1))
    print()
    med = {sub: {b: float(np.median([d[b] for d in fitted[sub]])) * 1000 for b in MEASURED} for sub in fitted}
    factors = {sub: sdk_factors(med[sub], refb.get(sub, {})) for sub in fitted if sub in refb}
    if args.factors_out and len(factors) == 2:
        s1, s2 = sorted(factors)
        args.factors_out.write_text(json.dumps({s1: factors[s2], s2: factors[s1]}, indent=1))
    for sub in sorted(factors):
        print(
            f"convention fitted on {sub}: "
            + "{"
            + ", ".join(f'"{k}": ({f:.3f}, {o:.3f})' for k, (f, o) in factors[sub].items())
            + "}"
        )
    print()
    for sub in sorted(fitted):
        R = refb.get(sub, {})
        others = [o for o in factors if o != sub]
        cols = [("anatomical", {})]
        if others:
            cols.append((f"SDK convention, factors from {others[0]}", factors[others[0]]))
        cols.append(("SDK convention, shipped (fitted on S1)", bodyfit.CONVENTIONS["kinect-sdk"]))
        print(f"## {sub}: {len(fitted[sub])} sessions (median of the per-session fits) vs reference median")
        print("| bone | reference (mm) | " + " | ".join(f"{n} (mm, error)" for n, _ in cols) + " |")
        print("|---" * (len(cols) + 2) + "|")
        ok = [0] * len(cols)
        for b in MEASURED:
            r = R.get(b)
            cells = []
            for k, (_n, fac) in enumerate(cols):
                f = group_factor(fac, b, med[sub][b])
                e = (f - r) / r if r else float("nan")
                ok[k] += abs(e) <= 0.10
                cells.append(f"{f:.0f} ({e * 100:+.1f} %)")
            print(f"| {b} | {r:.0f} | " + " | ".join(cells) + " |")
        print("| within 10 % | | " + " | ".join(f"**{k}/{len(MEASURED)}**" for k in ok) + " |\n")
    print(f"wall {time.time() - t0:.0f} s, load {os.getloadavg()[0]:.1f}")
    return 0


def group_factor(conv: dict, bone: str, anatomical_mm: float) -> float:
    """The bone's length (mm) in convention ``conv``."""
    from tracker import bodyfit

    return bodyfit.convention_length(conv, bone, anatomical_mm / 1000.0) * 1000.0


def sdk_factors(med: dict, ref: dict) -> dict:
    """The Kinect SDK convention fitted on one subject: per group of bodyfit.CONVENTION_FORM["kinect-sdk"], the
    reference's median bone over the depth fit's median bone ("x"; both sides: the mean ratio) or their
    difference in m ("+")."""
    from tracker import bodyfit

    out = {}
    for g in bodyfit.GROUPS:
        form = bodyfit.CONVENTION_FORM["kinect-sdk"].get(g[0])
        bones = [b for b in g if b in ref and b in med and med[b] > 0]
        if form is None or not bones:
            continue
        if form == "x":
            out[g[0]] = (float(np.mean([ref[b] / med[b] for b in bones])), 0.0)
        else:
            out[g[0]] = (1.0, float(np.mean([ref[b] - med[b] for b in bones])) / 1000.0)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
