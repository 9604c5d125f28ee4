"""Fuzz targets of kinlab's vendor-file and text readers (issue 11, item 6), for ``bench/fuzz.py``.

Targets (each through the CLI command that reads the file; the :class:`fuzz.Target` shape):

  trc.info            TRC (the real OpenSim / Motion Analysis files of tests/data)   kinlab mocap info F --json
  c3d.info            C3D (the real Motion Analysis / Qualisys files of tests/data)  kinlab mocap info F --json
  asfamc.sim          ASF + AMC (real CMU subject 35, the AMC cut to 24 frames)      kinlab sim trial --motion amc:..
  board.print         board YAML (the virtual lab's, Bouguet's 9x6)                  kinlab calibrate board F -o ..
  intrinsics.extrinsics  intrinsics.yaml (the virtual Kinect's optics)               kinlab calibrate extrinsics ..
  calibration.postproc   calibration.yaml (a virtual-lab trial's ideal calibration)  kinlab postproc .. --calibration F
  subject.sim         the virtual lab's subject YAML                                  kinlab sim trial --subject F
  subject.track       postproc's subject.yaml (bone lengths, depth suppression)      kinlab track SESSION ..

Text mutations (:func:`mutate_text`, used for ``kind="text"``): a line dropped, duplicated or two
swapped; a number replaced by nan / inf / 1e308 / abc / ''; non-UTF-8 bytes inserted; truncation;
a byte flipped; a tab or a YAML indent inserted or removed — a third at the head of the file (the
header, where the structure lives). Each exit-0 run is checked against an independent reading of
the mutated file (the ``check`` of each target): a reader that accepted NaN/inf/impossible values
or returned other shapes than the file holds counts as ``wrong``.

``bench/fuzz.py`` runs these targets in subprocesses. This file can also run them itself, in
forked children of one process that has imported kinlab once (the same outcome rules; ~50x less
start-up per case, so that 1000 inputs per reader fit a shared 2-core machine)::

    .venv/bin/python bench/fuzz_text.py --n 1000 --seed 0 --jobs 2 [--targets trc.info,c3d.info]

``--targets`` also takes bench/fuzz.py's MCAP and .oni targets (``groundtruth.track``, ``tracking.evaluate``,
``oni.record`` …), run the same way (a native crash of a forked child is counted as ``native``).
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # forked children: no BLAS thread pools inherited mid-state

import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
for _p in (str(HERE), str(REPO)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

try:
    from fuzz import Target  # H3's harness (bench/fuzz.py)
except ImportError:  # fuzz.py imports this module while it is being imported: take the class from there
    Target = sys.modules["fuzz"].Target  # type: ignore[attr-defined]

DATA = REPO / "tests" / "data"
_NUM = re.compile(rb"(?<![A-Za-z_])-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
_BAD_NUMBERS = [
    b"nan",
    b"NaN",
    b"inf",
    b"-inf",
    b"1e308",
    b"-1e308",
    b"1e999",
    b"abc",
    b"",
    b"0",
    b"-1",
    b"1e-308",
    b"1,5",
    b"0x10",
    b".nan",
    b".inf",
]


# --------------------------------------------------------------------------- mutations


def mutate_text(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """One random text mutation of ``data``; returns (mutated bytes, description)."""
    n = len(data)
    if n == 0:
        return b"\xff\xfe", "non-UTF-8 bytes into an empty file"
    lines = data.split(b"\n")
    L = len(lines)

    def line_index() -> int:  # a third in the first 8 lines (headers, YAML top keys)
        return int(rng.integers(0, min(L, 8))) if rng.random() < 1 / 3 else int(rng.integers(0, L))

    op = rng.choice(["drop", "dup", "swap", "number", "number", "number", "utf8", "truncate", "flip", "tab", "indent"])
    if op == "drop":
        i = line_index()
        return b"\n".join(lines[:i] + lines[i + 1 :]), f"drop line {i + 1}"
    if op == "dup":
        i = line_index()
        return b"\n".join(lines[: i + 1] + lines[i:]), f"duplicate line {i + 1}"
    if op == "swap":
        i, j = line_index(), line_index()
        lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines), f"swap lines {i + 1} and {j + 1}"
    if op == "number":
        for _ in range(20):
            i = line_index()
            ms = list(_NUM.finditer(lines[i]))
            if ms:
                m = ms[int(rng.integers(0, len(ms)))]
                new = _BAD_NUMBERS[int(rng.integers(0, len(_BAD_NUMBERS)))]
                lines[i] = lines[i][: m.start()] + new + lines[i][m.end() :]
                return b"\n".join(lines), f"line {i + 1}: number {m.group().decode()!r} -> {new.decode()!r}"
        op = "flip"
    if op == "utf8":
        i = line_index()
        bad = [b"\xff", b"\xfe\xff", b"\xe9", b"\x80\x80", b"\xc3"][int(rng.integers(0, 5))]
        k = int(rng.integers(0, len(lines[i]) + 1))
        lines[i] = lines[i][:k] + bad + lines[i][k:]
        return b"\n".join(lines), f"line {i + 1}: non-UTF-8 {bad!r} at column {k + 1}"
    if op == "truncate":
        cut = int(rng.integers(0, n))
        return data[:cut], f"truncate at byte {cut}"
    if op == "tab":
        i = line_index()
        if b"\t" in lines[i] and rng.random() < 0.5:
            k = lines[i].index(b"\t")
            lines[i] = lines[i][:k] + lines[i][k + 1 :]
            return b"\n".join(lines), f"line {i + 1}: a tab removed"
        k = int(rng.integers(0, len(lines[i]) + 1))
        lines[i] = lines[i][:k] + b"\t" + lines[i][k:]
        return b"\n".join(lines), f"line {i + 1}: a tab inserted"
    if op == "indent":
        i = line_index()
        if lines[i].startswith(b" ") and rng.random() < 0.5:
            lines[i] = lines[i][1:]
            return b"\n".join(lines), f"line {i + 1}: indent reduced"
        lines[i] = b"  " + lines[i]
        return b"\n".join(lines), f"line {i + 1}: indented"
    b = bytearray(data)
    p = int(rng.integers(0, min(n, 2048))) if rng.random() < 1 / 3 else int(rng.integers(0, n))
    b[p] ^= int(rng.integers(1, 256))
    return bytes(b), f"flip byte {p}"


# --------------------------------------------------------------------------- helpers


def _kin(argv: list, cwd: Path | None = None) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    kinlab = REPO / ".venv" / "bin" / "kinlab"
    cp = subprocess.run(
        [str(kinlab if kinlab.exists() else Path(sys.executable).with_name("kinlab")), *map(str, argv)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
    )
    if cp.returncode != 0:
        raise SystemExit(f"fuzz_text: seed command kinlab {' '.join(map(str, argv))} failed:\n{cp.stderr[-3000:]}")


def _link(src: Path, dst: Path) -> None:
    if not dst.exists():
        os.symlink(src, dst)


def _copy_seed(src: Path, dst: Path) -> Path:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if not dst.exists():
        shutil.copy(src, dst)
    return dst


def _json_out(cp: subprocess.CompletedProcess) -> dict | None:
    try:
        return json.loads(cp.stdout)
    except ValueError:
        return None


def _yaml(f: Path):  # noqa: ANN202 — independent reading of the mutated file (None if not YAML)
    import yaml

    try:
        return yaml.safe_load(f.read_bytes().decode("utf-8"))
    except (ValueError, yaml.YAMLError, RecursionError):
        return None


def _finite(x: object) -> bool:
    try:
        return all(math.isfinite(float(v)) for v in (x if isinstance(x, (list, tuple)) else [x]))
    except (TypeError, ValueError):
        return False


# --------------------------------------------------------------------------- TRC / C3D


def _trc_seeds(root: Path) -> list[Path]:
    return [_copy_seed(DATA / "trc" / n, root / "trc" / n) for n in ("subject01_walk1.trc", "DM_ngait_og1_new.trc")]


def _c3d_seeds(root: Path) -> list[Path]:
    names = (
        "motion_analysis_jump.c3d",
        "qualisys_200hz_fullbody.c3d",
        "motion_analysis_evart_gaps.c3d",
        "malformed_phoenix_dance.c3d",
    )
    return [_copy_seed(DATA / "c3d" / n, root / "c3d" / n) for n in names]


def _argv_info(f: Path, w: Path) -> list[str]:
    return ["mocap", "info", str(f), "--json"]


def _mocap_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    """An exit-0 read: strict JSON with a plausible rate, shapes > 0, shares in [0, 100]; and for a TRC whose
    five header lines survived the mutation, the header's rate and marker names (read here independently)."""
    out = _json_out(cp)
    if out is None:
        return "exit 0 but stdout is not JSON"
    if not (1.0 <= float(out["rate_hz"]) <= 1e5) or out["frames"] <= 0 or out["markers"] <= 0:
        return f"accepted rate {out['rate_hz']}, {out['frames']} frames, {out['markers']} markers"
    if not (0.0 <= float(out["percent_present"]) <= 100.0):
        return f"percent_present {out['percent_present']}"
    if f.suffix.lower() == ".trc":
        raw = f.read_bytes().decode("utf-8", errors="replace").splitlines()
        if len(raw) >= 5:
            keys = [k.strip() for k in raw[1].split("\t") if k.strip()]
            vals = [v.strip() for v in raw[2].split("\t") if v.strip()]
            hdr = dict(zip(keys, vals))
            if len(keys) != len(vals):  # a field left empty (not an empty tab column): the columns pair up
                hdr = {k.strip(): v.strip() for k, v in zip(raw[1].split("\t"), raw[2].split("\t")) if k.strip()}
            names = [s.strip() for s in raw[3].split("\t")[2:] if s.strip()]
            try:
                if abs(float(hdr["DataRate"]) - float(out["rate_hz"])) > 1e-9:
                    return f"DataRate {hdr['DataRate']} read as {out['rate_hz']}"
            except (KeyError, ValueError):
                return f"exit 0 although header line 3 DataRate is {hdr.get('DataRate')!r}"
            if [m["marker"] for m in out["per_marker"]] != names:
                return "marker names differ from header line 4"
            if out["units_in_file"] != hdr.get("Units"):
                return f"Units {hdr.get('Units')!r} read as {out['units_in_file']!r}"
    return None


# --------------------------------------------------------------------------- ASF / AMC, subject YAML (labsim)


def _cmu_seeds(root: Path) -> list[Path]:
    d = root / "cmu"
    d.mkdir(parents=True, exist_ok=True)
    asf = _copy_seed(DATA / "cmu" / "35.asf", d / "35.asf")
    amc = d / "35_01.amc"
    if not amc.exists():  # the real file's first 24 frames: a short trial per case
        out, n = [], 0
        for ln in (DATA / "cmu" / "35_01.amc").read_text().split("\n"):
            if ln.strip().isdigit():
                n += 1
                if n > 24:
                    break
            out.append(ln)
        amc.write_text("\n".join(out) + "\n")
    return [asf, amc]


def _argv_asfamc(f: Path, w: Path) -> list[str]:
    other = "35_01.amc" if f.suffix == ".asf" else "35.asf"
    seed = Path((f.parent / ".seed").read_text())
    _link(seed.parent / other, f.parent / other)
    asf, amc = (f, f.parent / other) if f.suffix == ".asf" else (f.parent / other, f)
    return [
        "sim",
        "trial",
        str(f.parent / "out"),
        "--motion",
        f"amc:{asf}:{amc}",
        "--seconds",
        "0.15",
        "--background",
        "0",
        "--compression",
        "none",
    ]


def _numbers_in(f: Path) -> list[float]:
    return [float(m.group()) for m in _NUM.finditer(f.read_bytes())]


def _asfamc_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    """Exit 0: every value token of the mutated file parses as a finite number (independent scan), and the
    trial's MOCAP export exists."""
    text = f.read_bytes().decode("utf-8", errors="replace")
    # values kinlab reads (':version 1.10', ':name' and comments are not read as numbers)
    lines = [ln.split("#")[0] for ln in text.splitlines() if not ln.lstrip().startswith(":")]
    if f.suffix.lower() == ".asf":  # the ASF keys the parser reads values of (id, limits, root position: not read)
        lines = [ln for ln in lines if ln.split()[:1] and ln.split()[0] in ("length", "direction", "axis")]
    for tok in "\n".join(lines).split():
        low = tok.lower()
        if low in ("nan", "inf", "-inf", "+inf", "infinity") or low.endswith("e999") or low in ("1e308", "-1e308"):
            return f"accepted a value {tok!r}"
    if not (f.parent / "out" / "mocap.trc").exists():
        return "exit 0 but no mocap.trc written"
    return None


def _subject_seeds(root: Path) -> list[Path]:
    d = root / "subject"
    d.mkdir(parents=True, exist_ok=True)
    p = d / "subject.yaml"
    if not p.exists():
        p.write_text(
            "name: P7\nsex: female\nheight_m: 1.66\ngirth: 1.05\nspeed: 1.0\namplitude: 1.0\n"
            "lengths:\n  thigh: 0.41\n  shank: 0.40\n  upper_arm: 0.30\nradii:\n  head_x: 0.075\n"
            "  thigh_r: 0.078\nshirt_rgb: [200, 40, 40]\ntrousers_rgb: [30, 30, 60]\n"
        )
    return [p]


def _argv_subject(f: Path, w: Path) -> list[str]:
    return [
        "sim",
        "trial",
        str(f.parent / "out"),
        "--subject",
        str(f),
        "--seconds",
        "0.15",
        "--background",
        "0",
        "--compression",
        "none",
    ]


def _subject_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    doc = _yaml(f)
    if not isinstance(doc, dict):
        return "exit 0 but the file is not a YAML mapping"
    h = doc.get("height_m")
    if not (_finite(h) and 1.2 <= float(h) <= 2.3):
        return f"accepted height_m {h!r}"
    for g in ("lengths", "radii"):
        for k, v in (doc.get(g) or {}).items():
            if not (_finite(v) and 0 < float(v) < 1.5):
                return f"accepted {g}.{k} {v!r}"
    return None


# --------------------------------------------------------------------------- board, intrinsics (calibration)


def _board_seeds(root: Path) -> list[Path]:
    d = root / "board"
    d.mkdir(parents=True, exist_ok=True)
    p = d / "board.yaml"
    if not p.exists():
        from labsim.calibscene import CalibrationWorld

        CalibrationWorld("extrinsics", seed=3, placements=2, hold_s=0.25, move_s=0.25).write_board_yaml(p)
    return [p, _copy_seed(DATA / "calibration" / "bouguet_9x6_30mm.yaml", d / "bouguet_9x6_30mm.yaml")]


def _argv_board(f: Path, w: Path) -> list[str]:
    return ["calibrate", "board", str(f), "-o", str(f.parent / "board.png"), "--dpi", "20"]


def _board_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    doc = _yaml(f)
    if not isinstance(doc, dict):
        return "exit 0 but the file is not a YAML mapping"
    sq = doc.get("square_mm")
    if not (_finite(sq) and float(sq) > 0):
        return f"accepted square_mm {sq!r}"
    for m in doc.get("markers") or []:
        if isinstance(m, dict) and not (_finite(m.get("x")) and _finite(m.get("y"))):
            return f"accepted marker {m!r}"
    mk = re.search(r"(\d+) markers", cp.stdout)
    if mk is None or int(mk.group(1)) != len(doc.get("markers") or []):
        return f"printed {mk.group(1) if mk else '?'} markers, the file lists {len(doc.get('markers') or [])}"
    return None


def _extr_run(root: Path) -> Path:
    """A 2-placement virtual-lab extrinsics run as a PNG folder, its MOCAP export and board file."""
    d = root / "extr"
    done = d / ".done"
    if not done.exists():
        import cv2

        from labsim.calibscene import CalibrationWorld

        shutil.rmtree(d, ignore_errors=True)
        (d / "frames").mkdir(parents=True)
        w = CalibrationWorld("extrinsics", seed=3, placements=2, hold_s=0.25, move_s=0.25)
        for fr in w.kinect_frames():
            cv2.imwrite(str(d / "frames" / f"{fr.frame_index:05d}.png"), np.ascontiguousarray(fr.rgb[:, :, ::-1]))
        w.write_mocap(d / "mocap.trc")
        w.write_board_yaml(d / "board.yaml")
        from calibration.calibfile import write_yaml
        from calibration.camera import CameraModel, camera_info_dict

        o = w.optics
        cam = CameraModel(
            int(o.width),
            int(o.height),
            float(o.fx),
            float(o.fy),
            float(o.cx),
            float(o.cy),
            tuple(float(v) for v in o.dist),
        )  # type: ignore[arg-type]
        write_yaml(d / "intrinsics.yaml", {**camera_info_dict(cam), "kinlab_intrinsics": 1, "rms_px": 0.05})
        done.write_text("ok")
    return d


def _intr_seeds(root: Path) -> list[Path]:
    d = _extr_run(root)
    return [_copy_seed(d / "intrinsics.yaml", root / "intrinsics" / "intrinsics.yaml")]


def _argv_intr(f: Path, w: Path) -> list[str]:
    d = _work_seeds(f) / "extr"
    return [
        "calibrate",
        "extrinsics",
        str(d / "frames"),
        "--board",
        str(d / "board.yaml"),
        "--intrinsics",
        str(f),
        "--mocap",
        str(d / "mocap.trc"),
        "-o",
        str(f.parent / "calibration.yaml"),
        "--report-dir",
        str(f.parent / "report"),
    ]


def _work_seeds(f: Path) -> Path:
    return Path((f.parent / ".seed").read_text()).parents[1]


def _intr_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    doc = _yaml(f)
    if isinstance(doc, dict) and isinstance(doc.get("camera_info"), dict):
        doc = doc["camera_info"]
    try:
        K = [float(v) for v in doc["camera_matrix"]["data"]]  # type: ignore[index]
        D = [float(v) for v in doc["distortion_coefficients"]["data"]]  # type: ignore[index]
    except (TypeError, KeyError, ValueError):
        return "exit 0 but camera_matrix / distortion_coefficients do not read as numbers"
    if not (all(map(math.isfinite, K + D)) and K[0] > 0 and K[4] > 0):
        return f"accepted K {K}, D {D}"
    cal = _yaml(f.parent / "calibration.yaml")
    rms = ((cal or {}).get("residuals") or {}).get("marker_rms_mm") if isinstance(cal, dict) else None
    if not (_finite(rms) and float(rms) <= 15.0):
        return f"calibration written with marker RMS {rms}"
    return None


# --------------------------------------------------------------------------- calibration.yaml (postproc)


def _calib_seeds(root: Path) -> list[Path]:
    """The ideal calibration of a short virtual-lab trial (as bench/fuzz.py makes its MCAP seeds)."""
    d = root / "calib_trial" / "S1_M02_T1"
    done = d / ".done"
    if not done.exists():
        shutil.rmtree(d, ignore_errors=True)
        d.parent.mkdir(parents=True, exist_ok=True)
        _kin(["sim", "trial", d, "--seconds", "0.4", "--background", "0.1", "--seed", "0"])
        import fuzz

        fuzz._ideal_calibration(d / "truth" / "truth.json", d / "calibration.yaml")
        done.write_text("ok")
    return [_copy_seed(d / "calibration.yaml", root / "calibration" / "calibration.yaml")]


def _argv_calib(f: Path, w: Path) -> list[str]:
    src = _work_seeds(f) / "calib_trial" / "S1_M02_T1"
    for n in ("capture.mcap", "mocap.trc"):
        _link(src / n, f.parent / n)
    return ["postproc", str(f.parent), "--calibration", str(f), "--no-refine", "--json"]


def _calib_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    doc = _yaml(f)
    if not isinstance(doc, dict):
        return "exit 0 but the file is not a YAML mapping"
    cam = doc.get("camera_info") if isinstance(doc.get("camera_info"), dict) else doc
    try:
        K = np.asarray(cam["camera_matrix"]["data"], dtype=float)
        D = np.asarray(cam["distortion_coefficients"]["data"], dtype=float)
        M = np.asarray(doc["T_world_camera"]["matrix"], dtype=float)
    except (TypeError, KeyError, ValueError):
        return "exit 0 but K / D / T_world_camera.matrix do not read as numbers"
    if not (np.isfinite(K).all() and np.isfinite(D).all() and np.isfinite(M).all()):
        return "accepted a non-finite K, D or T_world_camera"
    if M.shape != (4, 4) or not np.allclose(M[3], [0, 0, 0, 1]) or np.abs(M[:3, 3]).max() > 1e5:
        return f"accepted T_world_camera {M.tolist()}"
    R = M[:3, :3]
    if np.linalg.norm(R.T @ R - np.eye(3)) > 1e-5 or abs(np.linalg.det(R) - 1) > 1e-5:
        return "accepted a T_world_camera that is not a rotation"
    out = _json_out(cp)
    if out is None:
        return "exit 0 but stdout is not JSON"
    return None


# --------------------------------------------------------------------------- subject.yaml (tracker)


def _trk_subject_seeds(root: Path) -> list[Path]:
    """The subject file ``kinlab postproc`` wrote for bench/fuzz.py's short virtual-lab trial."""
    import fuzz

    d = fuzz._sim_seeds(root)["dir"]
    return [_copy_seed(d / "subject.yaml", root / "trk_subject" / "subject.yaml")]


def _argv_trk_subject(f: Path, w: Path) -> list[str]:
    src = _work_seeds(f) / "sim" / "S1_M02_T1"
    for n in ("capture.mcap", "groundtruth.mcap", "calibration.yaml"):
        _link(src / n, f.parent / n)
    return [
        "track",
        str(f.parent),
        "--calibration",
        str(f.parent / "calibration.yaml"),
        "--max-frames",
        "2",
        "--particles",
        "40",
        "--no-video",
        "--json",
    ]


_TRK_NAMES = {  # what post-processing writes into every subject.yaml (null where unmeasured)
    "bones": ("P-RH", "P-LH", "P-N", "N-H", "N-RS", "N-LS", "RS-RE", "RE-RW", "LS-LE", "LE-LW")
    + ("RH-RK", "RK-RA", "LH-LK", "LK-LA"),
    "depth_suppression": ("H", "N", "RS", "LS", "RE", "LE", "RW", "LW", "RH", "LH", "RK", "LK", "RA", "LA"),
}


def _trk_subject_check(cp: subprocess.CompletedProcess, f: Path) -> str | None:
    """Exit 0: the file is a YAML mapping in mm whose every bone length and depth suppression present is a
    finite number of human size (a bone 10-1000 mm, a suppression 0-250 mm), read here independently."""
    doc = _yaml(f)
    if not isinstance(doc, dict):
        return "exit 0 but the file is not a YAML mapping"
    if doc.get("units", "mm") != "mm":
        return f"accepted units {doc.get('units')!r}"
    warned = "lacks" in cp.stderr and "warning" in cp.stderr.lower()  # a loud "file lacks …" (a cut file)
    for group, key, lo, hi in (("bones", "length", 10.0, 1000.0), ("depth_suppression", "value", 0.0, 250.0)):
        sec = doc.get(group)
        if sec is None and group == "depth_suppression" and warned and group in cp.stderr:
            continue
        if not isinstance(sec, dict):
            return f"accepted a {group} section {type(sec).__name__}"
        names = _TRK_NAMES[group]
        if any(n not in sec for n in names) and not (warned and group in cp.stderr):
            return f"{group} lacks {[n for n in names if n not in sec]} and no warning said so"
        for k, v in sec.items():
            x = v.get(key) if isinstance(v, dict) else v
            if x is None:
                continue
            if not (_finite(x) and lo <= float(x) <= hi):
                return f"accepted {group}.{k}.{key} {x!r}"
    if _json_out(cp) is None:
        return "exit 0 but stdout is not JSON"
    return None


# --------------------------------------------------------------------------- the registry


def _guard(names: list[str]):  # noqa: ANN202
    return lambda f: [f.parent / n for n in names if (f.parent / n).exists()]


TARGETS: dict[str, Target] = {
    t.name: t
    for t in (
        Target(name="trc.info", seeds=_trc_seeds, argv=_argv_info, kind="text", check=_mocap_check, timeout_s=60.0),
        Target(name="c3d.info", seeds=_c3d_seeds, argv=_argv_info, kind="binary", check=_mocap_check, timeout_s=60.0),
        Target(
            name="asfamc.sim", seeds=_cmu_seeds, argv=_argv_asfamc, kind="text", check=_asfamc_check, timeout_s=180.0
        ),
        Target(
            name="board.print", seeds=_board_seeds, argv=_argv_board, kind="text", check=_board_check, timeout_s=60.0
        ),
        Target(
            name="intrinsics.extrinsics",
            seeds=_intr_seeds,
            argv=_argv_intr,
            kind="text",
            check=_intr_check,
            timeout_s=180.0,
        ),
        Target(
            name="calibration.postproc",
            seeds=_calib_seeds,
            argv=_argv_calib,
            kind="text",
            check=_calib_check,
            timeout_s=180.0,
            guarded=_guard(["capture.mcap", "mocap.trc"]),
        ),
        Target(
            name="subject.track",
            seeds=_trk_subject_seeds,
            argv=_argv_trk_subject,
            kind="text",
            check=_trk_subject_check,
            timeout_s=180.0,
            guarded=_guard(["capture.mcap", "groundtruth.mcap", "calibration.yaml"]),
        ),
        Target(
            name="subject.sim",
            seeds=_subject_seeds,
            argv=_argv_subject,
            kind="text",
            check=_subject_check,
            timeout_s=180.0,
        ),
    )
}


# --------------------------------------------------------------------------- a forking runner


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""


def _prewarm() -> None:
    """Import once, before forking, what the commands import lazily."""
    import importlib

    for m in (
        "yaml",
        "scipy.optimize",
        "scipy.spatial.transform",
        "scipy.interpolate",
        "cv2",
        "ezc3d",
        "mcap.reader",
        "rich.console",
        "rich.progress",
        "rich.table",
        "kinlab.__main__",
        "capture.mocapfile.trc",
        "capture.mocapfile.c3d",
        "capture.session",
        "calibration.pipeline",
        "calibration.extrinsics",
        "calibration.intrinsics",
        "calibration.boardprint",
        "calibration.sanity",
        "postproc.groundtruth",
        "postproc.clean",
        "postproc.quality",
        "labsim.asfamc",
        "labsim.subject",
        "capture.simsession",
        "capture.cli",
        "capture.info",
        "tracker.cli",
        "tracker.track_session",
        "tracker.evaluate",
        "tracker.runner",
        "postproc.cli",
        "matplotlib.pyplot",
        "tracker.kernels",
        "tracker.geodesic",
        "tracker.parts_forest",
        "tracker.staticbg",
        "tracker.skeleton",
        "postproc.refine",
        "postproc.gapfill.rigidfit",
        "labsim.kinect",
        "labsim.raycast",
        "labsim.mocapcams",
    ):
        try:
            importlib.import_module(m)
        except Exception:  # noqa: BLE001 — a missing optional module only costs start-up in the child
            pass
    _prewarm_numba()


def _prewarm_numba() -> None:
    """Load every numba kernel of kinlab's rooms from numba's on-disk cache, once, before forking.

    The same machine code a fresh ``kinlab`` process loads on first call (only the cache's entries for
    this CPU, never a new compilation); done per child it was ~0.8 s of CPU per tracking case."""
    try:
        from numba.core.registry import CPUDispatcher
    except ImportError:
        return
    rooms = ("tracker.", "postproc.", "labsim.", "capture.", "calibration.", "station.")
    for name, mod in list(sys.modules.items()):
        if mod is None or not name.startswith(rooms):
            continue
        for v in list(vars(mod).values()):
            if not isinstance(v, CPUDispatcher) or getattr(v, "__module__", None) != name:
                continue
            try:
                magic = v.targetctx.codegen().magic_tuple()
                for key in v._cache._cache_file._load_index():
                    if key[1] == magic:
                        v.compile(key[0])
            except Exception:  # noqa: BLE001 — no cache (yet): the child compiles, as a fresh process would
                pass


def _child(argv: list[str], cdir: Path) -> None:
    """In the forked child: run ``kinlab ARGV`` in-process with stdout/stderr to files; never returns."""
    code = 1
    try:
        os.chdir(cdir)
        for fd, name in ((1, "stdout"), (2, "stderr")):
            h = os.open(cdir / f".{name}", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(h, fd)
            os.close(h)
        os.environ.pop("KINLAB_DEBUG", None)
        os.environ.update(COLUMNS="200", TERM="dumb")
        from kinlab.__main__ import main

        try:
            main(argv)
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # noqa: BLE001 — what the user would see: a traceback
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def run_forked(
    targets: list,
    n: int,
    seed: int,
    jobs: int,
    work: Path,
    keep: bool = False,
    log: Path | None = None,
    only: list[int] | None = None,
) -> dict[str, dict]:
    """``n`` cases per target in forked children (the outcome rules of bench/fuzz.py); returns its results.

    ``only``: run just these case numbers of the ``n`` (the same inputs as in the full run: a replay)."""
    import signal
    from collections import Counter

    import fuzz
    from fuzz import CONTAINED

    _prewarm()
    results: dict[str, dict] = {}
    for ti, t in enumerate(targets):
        seeds = t.seeds(work / "seeds")
        _prewarm_numba()  # the seed commands may have just compiled (and cached) the kernels
        ss = np.random.SeedSequence([seed, ti, sum(map(ord, t.name))])
        rngs = [np.random.default_rng(s) for s in ss.spawn(n)]
        counts: Counter = Counter()
        examples: dict[str, list] = {}
        n_mod = 0
        n_contained = 0  # clean errors that say a native crash (in a child of kinlab) was contained
        cpu = 0.0
        t0 = time.perf_counter()
        running: dict[int, dict] = {}
        nxt = 0
        done = 0

        def start(i: int) -> None:
            rng = rngs[i]
            sf = seeds[int(rng.integers(0, len(seeds)))]
            cdir = work / t.name / f"case{i:05d}"
            shutil.rmtree(cdir, ignore_errors=True)
            cdir.mkdir(parents=True)
            data = sf.read_bytes()
            data, what = mutate_text(data, rng) if t.kind == "text" else fuzz.mutate(data, rng, t.kind)
            f = cdir / sf.name
            f.write_bytes(data)
            (cdir / ".seed").write_text(str(sf))
            argv = t.argv(f, cdir)
            guarded = [f, *t.guarded(f)]
            before = {str(g): _sha(g) for g in guarded}
            pid = os.fork()
            if pid == 0:
                _child(argv, cdir)
            running[pid] = {
                "i": i,
                "cdir": cdir,
                "f": f,
                "argv": argv,
                "what": what,
                "before": before,
                "t0": time.perf_counter(),
                "seed": sf.name,
            }

        def finish(pid: int, status: int | None, cpu_s: float) -> dict:
            c = running.pop(pid)
            wall = time.perf_counter() - c["t0"]
            out = (c["cdir"] / ".stdout").read_text(errors="replace")
            err = (c["cdir"] / ".stderr").read_text(errors="replace")
            modified = [g for g, h in c["before"].items() if _sha(Path(g)) != h]
            if status is None:
                outcome, rc, note = "hang", None, f"no exit in {t.timeout_s} s"
            elif os.WIFSIGNALED(status):
                outcome, rc = "native", -os.WTERMSIG(status)
                note = f"killed by signal {os.WTERMSIG(status)}; {err.strip().splitlines()[-1:] if err.strip() else ''}"
            else:
                rc = os.WEXITSTATUS(status)
                lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
                if "Traceback" in err or rc not in (0, 2):
                    outcome, note = "unhandled", "\n".join(err.strip().splitlines()[-3:])
                elif rc == 2:
                    outcome, note = ("clean", lines[0]) if lines else ("unhandled", "exit 2 without kinlab: error:")
                else:
                    cp = subprocess.CompletedProcess(c["argv"], 0, out, err)
                    bad = t.check(cp, c["f"]) if t.check is not None else None
                    outcome, note = ("wrong", bad) if bad else ("ok", "")
            rec = {
                "target": t.name,
                "seed": c["seed"],
                "mutation": c["what"],
                "outcome": outcome,
                "rc": rc,
                "modified": modified,
                "note": note,
                "wall_s": round(wall, 2),
                "cpu_s": round(cpu_s, 2),  # the child's user + system CPU (os.wait4's rusage)
                "argv": c["argv"],
            }
            if not keep and outcome in ("ok", "clean") and not modified:
                shutil.rmtree(c["cdir"], ignore_errors=True)
            return rec

        todo = sorted(set(only)) if only else list(range(n))
        while done < len(todo):
            while nxt < len(todo) and len(running) < max(1, jobs):
                start(todo[nxt])
                nxt += 1
            time.sleep(0.005)
            for pid in list(running):
                r_pid, status, ru = os.wait4(pid, os.WNOHANG)
                if r_pid == 0:
                    if time.perf_counter() - running[pid]["t0"] > t.timeout_s:
                        os.kill(pid, signal.SIGKILL)
                        _, _, ru = os.wait4(pid, 0)
                        rec = finish(pid, None, ru.ru_utime + ru.ru_stime)
                    else:
                        continue
                else:
                    rec = finish(pid, status, ru.ru_utime + ru.ru_stime)
                done += 1
                counts[rec["outcome"]] += 1
                cpu += rec["cpu_s"]
                n_mod += bool(rec["modified"])
                n_contained += rec["outcome"] == "clean" and CONTAINED in str(rec["note"])
                if rec["outcome"] not in ("ok", "clean") or rec["modified"]:
                    examples.setdefault(rec["outcome"], []).append(rec)
                if log is not None:
                    with open(log, "a") as fh:
                        fh.write(json.dumps(rec) + "\n")
                if done % 50 == 0 or done == len(todo):
                    el = time.perf_counter() - t0
                    print(
                        f"  {t.name}: {done}/{len(todo)} ({el:.0f} s, ETA {el / done * (len(todo) - done):.0f} s) "
                        + " ".join(f"{o} {counts[o]}" for o in fuzz.OUTCOMES if counts[o]),
                        file=sys.stderr,
                        flush=True,
                    )
        results[t.name] = {
            "inputs": len(todo),
            **{o: counts[o] for o in fuzz.OUTCOMES},
            "modified": n_mod,
            "contained": n_contained,
            "wall_s": round(time.perf_counter() - t0, 1),
            "cpu_s": round(cpu, 1),
            "examples": examples,
        }
    return results


def tally(log: Path) -> dict[str, dict]:
    """The results table of a ``--log`` file (one JSON line per case), e.g. of a run stopped early."""
    import fuzz

    res: dict[str, dict] = {}
    for line in log.read_text().splitlines():
        r = json.loads(line)
        d = res.setdefault(
            r["target"], {"inputs": 0, **dict.fromkeys(fuzz.OUTCOMES, 0), "modified": 0, "contained": 0, "wall_s": 0.0}
        )
        d["inputs"] += 1
        d[r["outcome"]] += 1
        d["modified"] += bool(r["modified"])
        d["contained"] += r["outcome"] == "clean" and fuzz.CONTAINED in str(r["note"])
        d["wall_s"] = round(d["wall_s"] + r["wall_s"], 1)  # summed per case (not the run's wall time)
        d["cpu_s"] = round(d.get("cpu_s", 0.0) + r.get("cpu_s", 0.0), 1)  # the children's CPU, summed
    return res


def markdown_table(res: dict[str, dict]) -> str:
    """The results of :func:`tally` as the Markdown table of docs/robustness.md."""
    cols = ("inputs", "ok", "clean", "contained", "wrong", "unhandled", "hang", "native", "modified", "cpu_s")
    out = ["| target | " + " | ".join(c.replace("_s", " s") for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, r in res.items():
        out.append(f"| {name} | " + " | ".join(str(r.get(c, "")) for c in cols) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    import argparse

    import fuzz

    ap = argparse.ArgumentParser(description="Text/vendor-file fuzz targets, run in forked children.")
    known = fuzz.TARGETS  # this file's targets and bench/fuzz.py's MCAP / .oni targets (all run forked)
    ap.add_argument("--targets", default="all", help=f"comma-separated: {', '.join(known)} (or all: this file's)")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--work", type=Path, default=Path(os.environ.get("TMPDIR", "/tmp")) / "kinlab_fuzz_text")
    ap.add_argument("--keep", action="store_true")
    ap.add_argument("--log", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--cases", default="", help="comma-separated case numbers to replay (of --n, same --seed)")
    ap.add_argument(
        "--tally", default=None, help="only print the table of --log files (comma-separated; e.g. a stopped run)"
    )
    ap.add_argument("--markdown", action="store_true", help="with --tally: a Markdown table (docs/robustness.md)")
    a = ap.parse_args(argv)
    if a.tally is not None:
        res: dict[str, dict] = {}
        for log in (Path(x) for x in a.tally.split(",") if x.strip()):
            for name, d in tally(log).items():
                if name in res:
                    res[name] = {
                        k: round(v + d[k], 1) if isinstance(v, float) else v + d[k] for k, v in res[name].items()
                    }
                else:
                    res[name] = d
        print(markdown_table(res) if a.markdown else fuzz.format_table(res))
        return 0
    names = list(TARGETS) if a.targets == "all" else [s.strip() for s in a.targets.split(",") if s.strip()]
    unknown = [s for s in names if s not in known]
    if unknown:
        ap.error(f"unknown targets {unknown}; known: {', '.join(known)}")
    a.work.mkdir(parents=True, exist_ok=True)
    print(
        f"fuzz_text: {fuzz.machine()}; seed {a.seed}, {a.n} inputs per target, {a.jobs} jobs (forked), work {a.work}",
        file=sys.stderr,
    )
    only = [int(c) for c in a.cases.split(",") if c.strip()] or None
    res = run_forked([known[s] for s in names], a.n, a.seed, a.jobs, a.work, keep=a.keep, log=a.log, only=only)
    print(fuzz.format_table(res))
    print(f"machine after: {fuzz.machine()}")
    for name, r in res.items():
        for outcome, ex in r["examples"].items():
            for e in ex[:5]:
                print(f"  {name} {outcome}: {e['mutation']} -> {str(e['note'])[:300]}")
    if a.json:
        a.json.write_text(json.dumps(res, indent=1, default=str))
    return 1 if sum(r["unhandled"] + r["hang"] + r["wrong"] + r["modified"] for r in res.values()) else 0


if __name__ == "__main__":
    raise SystemExit(main())
