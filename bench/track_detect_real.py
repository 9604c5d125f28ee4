"""Body-part detection on real Kinect v1 depth (UTD-MHAD): precision / recall per class, CPU ms/frame.

The detector runs alone (no tracker), exactly as on a session: pre-segmented depth (only the
person is non-zero, no background clip), K of the 320×240 image, identities from temporal
association with the previous frame's detections. Reference (the Kinect SDK skeleton of the
same frames, ../shared/data/SOURCES.md): head = SDK head, hand = SDK hand joint, foot = SDK
foot joint. The SDK places joints inside the body (~66 mm behind the surface); the detector
reports surface points: each detection is moved back (along z) by the tracker's default depth
suppression of its part (head 9 cm, hands 2.5 cm, feet 4 cm; ``skeleton.default_dims``), as
bench/track_detect.py does with the virtual subject's own.

20 cm rule, class rule (either hand / either foot): recall = reference parts in view with a
detection of their class within 20 cm / reference parts in view; precision = detections
within 20 cm of an in-view reference part of their class / all detections of that class.

A second table scores only the reference parts that lie on the observed body (within 10 cm of a
depth point of the person; a detection not within 20 cm of one of those but within 35 cm of an
off-body part is left out), with the share of in-view reference parts that do not: a diagnostic
of the reference (the SDK places a hand beside a forearm whose end the depth does not show, or off
the arm), not the target's rule.

    .venv/bin/python bench/track_detect_real.py [--data ../shared/data/utd_mhad] [--subjects 1,2]
        [--actions 1-27] [--set KEY=VALUE ...] [--per-action] [--png DIR]

The detector's hands are its default, the scored hands (tracker/hands.py); ``--set hand_source=shape``
scores the geodesic shape hands the tracker uses. The shipped tracker/hand_scorer.npz is fitted on
subjects 1–2, so its rows here are in-sample; the figures to expect on other people are
cross-subject: fit the scorer on one subject, score the other (``--set hand_model=`` a scorer file
written by scripts/train_hand_scorer.py):

    .venv/bin/python scripts/train_hand_scorer.py --subjects 1 --out /tmp/hs_s1.npz
    .venv/bin/python bench/track_detect_real.py --subjects 2 --set hand_model=/tmp/hs_s1.npz
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "tracker"))
import utd_load  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import skeleton as sk  # noqa: E402

# the detector sees the surface; the tracker's default body model puts the joint this far behind it
SUPPRESSION = np.asarray(sk.default_dims().suppression)[sk.ENDPOINT_INDEX]  # (5,) metres
CLASSES = {"head": (0,), "hand": (1, 2), "foot": (3, 4)}
NAMES = ("Hd", "RHd", "LHd", "RFt", "LFt")
ON_BODY_M = 0.10  # a reference part farther than this from every depth point of the person is off the body
OFF_BODY_NEAR_M = 0.35  # ... and a detection within this of it (and not near an on-body part) is about it


def parse_set(items: list[str], cfg: dt.DetectConfig) -> dt.DetectConfig:
    for kv in items:
        k, _, v = kv.partition("=")
        if not hasattr(cfg, k):
            sys.exit(f"--set {kv}: DetectConfig has no field {k!r}")
        cur = getattr(cfg, k)
        val = (v.lower() in ("1", "true", "yes")) if isinstance(cur, bool) else type(cur)(v)
        cfg = replace(cfg, **{k: val})
    return cfg


def score_frame(E: np.ndarray, R: np.ndarray, vis: np.ndarray, c: dict, on: np.ndarray | None = None) -> None:
    """Add one frame's counts. E (5, 3) detections (NaN: none); R (5, 3) reference; vis (5,) bool.

    on (5,) bool: score only the reference parts that lie on the observed body (:func:`on_body`) — a
    part off it is not to be found, and a detection is left out only where it is about such a part:
    not within 20 cm of an on-body part of its class but within OFF_BODY_NEAR_M of an off-body one
    (a detection farther from every part is a false one, as in the main table)."""
    for cname, ks in CLASSES.items():
        for k in ks:  # recall over reference parts in view
            if vis[k] and (on is None or on[k]):
                c[cname]["ref"] += 1
                d = [np.linalg.norm(E[j] - R[k]) for j in ks if np.all(np.isfinite(E[j]))]
                c[cname]["found"] += bool(d) and min(d) <= 0.20
        for j in ks:  # precision over detections
            if np.all(np.isfinite(E[j])):
                d_on = [np.linalg.norm(E[j] - R[k]) for k in ks if vis[k] and (on is None or on[k])]
                hit = bool(d_on) and min(d_on) <= 0.20
                if on is not None and not hit:
                    d_off = [np.linalg.norm(E[j] - R[k]) for k in ks if vis[k] and not on[k]]
                    if d_off and min(d_off) <= OFF_BODY_NEAR_M:
                        continue
                c[cname]["det"] += 1
                c[cname]["ok"] += hit


def on_body(depth_fg: np.ndarray, R: np.ndarray, vis: np.ndarray) -> np.ndarray:
    """(5,) bool: the reference part in view lies within ON_BODY_M (3D) of a depth point of the person
    (depth_fg (H, W) mm, 0 off the body: UTD-MHAD's pre-segmented frame, before the detector's own
    filtering; R moved to the surface by the part's suppression). A Kinect SDK
    hand beside a forearm whose end the depth does not show, or placed off the arm, is not."""
    v, u = np.nonzero(depth_fg[::2, ::2])
    out = np.zeros(5, bool)
    if not v.size:
        return out
    z = depth_fg[2 * v, 2 * u] / 1000.0
    P = dt.backproject(2 * u, 2 * v, z, utd_load.K, None)
    for k in np.flatnonzero(vis):
        q = R[k] - np.array([0.0, 0.0, SUPPRESSION[k]])
        out[k] = float(np.min(np.sum((P - q) ** 2, axis=1))) <= ON_BODY_M**2
    return out


def score_candidates(C: np.ndarray, R: np.ndarray, vis: np.ndarray, c: dict) -> None:
    """'any': a reference part in view with any candidate (whatever its class or identity) within 20 cm."""
    for cname, ks in CLASSES.items():
        for k in ks:
            if vis[k] and len(C):
                Q = C + np.array([0.0, 0.0, SUPPRESSION[k]])
                c[cname]["any"] += bool(np.min(np.linalg.norm(Q - R[k], axis=1)) <= 0.20)


def new_counts() -> dict:
    return {n: {"ref": 0, "found": 0, "det": 0, "ok": 0, "any": 0} for n in CLASSES}


def add(a: dict, b: dict) -> None:
    for n in CLASSES:
        for k in a[n]:
            a[n][k] += b[n][k]


def pr(c: dict) -> tuple[float, float]:
    return c["ok"] / max(c["det"], 1), c["found"] / max(c["ref"], 1)


def overlay(path: Path, det: dt.Detections, R: np.ndarray) -> None:
    import cv2

    m = det.mask
    img = np.zeros(m.shape + (3,), np.uint8)
    d = det.depth.astype(float)
    if m.any():
        lo, hi = d[m].min(), d[m].max()
        img[..., :] = (m * (40 + 180 * (hi - d) / max(hi - lo, 1)))[..., None].astype(np.uint8)
    for u, v in det.candidates_px:
        cv2.circle(img, (int(u), int(v)), 5, (0, 255, 255), 1)
    for k in range(5):
        if np.all(np.isfinite(det.endpoint_px[k])):
            u, v = det.endpoint_px[k]
            cv2.circle(img, (int(u), int(v)), 3, (0, 0, 255), -1)
            cv2.putText(img, NAMES[k], (int(u) + 4, int(v)), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (0, 0, 255), 1)
    for q in dt.project(R, utd_load.K):
        if np.all(np.isfinite(q)):
            cv2.drawMarker(img, (int(q[0]), int(q[1])), (255, 0, 255), cv2.MARKER_CROSS, 6)
    cv2.imwrite(str(path), cv2.resize(img, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "utd_mhad")
    ap.add_argument("--subjects", default="1,2")
    ap.add_argument("--actions", default="1-27")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--per-action", action="store_true")
    ap.add_argument(
        "--foot-ref", choices=("foot", "ankle"), default="foot", help="the SDK joint a foot detection is scored against"
    )
    ap.add_argument("--png", type=Path, default=None, help="overlay of every 10th frame of each sequence")
    a = ap.parse_args()
    if not a.data.is_dir():
        sys.exit(f"track_detect_real: {a.data} not found (UTD-MHAD, ../shared/data/SOURCES.md); pass --data")
    lo, _, hi = a.actions.partition("-")
    actions = range(int(lo), int(hi or lo) + 1)
    subjects = [int(s) for s in a.subjects.split(",")]
    cfg = parse_set(a.set, dt.DetectConfig())
    if a.png:
        a.png.mkdir(parents=True, exist_ok=True)
    print(
        f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} (shared)"
        + (f"; overrides {', '.join(a.set)}" if a.set else "")
    )
    cpu = []
    tot, tot_on, off = {}, {}, {}
    for s in subjects:
        tot[s], tot_on[s], off[s] = new_counts(), new_counts(), np.zeros(5)
        for act in actions:
            depth, cam = utd_load.load(a.data, act, s)
            ref = utd_load.reference_parts(cam, a.foot_ref)
            vis = utd_load.in_view(ref)
            c = new_counts()
            prev = np.full((5, 3), np.nan)
            for t in range(len(depth)):
                c0 = time.process_time()
                det = dt.detect(depth[t], utd_load.K, None, prev, None, cfg)
                cpu.append(time.process_time() - c0)
                prev = np.where(np.isfinite(det.endpoints), det.endpoints, prev)
                E = det.endpoints.copy()
                E[:, 2] += SUPPRESSION
                score_frame(E, ref[t], vis[t], c)
                on = on_body(depth[t], ref[t], vis[t])  # the person as the sensor gave it (pre-segmented)
                score_frame(E, ref[t], vis[t], tot_on[s], on)
                off[s] += vis[t] & ~on
                score_candidates(det.candidates, ref[t], vis[t], c)
                if a.png and t % 10 == 0:
                    overlay(a.png / f"a{act:02d}_s{s}_f{t:03d}.png", det, ref[t])
            add(tot[s], c)
            if a.per_action:
                print(
                    f"  s{s} a{act:2d} " + "  ".join(f"{n} {pr(c[n])[0]:.2f}/{pr(c[n])[1]:.2f}" for n in CLASSES),
                    flush=True,
                )
    print(
        f"\nUTD-MHAD, 20 cm rule (class rule), P / R per class; actions {a.actions}; "
        f"reference: SDK head, hand, {a.foot_ref}"
    )
    print(f"{'subject':<8}" + "".join(f"{n + ' P':>8}{n + ' R':>8}" for n in CLASSES) + f"{'frames':>8}")
    allc = new_counts()
    for s in subjects:
        add(allc, tot[s])
        print(
            f"{'s' + str(s):<8}"
            + "".join(f"{pr(tot[s][n])[0]:8.3f}{pr(tot[s][n])[1]:8.3f}" for n in CLASSES)
            + f"{tot[s]['head']['ref']:8d}"
        )
    print(f"{'all':<8}" + "".join(f"{pr(allc[n])[0]:8.3f}{pr(allc[n])[1]:8.3f}" for n in CLASSES))
    print(
        "R(any): a reference part in view with any candidate (no class, no identity) within 20 cm: "
        + ", ".join(
            f"{n} " + "/".join(f"{tot[s][n]['any'] / max(tot[s][n]['ref'], 1):.3f}" for s in subjects) for n in CLASSES
        )
        + " (per subject)"
    )
    print(
        f"reference parts on the observed body only (within {ON_BODY_M * 100:.0f} cm of a depth point of the person; "
        "not the target's rule, a diagnostic of the reference): P / R"
    )
    for s in subjects:
        share = " ".join(f"{n} {off[s][list(ks)].sum() / max(tot[s][n]['ref'], 1):.3f}" for n, ks in CLASSES.items())
        print(
            f"{'s' + str(s):<8}"
            + "".join(f"{pr(tot_on[s][n])[0]:8.3f}{pr(tot_on[s][n])[1]:8.3f}" for n in CLASSES)
            + f"   share of the in-view reference off the body: {share}"
        )
    cpu = np.array(cpu) * 1000
    print(
        f"CPU ms/frame at 320x240 (detect, one core): median {np.median(cpu):.2f}, p90 {np.percentile(cpu, 90):.2f}, "
        f"mean {cpu.mean():.2f}; load now {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
