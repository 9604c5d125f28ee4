"""Benchmark: the Kinect v1 sensor model against a real Kinect recording (writes docs/sensor-model.md).

Real: tests/data/oni/kinect_room_12frames.oni (12 depth frames of a room with a chair,
no person), read through the real OpenNI2 runtime. The file was recorded with OpenNI's
mirroring on (the stream reports it), so its frames are flipped left-right here to the
physical camera view that labsim renders (camera x to the right).
Simulated: labsim's static lab room with a chair (no person), 12 frames, same metrics.

Metrics
- valid-pixel fraction (all pixels; and inside the registration window);
- holes at depth edges: along each row, for every horizontal depth jump (> 10 % between
  valid pixels up to 25 px apart), the fraction of invalid pixels among the 1–8 px on the
  *background* side next to the foreground pixel, separately for background on the left
  (the projector-shadow side) and on the right; plus the number of such edges;
- depth noise on flat surfaces: temporal std over the 12 frames of pixels valid in all
  frames and away from edges, median per 0.5 m depth bin;
- depth quantisation step: median spacing of distinct depth values per bin.

Usage: .venv/bin/python bench/sim_realism.py [--write-doc] [--png docs/img/realism.png]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from labsim import kinect, scene  # noqa: E402
from labsim.kinectrig import KinectRig  # noqa: E402
from labsim.optics import DEFAULT_T_WORLD_CAMERA, Optics  # noqa: E402
from labsim.subject import get_subject  # noqa: E402

ONI = REPO / "tests" / "data" / "oni" / "kinect_room_12frames.oni"  # carried (tests/data/SOURCES.md)
BINS = [(0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 2.5), (2.5, 3.0), (3.0, 3.5), (3.5, 4.0), (4.0, 4.6)]


def read_real(path: Path) -> tuple[np.ndarray, bool]:
    """(12, 480, 640) uint16 depth in the physical (unmirrored) view; and whether the file was mirrored."""
    from openni import openni2

    openni2.initialize("/usr/lib/x86_64-linux-gnu")
    try:
        dev = openni2.Device.open_file(str(path).encode())
        dev.playback.set_repeat_enabled(True)
        dev.playback.set_speed(-1)
        ds = dev.create_depth_stream()
        ds.start()
        mirrored = bool(ds.get_mirroring_enabled())
        n = dev.playback.get_number_of_frames(ds)
        # as-fast-as-possible playback may skip a frame now and then: loop until every frame index was seen
        got: dict = {}
        for _ in range(20 * n):
            f = ds.read_frame()
            got.setdefault(f.frameIndex, np.frombuffer(f.get_buffer_as_uint16(), np.uint16).reshape(480, 640).copy())
            if len(got) == n:
                break
        frames = [got[k] for k in sorted(got)]
        ds.stop()
        # (no dev.close(): closing a looping playback device segfaults in OpenNI 2.2's OniFile driver)
    finally:
        openni2.unload()
    D = np.stack(frames)
    return (D[:, :, ::-1].copy() if mirrored else D), mirrored


def simulate(n: int = 12, seed: int = 0, model: kinect.KinectModel | None = None) -> np.ndarray:
    """(n, 480, 640) uint16 depth of the simulated static room with a chair."""
    o = Optics()
    sc = scene.lab_scene(chair="static", clutter=True, near_clutter=True)
    alb, ir, _ = scene.material_table(get_subject("S1"))
    m = model or kinect.KinectModel()
    rig = KinectRig(o, DEFAULT_T_WORLD_CAMERA, sc, alb, ir, m, kinect.KinectClock(), (seed, 1, 2, 3), 10**12)
    return np.stack([rig.frame(i, None, "background").depth for i in range(n)])


def edge_holes(D: np.ndarray, near: int = 8, max_gap: int = 25, jump: float = 0.10) -> dict:
    """Fraction of invalid pixels on the background side of horizontal depth jumps (left/right)."""
    stats = {"left": [0, 0, 0], "right": [0, 0, 0]}  # invalid, total, edges
    for d in D:
        for row in d:
            idx = np.flatnonzero(row > 0)
            if len(idx) < 2:
                continue
            a, b = idx[:-1], idx[1:]
            ok = (b - a) <= max_gap
            za, zb = row[a].astype(float), row[b].astype(float)
            for side, sel, uf in (("left", ok & (za > zb * (1 + jump)), b), ("right", ok & (zb > za * (1 + jump)), a)):
                for u in uf[sel]:
                    win = row[max(0, u - near) : u] if side == "left" else row[u + 1 : u + 1 + near]
                    stats[side][0] += int(np.count_nonzero(win == 0))
                    stats[side][1] += len(win)
                    stats[side][2] += 1
    return {k: (v[0] / max(v[1], 1), v[2] / len(D)) for k, v in stats.items()}


def hole_baselines(D: np.ndarray, fx: float = 525.0, max_len: int = 60, jump: float = 0.15) -> dict:
    """Effective baseline of edge holes: for every run of invalid pixels in a row bounded by a near
    surface on one side and a far one on the other, width / (fx · (1/z_near − 1/z_far)) in metres;
    median per side (background left = projector-shadow side), over runs predicted ≥ 3 px wide."""
    res = {"left": [], "right": []}
    for d in D:
        for row in d:
            idx = np.flatnonzero(row > 0)
            if len(idx) < 2:
                continue
            gap = np.diff(idx) - 1
            for k in np.flatnonzero((gap >= 1) & (gap <= max_len)):
                zl, zr = float(row[idx[k]]) / 1000, float(row[idx[k + 1]]) / 1000
                if max(zl, zr) < min(zl, zr) * (1 + jump):
                    continue
                zn, zf = min(zl, zr), max(zl, zr)
                pred = fx * (1 / zn - 1 / zf)
                if pred < 3 / 0.075:  # ≥ 3 px at a 7.5 cm baseline
                    continue
                res["left" if zl > zr else "right"].append(gap[k] / pred)
    return {k: (float(np.median(v)) if v else float("nan"), len(v) / len(D)) for k, v in res.items()}


def noise_by_depth(D: np.ndarray) -> dict:
    """Median temporal std (mm) and median quantisation step (mm) per depth bin."""
    import cv2

    valid = (D > 0).all(axis=0)
    Df = D.astype(float)
    mean = Df.mean(axis=0)
    std = Df.std(axis=0)
    gx = np.abs(cv2.Sobel(mean, cv2.CV_64F, 1, 0, ksize=3)) + np.abs(cv2.Sobel(mean, cv2.CV_64F, 0, 1, ksize=3))
    flat = valid & (gx < 0.08 * mean)
    flat = cv2.erode(flat.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    out = {}
    for lo, hi in BINS:
        sel = flat & (mean >= lo * 1000) & (mean < hi * 1000)
        vals = np.unique(D[0][(D[0] >= lo * 1000) & (D[0] < hi * 1000)])
        step = float(np.median(np.diff(vals))) if len(vals) > 3 else float("nan")
        out[(lo, hi)] = (int(sel.sum()), float(np.median(std[sel])) if sel.sum() > 50 else float("nan"), step)
    return out


def summary(D: np.ndarray, window) -> dict:
    u0, u1, v0, v1 = window
    v = D > 0
    return {
        "valid": float(v.mean()),
        "valid_window": float(v[:, v0 : v1 + 1, u0 : u1 + 1].mean()),
        "min": int(D[D > 0].min()),
        "max": int(D.max()),
        "edges": edge_holes(D),
        "noise": noise_by_depth(D),
        "baselines": hole_baselines(D),
    }


def colour(d: np.ndarray) -> np.ndarray:
    import cv2

    img = cv2.applyColorMap(np.clip((d.astype(float) - 500) / 4100 * 255, 0, 255).astype(np.uint8), cv2.COLORMAP_JET)
    img[d == 0] = 0
    return img


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--write-doc", action="store_true", help="write docs/sensor-model.md")
    ap.add_argument("--png", default=str(REPO / "docs" / "img" / "realism_real_vs_sim.png"))
    ap.add_argument("--set", nargs="*", default=[], help="override KinectModel fields, e.g. sigma_disp=0.05")
    a = ap.parse_args()
    over = {
        k: (int(v) if isinstance(getattr(kinect.KinectModel, k, 0.0), int) else float(v))
        for k, v in (s.split("=") for s in a.set)
    }
    model = kinect.KinectModel(**over)
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    real, mirrored = read_real(ONI)
    sim = simulate(len(real), model=model)
    R, S = summary(real, model.registration_window), summary(sim, model.registration_window)
    rows = [
        ("valid-pixel fraction (whole image)", f"{R['valid']:.3f}", f"{S['valid']:.3f}"),
        ("valid-pixel fraction (registration window)", f"{R['valid_window']:.3f}", f"{S['valid_window']:.3f}"),
        ("depth range of valid pixels (mm)", f"{R['min']}–{R['max']}", f"{S['min']}–{S['max']}"),
    ]
    for side, name in (
        ("left", "background LEFT of foreground (projector-shadow side)"),
        ("right", "background RIGHT of foreground"),
    ):
        rows.append((f"invalid fraction, 1–8 px, {name}", f"{R['edges'][side][0]:.3f}", f"{S['edges'][side][0]:.3f}"))
        rows.append(
            ("  depth edges of that kind per frame", f"{R['edges'][side][1]:.0f}", f"{S['edges'][side][1]:.0f}")
        )
    for side, name in (
        ("left", "LEFT of near surfaces (projector shadow)"),
        ("right", "RIGHT of near surfaces (IR-camera occlusion)"),
    ):
        rows.append(
            (
                f"effective baseline of holes {name}, m [runs/frame]",
                f"{R['baselines'][side][0]:.3f} [{R['baselines'][side][1]:.0f}]",
                f"{S['baselines'][side][0]:.3f} [{S['baselines'][side][1]:.0f}]",
            )
        )
    for b in BINS:
        nr, sr, qr = R["noise"][b]
        ns, ss, qs = S["noise"][b]
        rows.append(
            (
                f"temporal std on flat surfaces, {b[0]:.1f}–{b[1]:.1f} m (mm) [n px]",
                f"{sr:.1f} [{nr}]",
                f"{ss:.1f} [{ns}]",
            )
        )
    for b in BINS:
        rows.append(
            (f"quantisation step, {b[0]:.1f}–{b[1]:.1f} m (mm)", f"{R['noise'][b][2]:.0f}", f"{S['noise'][b][2]:.0f}")
        )
    w0 = max(len(r[0]) for r in rows)
    print(f"machine: {os.cpu_count()} cores; {load}")
    print(f"real: {ONI.name}, {len(real)} frames, mirrored in file: {mirrored} (un-mirrored here)")
    print(f"{'metric':{w0}s}  {'real':>14s}  {'simulated':>14s}")
    for r in rows:
        print(f"{r[0]:{w0}s}  {r[1]:>14s}  {r[2]:>14s}")
    import cv2

    Path(a.png).parent.mkdir(parents=True, exist_ok=True)
    img = np.hstack([colour(real[0]), colour(sim[0])])
    img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
    cv2.putText(img, "real (un-mirrored)", (8, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
    cv2.putText(img, "labsim", (328, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
    cv2.imwrite(a.png, img)
    print(f"wrote {a.png}")
    if a.write_doc:
        table = "\n".join(f"| {r[0]} | {r[1]} | {r[2]} |" for r in rows)
        params = "\n".join(f"| `{k}` | {getattr(model, k)} |" for k in model.__dataclass_fields__)
        doc = REPO / "docs" / "sensor-model.md"
        head = doc.read_text().split("<!-- TABLE -->")[0] if doc.exists() else "# Kinect v1 sensor model\n\n"
        doc.write_text(
            head + "<!-- TABLE -->\n\nMeasured by `.venv/bin/python bench/sim_realism.py --write-doc` "
            f"({os.cpu_count()} cores; `{load}`).\nReal: `{ONI.name}` ({len(real)} frames, mirrored in the "
            "file, un-mirrored for the comparison). Simulated: labsim's static room with a chair, 12 frames.\n\n"
            "| metric | real | simulated |\n|---|---|---|\n"
            + table
            + "\n\n![real vs simulated depth](img/realism_real_vs_sim.png)\n\n"
            "Model parameters used (labsim.kinect.KinectModel defaults):\n\n| parameter | value |\n|---|---|\n"
            + params
            + "\n"
        )
        print(f"wrote {doc}")


if __name__ == "__main__":
    main()
