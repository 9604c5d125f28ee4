"""Benchmark: the virtual lab's person against real Kinect v1 people (UTD-MHAD), same distance and resolution.

Real: imported UTD-MHAD sessions (``kinlab import utd-mhad``; 320×240, background removed, so every
non-zero pixel is the person; fx = 285.63 px; subjects at ~2.5–3.5 m).
Virtual: labsim trials (``labsim.world.TrialWorld`` — what ``kinlab sim trial`` records; the person stands
~3 m from the camera), 640×480 depth subsampled to 320×240 (every 2nd row/column, fx/2), the person
segmented from the raw depth by the trial's own empty-room background clip (valid and ≥ 100 mm nearer
than the background median), largest 8-connected component — the raw depth, no filtering.

Metrics (per frame, median over frames; lengths in mm through z_median/fx so both resolutions compare):
- depth steps on the body: horizontal/vertical neighbour pairs inside the eroded silhouette, |Δz| in
  units of the disparity quantisation step q(z) = z²·(1/8 px)/fb (fb = 43.5 px·m, ≈ 2.87e-3·z² m):
  share of pairs with Δ = 0, 1 step, 2 steps, ≥ 3 steps; and the median gap between distinct depth
  values on the body (mm) against q(z_median);
- matching outliers: share of body pixels ≥ 2 steps off their 5×5 median (and the same on flat surfaces of
  the real room recording, tests/data/oni, against labsim's room: a sensor-only check without clothing);
- holes: share of invalid pixels inside the filled silhouette, split into holes ≤ 50×50 mm and larger
  enclosed regions (the gap between the legs when the feet merge);
- boundary roughness: std (mm) of the outer contour's distance to the same contour smoothed along its
  length (Gaussian σ = 40 mm of arc), and perimeter / convex-hull perimeter;
- limb thickness: widths 2·DT at ridge pixels of the distance transform (local maxima), mm, 10th and 25th
  percentile (the thin parts: forearms, hands, shins).

Usage: .venv/bin/python bench/sim_vs_real.py [--utd /tmp/utd] [--frames 12] [--write-doc]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from labsim import kinect  # noqa: E402

REAL_FX = 285.63
REAL_SESSIONS = ["S1_A01_T1", "S1_A05_T1", "S1_A09_T1", "S1_A22_T1", "S2_A01_T1", "S2_A05_T1", "S2_A09_T1", "S2_A22_T1"]
SIM_TRIALS = [("S1", "M02"), ("S2", "M05"), ("S3", "M19"), ("S4", "M11")]
FB = kinect.KinectModel().fb
DSTEP = kinect.KinectModel().disp_step


def qstep(z_m: np.ndarray | float) -> np.ndarray:
    """Depth step (m) of one disparity quantum at depth z (m)."""
    z = np.asarray(z_m, float)
    return z * z * DSTEP / FB


def largest_component(mask: np.ndarray) -> np.ndarray:
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(mask.shape, bool)
    return lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def frame_metrics(depth: np.ndarray, person: np.ndarray, fx: float) -> dict | None:
    """Metrics of one frame. depth (H, W) uint16 mm; person (H, W) bool (valid person pixels)."""
    if person.sum() < 300:
        return None
    cs, _ = cv2.findContours(person.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(cs, key=cv2.contourArea)
    sil = np.zeros(person.shape, np.uint8)
    cv2.drawContours(sil, [c], -1, 1, thickness=-1)
    sil = sil.astype(bool)
    zmed = float(np.median(depth[person])) / 1000.0
    mm_per_px = zmed * 1000.0 / fx
    out = {"z_m": zmed, "holes": float((sil & (depth == 0)).sum() / sil.sum())}
    # enclosed invalid regions: small ones (≤ 50×50 mm) are sensor holes; large ones are background enclosed by
    # the body (the gap between legs closed by merged feet, an arm on the hip)
    h = (sil & (depth == 0)).astype(np.uint8)
    n, lab, st, _ = cv2.connectedComponentsWithStats(h, connectivity=4)
    small = np.isin(lab, 1 + np.flatnonzero(st[1:, cv2.CC_STAT_AREA] * mm_per_px**2 <= 2500.0))
    out["holes_small"] = float(small.sum() / sil.sum())
    out["holes_large"] = out["holes"] - out["holes_small"]
    out["resid2"] = outlier_share(depth, person.astype(np.uint8))
    # depth steps inside the eroded silhouette, in units of the local quantisation step
    inner = cv2.erode(person.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    d = depth.astype(np.float64)
    ks = []
    for a, b, ma, mb in ((d[:, 1:], d[:, :-1], inner[:, 1:], inner[:, :-1]), (d[1:], d[:-1], inner[1:], inner[:-1])):
        ok = ma & mb
        dz = np.abs(a[ok] - b[ok])
        q = qstep(0.5e-3 * (a[ok] + b[ok])) * 1000.0
        ks.append(np.round(dz / q))
    k = np.concatenate(ks)
    k = k[k < 20]  # steps across a fold/limb edge are not quantisation
    for j, name in ((0, "step0"), (1, "step1"), (2, "step2")):
        out[name] = float(np.mean(k == j))
    out["step3"] = float(np.mean(k >= 3))
    u = np.unique(depth[inner])
    gaps = np.diff(u)
    gaps = gaps[gaps < 3 * qstep(zmed) * 1000]
    out["gap_mm"] = float(np.median(gaps)) if gaps.size else np.nan
    out["q_mm"] = float(qstep(zmed) * 1000)
    # boundary roughness
    p = c[:, 0, :].astype(np.float64)
    sig = max(40.0 / mm_per_px, 1.0)
    r = int(3 * sig) + 1
    g = np.exp(-0.5 * (np.arange(-r, r + 1) / sig) ** 2)
    g /= g.sum()
    if len(p) > 2 * r + 1:
        pp = np.concatenate([p[-r:], p, p[:r]])
        sm = np.stack([np.convolve(pp[:, i], g, mode="valid") for i in range(2)], 1)
        out["edge_std_mm"] = float(np.std(np.linalg.norm(p - sm, axis=1)) * mm_per_px)
        out["edge_rms_mm"] = float(np.sqrt(np.mean(np.sum((p - sm) ** 2, 1))) * mm_per_px)
    hull = cv2.convexHull(c)
    out["perim_ratio"] = float(cv2.arcLength(c, True) / max(cv2.arcLength(hull, True), 1.0))
    # limb thickness from the distance transform's ridge
    dt = cv2.distanceTransform(sil.astype(np.uint8), cv2.DIST_L2, 5)
    ridge = (dt >= cv2.dilate(dt, np.ones((3, 3), np.uint8))) & (dt >= 1.5)
    w = 2 * dt[ridge] * mm_per_px
    out["w10_mm"], out["w25_mm"] = (
        (float(np.percentile(w, 10)), float(np.percentile(w, 25))) if w.size else (np.nan,) * 2
    )
    return out


def outlier_share(depth: np.ndarray, region: np.ndarray) -> float:
    """Share of pixels of ``region`` (eroded by 3 px, all valid around) whose depth is ≥ 2 quantisation steps
    (|r| ≥ 1.5 q(z)) but < 10 steps off the 5×5 median: matching outliers, not edges."""
    inner = cv2.erode(((depth > 0) & region.astype(bool)).astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    if not inner.any():
        return np.nan
    med = cv2.medianBlur(np.ascontiguousarray(depth), 5).astype(np.float64)
    r = (depth[inner] - med[inner]) / (qstep(depth[inner] / 1000.0) * 1000.0)
    r = r[np.abs(r) < 10]
    return float(np.mean(np.abs(r) >= 1.5))


def room_outliers(model: kinect.KinectModel | None, n: int = 6) -> float:
    """outlier_share on flat surfaces at 2.0–3.6 m of the real room recording (model None) or the simulated room."""
    import sim_realism as sr

    D = sr.read_real(sr.ONI)[0][:n] if model is None else sr.simulate(n, model=model)
    hits = tot = 0
    for d in D:
        d = np.ascontiguousarray(d)
        med = cv2.medianBlur(d, 5).astype(np.float64)
        curv = np.abs(cv2.Laplacian(cv2.GaussianBlur(med, (0, 0), 2), cv2.CV_64F))
        q = qstep(np.maximum(d, 1) / 1000.0) * 1000.0
        flat = ((d > 2000) & (d < 3600) & (curv < 0.3 * q)).astype(np.uint8)
        s = outlier_share(d, flat)
        k = int(cv2.erode(((d > 0) & (flat > 0)).astype(np.uint8), np.ones((7, 7), np.uint8)).sum())
        hits, tot = hits + s * k, tot + k
    return hits / max(tot, 1)


def real_frames(utd: Path, sessions: list[str], n: int):
    """Yield (session, depth (240, 320) uint16, person mask) for n frames spread over each session."""
    from capture import topics
    from capture.session import SessionReader

    for s in sessions:
        with SessionReader(utd / s) as r:
            fr = [f.image for f in r.iter_frames(topics.DEPTH)]
        for i in np.linspace(0, len(fr) - 1, n).round().astype(int):
            d = fr[i]
            yield s, d, largest_component(d > 0)


def sim_frames(trials, n: int, model: kinect.KinectModel, seed: int = 0, seconds: float = 2.0, clothed: bool = True):
    """Yield (trial, depth (240, 320) uint16, person mask) — n frames of each virtual trial (``clothed``: the
    Kinect sees the clothes of labsim.body.CLOTHING_CAPS, as kinlab sim does; False: the skin body)."""
    from labsim.world import TrialWorld
    from tracker.detect import background_model

    for subj, mot in trials:
        w = TrialWorld(
            subject=subj, motion=mot, trial=1, seed=seed, seconds=seconds, background_seconds=0.2, kinect_model=model
        )
        w.clothed = clothed
        bg = background_model(np.stack([w.rig.frame(i, None, "background").depth for i in range(w.n_background)]))
        idx = set(w.n_background + np.linspace(0, w.n_trial - 1, n).round().astype(int))
        for i in sorted(idx):
            tm = float(w._motion_time(w.rig.exposure_ns(i)))
            d = w.rig.frame(i, w.body_prims_camera(tm), "trial").depth
            fg = (d > 0) & ((bg == 0) | (d.astype(np.int32) < bg.astype(np.int32) - 100))
            d2, fg2 = d[::2, ::2], fg[::2, ::2]
            yield f"{subj}_{mot}", np.where(fg2, d2, 0).astype(np.uint16), largest_component(fg2)


KEYS = [
    ("z_m", "median body depth (m)", "{:.2f}"),
    ("gap_mm", "gap between distinct body depths (mm)", "{:.1f}"),
    ("q_mm", "  model step 2.87e-3·z² at that depth (mm)", "{:.1f}"),
    ("step0", "neighbour pairs on body: Δz = 0 steps", "{:.3f}"),
    ("step1", "  Δz = 1 step", "{:.3f}"),
    ("step2", "  Δz = 2 steps", "{:.3f}"),
    ("step3", "  Δz ≥ 3 steps", "{:.3f}"),
    ("resid2", "body pixels ≥ 2 steps off their 5×5 median (matching outliers)", "{:.4f}"),
    ("room2", "room, flat surfaces 2.0–3.6 m (640×480): the same share", "{:.4f}"),
    ("holes", "invalid share inside the silhouette", "{:.4f}"),
    ("holes_small", "  in holes ≤ 50×50 mm (sensor holes)", "{:.4f}"),
    ("holes_large", "  in larger enclosed regions (leg gap closed by merged feet)", "{:.4f}"),
    ("edge_std_mm", "boundary roughness: std of distance to smoothed edge (mm)", "{:.2f}"),
    ("edge_rms_mm", "boundary roughness: rms distance to smoothed edge (mm)", "{:.2f}"),
    ("perim_ratio", "perimeter / convex-hull perimeter", "{:.2f}"),
    ("w10_mm", "limb thickness, 10th pct of ridge widths (mm)", "{:.0f}"),
    ("w25_mm", "limb thickness, 25th pct of ridge widths (mm)", "{:.0f}"),
]


def summarise(rows: list[dict]) -> dict:
    # shares of pixels: pooled means (mostly 0 per frame); geometry: medians over frames
    return {
        k: float((np.nanmean if k in MEANS else np.nanmedian)([r[k] for r in rows if k in r]))
        for k, _, _ in KEYS
        if k != "room2"
    }


MEANS = {"resid2", "holes", "holes_small", "holes_large"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--utd", type=Path, default=Path("/tmp/utd"), help="folder of imported UTD-MHAD sessions")
    ap.add_argument("--frames", type=int, default=10, help="frames per sequence / trial")
    ap.add_argument(
        "--before",
        action="store_true",
        help="also the model before issue 10's body/sensor step (no clothing, no gap fill) as a column",
    )
    ap.add_argument("--png", type=Path, default=None, help="write real (top) and virtual (bottom) frames to this PNG")
    ap.add_argument("--write-doc", action="store_true", help="write the table into docs/sensor-model.md")
    a = ap.parse_args(argv)
    if not (a.utd / REAL_SESSIONS[0] / "capture.mcap").is_file():
        print(
            f"error: {a.utd}/{REAL_SESSIONS[0]}/capture.mcap not found: import UTD-MHAD first "
            "(`kinlab import utd-mhad ../shared/data/utd_mhad -o /tmp/utd`)",
            file=sys.stderr,
        )
        return 2
    t0 = time.time()
    real = [m for _, d, p in real_frames(a.utd, REAL_SESSIONS, a.frames) if (m := frame_metrics(d, p, REAL_FX))]
    if a.png is not None:
        write_png(
            a.png,
            [d for _, d, _ in real_frames(a.utd, REAL_SESSIONS[1:4], 1)],
            [d for _, d, _ in sim_frames(SIM_TRIALS[:3], 1, kinect.KinectModel())]
            + ([d for _, d, _ in sim_frames(SIM_TRIALS[:3], 1, before_model(), clothed=False)] if a.before else []),
        )
    cols = [("real (UTD-MHAD)", summarise(real) | {"room2": room_outliers(None)}, len(real))]
    models = [("virtual", kinect.KinectModel(), True)]
    if a.before:
        models.insert(0, ("virtual, before", before_model(), False))
    fx = kinect_fx() / 2
    for name, mdl, clothed in models:
        rows = [
            m for _, d, p in sim_frames(SIM_TRIALS, a.frames, mdl, clothed=clothed) if (m := frame_metrics(d, p, fx))
        ]
        cols.append((name, summarise(rows) | {"room2": room_outliers(mdl)}, len(rows)))
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    head = "| metric | " + " | ".join(f"{n} [{k} frames]" for n, _, k in cols) + " |"
    lines = [head, "|---" * (len(cols) + 1) + "|"]
    for k, label, fmt in KEYS:
        lines.append(f"| {label} | " + " | ".join(fmt.format(c[k]) for _, c, _ in cols) + " |")
    cmd = " ".join([".venv/bin/python", "bench/sim_vs_real.py", *(argv if argv is not None else sys.argv[1:])])
    info = (
        f"Measured by `{cmd}` on {platform.node()} ({os.cpu_count()} cores, shared; `{load}`), "
        f"{time.time() - t0:.0f} s. Real: {', '.join(REAL_SESSIONS)} ({a.frames} frames each, 320×240). "
        f"Virtual: {', '.join(s + ' ' + m for s, m in SIM_TRIALS)}, seed 0, {a.frames} frames each, "
        "640×480 subsampled to 320×240."
    )
    print(info)
    print("\n".join(lines))
    if a.write_doc:
        doc = REPO / "docs" / "sensor-model.md"
        t = doc.read_text()
        b, e = "<!-- PERSON-TABLE -->", "<!-- /PERSON-TABLE -->"
        block = f"{b}\n\n{info}\n\n" + "\n".join(lines) + f"\n\n{e}"
        if b in t and e in t:
            t = t[: t.index(b)] + block + t[t.index(e) + len(e) :]
        elif "<!-- TABLE -->" in t:  # before bench/sim_realism.py's part, which that bench rewrites to the end
            i = t.index("<!-- TABLE -->")
            t = t[:i] + block + "\n\n" + t[i:]
        else:
            t = t.rstrip() + "\n\n" + block + "\n"
        doc.write_text(t)
    return 0


def write_png(path: Path, real: list[np.ndarray], virtual: list[np.ndarray]) -> None:
    """Depth (2.2–3.6 m grey, invalid black) of real frames above virtual ones (rows of len(real)), 2× enlarged."""

    def grey(d):
        g = np.clip((3600.0 - d.astype(np.float64)) / 1400.0 * 235 + 20, 20, 255).astype(np.uint8)
        g[d == 0] = 0
        return cv2.resize(g, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)

    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(real)
    rows = [real] + [virtual[i : i + n] for i in range(0, len(virtual), n)]
    cv2.imwrite(str(path), np.vstack([np.hstack([grey(d) for d in r]) for r in rows if len(r) == n]))


def kinect_fx() -> float:
    from labsim.optics import Optics

    return float(Optics().fx)


def before_model() -> kinect.KinectModel:
    """The sensor model before issue 10's body/sensor step (for the before/after column; with clothed=False)."""
    return kinect.KinectModel(gap_fill_px=0)


if __name__ == "__main__":
    sys.exit(main())
