"""Bone lengths from depth alone (tracker/bodyfit.py) against the reference skeleton's median bones.

For every imported session (``kinlab import utd-mhad``) the bones are fitted from its first depth
frames and compared, bone by bone, with the median over all of that subject's sessions of the
reference skeleton's (Kinect SDK) bone lengths (tracker/bodymodel.py). Prints per subject the
median fitted length, the reference, and the relative error; and the share of bones within 10 %.

    .venv/bin/python bench/bodyfit_real.py /tmp/utd [--sessions S1_A01_T1,...]
"""

from __future__ import annotations

import argparse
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
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from tracker import bodyfit, bodymodel
    from tracker import inputs as tin

    want = set(filter(None, args.sessions.split(",")))
    sessions = sorted(p for p in args.root.iterdir() if (p / "capture.mcap").is_file() and (not want or p.name in want))
    print(f"# bench/bodyfit_real.py {args.root}: {len(sessions)} sessions; load {os.getloadavg()[0]:.1f}", flush=True)
    fitted, ref = {}, {}
    t0 = time.time()
    with threadpool_limits(1):
        for s in sessions:
            sub = tin.session_facts(s).get("subject", "?")
            gt = tin.read_ground_truth(s) or {}
            if gt:
                ref.setdefault(sub, []).append(np.stack([gt[k] for k in sorted(gt)]))
            K, D = tin.capture_camera(s)
            t1 = time.time()
            dims = bodyfit.dims_from_session(s, K, D, sub)
            fitted.setdefault(sub, []).append(dims.length)
            print(
                f"{s.name}: "
                + " ".join(f"{b} {dims.length[b] * 1000:.0f}" for b in MEASURED)
                + f"  ({time.time() - t1:.1f} s)",
                flush=True,
            )
    print()
    for sub in sorted(fitted):
        R = bodymodel.bone_lengths_from_reference(np.concatenate(ref[sub])) if sub in ref else {}
        print(f"## {sub}: {len(fitted[sub])} sessions (median of the per-session fits) vs reference median")
        print("| bone | from depth (mm) | reference (mm) | error |")
        print("|---|---|---|---|")
        ok = 0
        for b in MEASURED:
            f = float(np.median([d[b] for d in fitted[sub]])) * 1000
            r = R.get(b)
            e = (f - r) / r if r else float("nan")
            ok += abs(e) <= 0.10
            print(f"| {b} | {f:.0f} | {r:.0f} | {e * 100:+.1f} % |")
        print(f"within 10 %: {ok}/{len(MEASURED)} bones\n")
    print(f"wall {time.time() - t0:.0f} s, load {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
