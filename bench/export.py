"""``kinlab dataset export`` / ``verify`` on a simulated dataset: how well are faces blurred, at what cost?

Issue 14 figures. The dataset (``--subjects`` × ``--motions``, one trial each of ``--seconds`` s, the
virtual lab painting a face on the head; an ideal calibration from the first trial's truth; postproc +
track run once) is made into ``--data`` and kept. Then for each head source:

- ``groundtruth``: the release as the lab makes it (ground truth present: its head joint decides);
- ``tracking``: the same trials without ``groundtruth.mcap`` (the tracker's head decides, wider margin);

the bench exports (``--runs`` times, median wall/CPU per trial), verifies, and compares every published
colour frame with the **true** head (``truth/``, read here only, never by the stage): a sphere around
the true head centre with the head's largest extent, projected with the true intrinsics by OpenCV.

- head coverage: share of colour frames, with the true head in view, whose true head box is entirely
  blurred (target 100 %);
- false blur: blurred pixels outside the true head boxes / all pixels outside them (pixels in a 16-px
  grid block of one colour in the release but not in the original);
- frames dropped, by reason (export report);
- export and verify seconds per trial (wall median of the runs; CPU of the process).

Writes ``OUT/blur_strip.png`` (original | release crops around the head, a few frames per trial).
Prints the machine and load (``os.getloadavg``) before and after.

    .venv/bin/python bench/export.py --data /tmp/kinlab_bench_export [--subjects S1,S3] [--motions M1,M9,M20]
        [--seconds 2] [--runs 3] [--out /tmp/kinlab_bench_export_out]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "dataset"))


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def make(root: Path, subjects: list[str], motions: list[str], seconds: float) -> list[str]:
    from dataset_helpers import calibration_yaml, run_cli

    names = []
    for s in subjects:
        for m in motions:
            name = f"{s}_M{int(m[1:]):02d}_T1"
            d = root / name
            names.append(name)
            if (d / "report" / "metrics.json").is_file():
                continue
            shutil.rmtree(d, ignore_errors=True)
            t0 = time.perf_counter()
            args = ["sim", "trial", str(d), "--subject", s, "--motion", m, "--trial", "1", "--seed", "0"]
            code, _, err = run_cli(args + ["--seconds", str(seconds), "--background", "0.3"])
            assert code == 0, err[-2000:]
            cal = root / "calibration" / "calibration.yaml"
            if not cal.is_file():
                calibration_yaml(cal, truth_json=d / "truth" / "truth.json")
            for stage in (["postproc", str(d)], ["track", str(d), "--no-video"]):
                code, _, err = run_cli(stage[:2] + ["--calibration", str(cal)] + stage[2:])
                assert code == 0, err[-2000:]
            print(f"  made {name} in {time.perf_counter() - t0:.0f} s", flush=True)
    return names


def true_box(truth: Path, frame_index: int):
    from test_export_sim import true_head_box

    return true_head_box(truth, frame_index)


def measure(root: Path, out: Path, names: list[str], pseudo: dict, strip: list) -> dict:
    """Compare the release ``out`` of ``root`` with the truth of each trial."""
    from capture.sessionreader import SessionReader
    from dataset import faceblur

    rep = json.loads((out / "export_report.json").read_text())
    by_trial = {t["trial"]: t for t in rep["per_trial"]}
    in_view = covered = 0
    false_px = outside_px = 0
    head_px = blur_px_in_head = 0
    dropped: dict[str, int] = {}
    published = 0
    for t in rep["per_trial"]:
        for why, n in t["colour"]["dropped"].items():
            dropped[why] = dropped.get(why, 0) + n
    for name in names:
        sdir = root / name
        su, mo, tr = name.split("_")
        rel = f"{pseudo[su]}_M{int(mo[1:])}_{tr}"
        assert rel in by_trial, (rel, sorted(by_trial))
        with SessionReader(sdir) as o:
            orig = {f.sequence: f.image for f in o.iter_frames("color")}
        k = 0
        with SessionReader(out / rel) as r:
            for f in r.iter_frames("color"):
                published += 1
                box = true_box(sdir / "truth", f.sequence)
                m_rel = faceblur.blurred_mask(f.image)
                m_org = faceblur.blurred_mask(orig[f.sequence])
                inside = np.zeros(m_rel.shape, bool)
                if box is not None:
                    x0, y0, x1, y1 = box
                    inside[y0:y1, x0:x1] = True
                    in_view += 1
                    covered += bool(m_rel[inside].all())
                    head_px += int(inside.sum())
                    blur_px_in_head += int(m_rel[inside].sum())
                    if k % 20 == 5 and len(strip) < 12:
                        cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
                        ya, xa = max(cy - 60, 0), max(cx - 60, 0)
                        a = orig[f.sequence][ya : ya + 120, xa : xa + 120]
                        b = f.image[ya : ya + 120, xa : xa + 120]
                        if a.shape == (120, 120, 3):
                            strip.append(np.concatenate([a, b], 1))
                    k += 1
                fb = m_rel & ~m_org & ~inside
                false_px += int(fb.sum())
                outside_px += int((~inside).sum())
    return {
        "trials": len(names),
        "colour_frames_published": published,
        "frames_head_in_view": in_view,
        "head_fully_blurred": covered,
        "coverage_pct": 100.0 * covered / max(in_view, 1),
        "false_blur_pct": 100.0 * false_px / max(outside_px, 1),
        "false_blur_px_per_frame": false_px / max(published, 1),
        "true_head_px_per_frame": head_px / max(in_view, 1),
        "dropped": dropped,
        "face_detector": rep["face_detector"],
    }


def timed(fn) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("/tmp/kinlab_bench_export"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/kinlab_bench_export_out"))
    ap.add_argument("--subjects", default="S1,S3")
    ap.add_argument("--motions", default="M1,M9,M20")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    import cv2

    from dataset.export import ExportOptions, export
    from dataset.verify import verify

    print(f"machine: {platform.node()} {os.cpu_count()} cores; load {_load()}", flush=True)
    a.data.mkdir(parents=True, exist_ok=True)
    names = make(a.data, a.subjects.split(","), a.motions.split(","), a.seconds)
    shutil.rmtree(a.out, ignore_errors=True)
    a.out.mkdir(parents=True)
    key = a.out / "key.yaml"
    pseudo = {s: f"P{i + 1:03d}" for i, s in enumerate(a.subjects.split(","))}
    key.write_text("subjects:\n" + "".join(f"  {s}: {p}\n" for s, p in pseudo.items()))
    # the tracking-only copy: same trials without ground truth
    tonly = a.out / "tracking_only_ds"
    for n in names:
        shutil.copytree(a.data / n, tonly / n, ignore=shutil.ignore_patterns("groundtruth.mcap", ".kinlab"))
    shutil.copytree(a.data / "calibration", tonly / "calibration")
    strip: list = []
    for label, root in (("groundtruth", a.data), ("tracking", tonly)):
        walls, cpus, vwalls, vcpus = [], [], [], []
        for run in range(a.runs):
            rel = a.out / f"release_{label}_{run}"
            opt = ExportOptions(key=key, select="all", progress=False)
            w, c = timed(lambda rel=rel, opt=opt, root=root: export(root, rel, opt))
            walls.append(w / len(names))
            cpus.append(c / len(names))
            res: dict = {}
            w, c = timed(lambda rel=rel, res=res: res.update(verify(rel, key)))
            vwalls.append(w / len(names))
            vcpus.append(c / len(names))
        m = measure(root, a.out / f"release_{label}_0", names, pseudo, strip if label == "groundtruth" else [])
        print(f"\n[{label} heads] {m['trials']} trials, {m['colour_frames_published']} colour frames published")
        print(
            f"  true head fully blurred where in view: {m['head_fully_blurred']}/{m['frames_head_in_view']} "
            f"= {m['coverage_pct']:.1f} % (target 100 %)"
        )
        print(
            f"  false blur (outside the true head boxes): {m['false_blur_pct']:.2f} % of pixels "
            f"({m['false_blur_px_per_frame']:.0f} px/frame; true head box {m['true_head_px_per_frame']:.0f} px/frame)"
        )
        for why, n in sorted(m["dropped"].items()):
            print(f"  dropped {n} colour frames: {why}")
        print(f"  face detector: {m['face_detector']}")
        print(
            f"  export s/trial: wall median {statistics.median(walls):.2f} "
            f"({', '.join(f'{x:.2f}' for x in walls)}), CPU {statistics.median(cpus):.2f}"
        )
        print(
            f"  verify s/trial: wall median {statistics.median(vwalls):.2f} "
            f"({', '.join(f'{x:.2f}' for x in vwalls)}), CPU {statistics.median(vcpus):.2f}; "
            f"problems {len(res['problems'])}"
        )
        for p in res["problems"][:5]:
            print(f"    {p}")
    if strip:
        img = np.concatenate(strip[:6], 0)
        cv2.imwrite(str(a.out / "blur_strip.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        print(f"\nstrip: {a.out / 'blur_strip.png'} (original | release, around the true head)")
    print(f"load after: {_load()}")


if __name__ == "__main__":
    main()
