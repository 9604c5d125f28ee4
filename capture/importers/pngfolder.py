"""A folder of 16-bit depth PNGs (+ colour, timestamps, intrinsics, reference joints) -> one session.

Layout (docs/importers.md "PNG folders"):

* depth folder: ``<prefix><number><suffix>.png``, 16-bit single channel, one size, numbered
  consecutively (the last group of digits of the name is the frame number; gaps refused);
  values in ``depth_scale`` units per metre (1000 = millimetres, TUM RGB-D uses 5000);
* colour folder (optional): ``.png``/``.jpg`` with the same frame numbers, same size as the
  depth (registered to it), stored as ``rgb8``;
* timestamps (optional): a text file, ``#`` comments; one line per frame in frame order with
  either ``seconds`` or ``seconds filename`` (TUM's ``depth.txt``; matched by file name);
  without it frame i is at i/fps;
* intrinsics (optional): YAML or JSON with ``fx fy cx cy`` and optional ``dist`` (plumb_bob
  k1 k2 p1 p2 k3) and ``width``/``height``; without it the Kinect v1 nominal intrinsics
  (f = 571.26 px at 640×480, centred) with a warning and ``intrinsics_source: nominal`` in provenance;
* joints (optional): ``.npz`` with ``joints`` (T, J, 3) metres in the camera optical frame,
  ``names`` (J,) and optionally ``frames`` (T,) frame numbers; or ``.csv`` with a header
  ``frame,<name>_x,<name>_y,<name>_z,…`` (metres, empty or NaN = missing). Names of kinlab's
  14 joints (H N RS LS RE LE RW LW RH LH RK LK RA LA) map to themselves, N falls back to the
  mid-point of RS and LS; other names are kept on the raw topic only.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from capture.importers.depthunits import check_depth_mm
from capture.importers.errors import ImportInputError
from capture.importers.output import ImportedSession
from capture.importers.reference import FROZEN_FRAMES, JOINTS14, build_reference

KINECT_F_640 = 571.26  # Kinect v1 nominal depth focal length at 640x480 (the SDK's 285.63 at 320x240)
_NUM = re.compile(r"^(.*?)(\d+)(\D*)$")
COLOUR_EXT = (".png", ".jpg", ".jpeg")


def numbered_files(folder: Path, exts: tuple[str, ...], what: str) -> dict[int, Path]:
    """{frame number: file} of a folder of numbered images; refuses mixed name patterns."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ImportInputError(f"{folder}: no such folder of {what} images")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in exts)
    if not files:
        raise ImportInputError(f"{folder}: no {'/'.join(exts)} files — give the folder that holds the {what} images")
    out: dict[int, Path] = {}
    patterns: dict[tuple[str, str], Path] = {}
    for p in files:
        m = _NUM.match(p.stem)
        if not m:
            raise ImportInputError(
                f"{p}: the name has no frame number; {what} images must be numbered (e.g. 000000.png)"
            )
        n = int(m.group(2))
        patterns.setdefault((m.group(1), m.group(3) + p.suffix.lower()), p)
        if n in out:
            raise ImportInputError(f"{p} and {out[n]} both carry frame number {n}; keep one file per frame")
        out[n] = p
    if len(patterns) > 1:
        ex = ", ".join(p.name for p in list(patterns.values())[:4])
        raise ImportInputError(
            f"{folder}: {what} file names follow {len(patterns)} different patterns ({ex}); keep one"
            " numbered sequence per folder"
        )
    return dict(sorted(out.items()))


def check_consecutive(numbers: list[int], folder: Path, what: str) -> None:
    """Frame numbers must run without gaps."""
    arr = np.asarray(numbers)
    gaps = np.nonzero(np.diff(arr) != 1)[0]
    if gaps.size:
        missing = [int(v) for g in gaps[:5] for v in range(arr[g] + 1, arr[g + 1])][:10]
        n_missing = int(sum(arr[g + 1] - arr[g] - 1 for g in gaps))
        raise ImportInputError(
            f"{folder}: the {what} numbering has {gaps.size} gap(s), {n_missing} frame number(s) missing (first:"
            f" {', '.join(map(str, missing))}; after frame {int(arr[gaps[0]])}). Every frame from {int(arr[0])} to"
            f" {int(arr[-1])} must be there: restore the missing files, or import the runs before and after the gap"
            " separately (if the names are times, number the files 0, 1, 2, … and give the times with --timestamps)"
        )


def read_depth_png(path: Path, size: tuple[int, int] | None, depth_scale: float) -> np.ndarray:
    """(H, W) uint16 mm of one depth PNG, checked (bit depth, channels, size, unit)."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ImportInputError(f"{path}: cannot be read as an image (damaged or not a PNG)")
    if img.dtype != np.uint16:
        raise ImportInputError(
            f"{path}: {img.dtype.itemsize * 8}-bit PNG; depth must be a 16-bit single-channel PNG"
            " (an 8-bit image is a visualisation, its depth is lost): export the raw 16-bit depth"
        )
    if img.ndim != 2:
        raise ImportInputError(f"{path}: 16-bit PNG with {img.shape[2]} channels; depth must have one channel")
    if size is not None and img.shape != size:
        raise ImportInputError(
            f"{path}: image size {img.shape[1]}x{img.shape[0]} differs from the first frame's"
            f" {size[1]}x{size[0]}; every depth frame of a session must have the same size"
        )
    if depth_scale != 1000.0:
        img = np.round(img.astype(np.float64) * (1000.0 / depth_scale))
        img = np.clip(img, 0, 65535).astype(np.uint16)
    return check_depth_mm(img, f"{path}", scale_hint="--depth-scale")


class _LazyDepth:
    """Sequence of depth frames read on access (the folder may not fit in memory)."""

    def __init__(self, files: list[Path], size: tuple[int, int], depth_scale: float) -> None:
        self.files, self.size, self.depth_scale = files, size, depth_scale

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, i: int) -> np.ndarray:
        return read_depth_png(self.files[i], self.size, self.depth_scale)


class _LazyColour:
    def __init__(self, files: list[Path], size: tuple[int, int]) -> None:
        self.files, self.size = files, size

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, i: int) -> np.ndarray:
        import cv2

        p = self.files[i]
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ImportInputError(f"{p}: cannot be read as an image")
        if img.dtype != np.uint8:
            raise ImportInputError(f"{p}: colour image of type {img.dtype}; give 8-bit colour images")
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
        elif img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
        else:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        if img.shape[:2] != self.size:
            raise ImportInputError(
                f"{p}: colour size {img.shape[1]}x{img.shape[0]} differs from the depth's"
                f" {self.size[1]}x{self.size[0]}; kinlab needs colour registered to depth (same size)"
            )
        return img


def read_intrinsics(path: Path, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(K (3, 3), D (5,)) from a YAML/JSON file with fx fy cx cy [dist] [width height]."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise ImportInputError(f"--intrinsics {path}: no such file") from None
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ImportInputError(f"--intrinsics {path}: not readable YAML/JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ImportInputError(f"--intrinsics {path}: expected a mapping with fx, fy, cx, cy (and optional dist)")
    vals = {}
    for k in ("fx", "fy", "cx", "cy"):
        if k not in data:
            raise ImportInputError(f"--intrinsics {path}: no {k!r}; the file needs fx, fy, cx, cy in pixels")
        try:
            vals[k] = float(data[k])
        except (TypeError, ValueError):
            raise ImportInputError(f"--intrinsics {path}: {k} = {data[k]!r} is not a number") from None
    if vals["fx"] <= 0 or vals["fy"] <= 0:
        raise ImportInputError(f"--intrinsics {path}: fx and fy must be positive (got {vals['fx']}, {vals['fy']})")
    h, w = size
    for k, n in (("width", w), ("height", h)):
        if k in data and int(data[k]) != n:
            raise ImportInputError(
                f"--intrinsics {path}: {k} {data[k]} but the depth images are {w}x{h}; give the"
                " intrinsics of the depth image's resolution"
            )
    dist = data.get("dist", data.get("D", [])) or []
    try:
        dist = [float(v) for v in dist]
    except (TypeError, ValueError):
        raise ImportInputError(f"--intrinsics {path}: dist must be a list of numbers (k1 k2 p1 p2 k3)") from None
    if len(dist) > 5:
        raise ImportInputError(
            f"--intrinsics {path}: dist has {len(dist)} values; kinlab takes plumb_bob k1 k2 p1 p2 k3"
        )
    D = np.zeros(5)
    D[: len(dist)] = dist
    K = np.array([[vals["fx"], 0, vals["cx"]], [0, vals["fy"], vals["cy"]], [0, 0, 1.0]])
    return K, D


def read_timestamps(path: Path, files: list[Path]) -> np.ndarray:
    """(T,) seconds per depth frame from a ``seconds`` or ``seconds filename`` text file."""
    try:
        lines = Path(path).read_text().splitlines()
    except FileNotFoundError:
        raise ImportInputError(f"--timestamps {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ImportInputError(f"--timestamps {path}: cannot read it ({exc})") from None
    rows = []
    for ln, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = re.split(r"[,\s]+", s)
        try:
            secs = float(parts[0])
        except ValueError:
            raise ImportInputError(f"--timestamps {path} line {ln}: {parts[0]!r} is not a time in seconds") from None
        rows.append((secs, Path(parts[1]).name if len(parts) > 1 else None, ln))
    by_name = all(r[1] is not None for r in rows) and bool(rows)
    if by_name:
        table = {name: (t, ln) for t, name, ln in rows}
        missing = [p.name for p in files if p.name not in table]
        if missing:
            raise ImportInputError(
                f"--timestamps {path}: no line for {len(missing)} depth file(s) (first: {missing[0]});"
                " give one 'seconds filename' line per depth image"
            )
        t = np.array([table[p.name][0] for p in files])
    else:
        if len(rows) != len(files):
            raise ImportInputError(
                f"--timestamps {path}: {len(rows)} times for {len(files)} depth frames; give one line"
                " per frame in frame order"
            )
        t = np.array([r[0] for r in rows])
    if not np.all(np.isfinite(t)):
        raise ImportInputError(f"--timestamps {path}: non-finite time")
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        raise ImportInputError(
            f"--timestamps {path}: times do not increase at frame {int(bad[0]) + 1} ({files[bad[0] + 1].name}:"
            f" {t[bad[0]]:.6f} -> {t[bad[0] + 1]:.6f} s)"
        )
    return t


def read_joints(path: Path, numbers: list[int]) -> tuple[np.ndarray, tuple[str, ...]]:
    """(T, J, 3) metres and names from a joints .npz/.csv, one row per depth frame number."""
    path = Path(path)
    if not path.is_file():
        raise ImportInputError(f"--joints {path}: no such file")
    if path.suffix.lower() == ".npz":
        try:
            z = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise ImportInputError(f"--joints {path}: not a readable .npz ({exc})") from None
        for k in ("joints", "names"):
            if k not in z.files:
                raise ImportInputError(
                    f"--joints {path}: no array {k!r} (holds {z.files}); need 'joints' (T, J, 3)"
                    " metres and 'names' (J,)"
                )
        P = np.asarray(z["joints"], dtype=float)
        names = tuple(str(n) for n in z["names"])
        frames = np.asarray(z["frames"]).astype(int).tolist() if "frames" in z.files else None
        if P.ndim != 3 or P.shape[2] != 3 or P.shape[1] != len(names):
            raise ImportInputError(
                f"--joints {path}: 'joints' has shape {P.shape}; expected (frames, {len(names)}, 3) to match 'names'"
            )
    elif path.suffix.lower() == ".csv":
        import csv

        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows:
            raise ImportInputError(f"--joints {path}: empty file")
        head = [h.strip() for h in rows[0]]
        if head[0] != "frame" or (len(head) - 1) % 3 or len(head) < 4:
            raise ImportInputError(
                f"--joints {path}: header must be frame,<name>_x,<name>_y,<name>_z,... (got {','.join(head[:7])}…)"
            )
        names_l = []
        for i in range(1, len(head), 3):
            trip = head[i : i + 3]
            base = trip[0][:-2]
            if trip != [f"{base}_x", f"{base}_y", f"{base}_z"]:
                raise ImportInputError(f"--joints {path}: columns {','.join(trip)} are not <name>_x,<name>_y,<name>_z")
            names_l.append(base)
        names = tuple(names_l)
        frames, vals = [], []
        for ln, r in enumerate(rows[1:], 2):
            if not r or not "".join(r).strip():
                continue
            if len(r) != len(head):
                raise ImportInputError(f"--joints {path} line {ln}: {len(r)} values, header has {len(head)}")
            try:
                frames.append(int(r[0]))
                vals.append([float(v) if v.strip() else np.nan for v in r[1:]])
            except ValueError as exc:
                raise ImportInputError(f"--joints {path} line {ln}: {exc}") from None
        P = np.asarray(vals, dtype=float).reshape(len(vals), len(names), 3)
    else:
        raise ImportInputError(f"--joints {path}: give a .npz or .csv file (docs/importers.md)")
    if frames is None:
        if P.shape[0] != len(numbers):
            raise ImportInputError(f"--joints {path}: {P.shape[0]} frames of joints for {len(numbers)} depth frames")
    else:
        pos = {n: i for i, n in enumerate(frames)}
        if len(pos) != len(frames):
            raise ImportInputError(f"--joints {path}: a frame number appears twice")
        lack = [n for n in numbers if n not in pos]
        extra = sorted(set(frames) - set(numbers))
        if lack or extra:
            raise ImportInputError(
                f"--joints {path}: joints must have one row per depth frame; no row for frame(s)"
                f" {lack[:5]}" + (f", rows for frames without depth {extra[:5]}" if extra else "")
            )
        P = P[[pos[n] for n in numbers]]
    z = P[:, :, 2][np.isfinite(P[:, :, 2]) & (P[:, :, 2] > 0)]
    if z.size and np.median(z) > 20.0:
        raise ImportInputError(f"--joints {path}: median z {np.median(z):g}: that is millimetres; give metres")
    return P, names


def joint_mapping(names: tuple[str, ...]) -> tuple[dict[str, tuple[str, ...]], list[str]]:
    """14-joint mapping from kinlab joint names in ``names``; (mapping, joints that cannot be derived)."""
    mapping: dict[str, tuple[str, ...]] = {}
    absent: list[str] = []
    for j in JOINTS14:
        if j in names:
            mapping[j] = (j,)
        elif j == "N" and "RS" in names and "LS" in names:
            mapping[j] = ("LS", "RS")
        else:
            absent.append(j)
    return mapping, absent


def read_folder(
    depth_dir: Path,
    *,
    intrinsics: Path | None = None,
    colour_dir: Path | None = None,
    timestamps: Path | None = None,
    joints: Path | None = None,
    joints_source: str = "reference",
    fps: float = 30.0,
    depth_scale: float = 1000.0,
    segmented: bool = False,
    session: dict[str, str] | None = None,
    dataset: str = "",
    licence: str = "",
    frozen_frames: int = FROZEN_FRAMES,
    warn: Callable[[str], None] = lambda m: None,
) -> ImportedSession:
    """A depth PNG folder (module docstring) as an :class:`ImportedSession`."""
    depth_dir = Path(depth_dir)
    if not fps > 0:
        raise ImportInputError(f"--fps {fps}: must be > 0")
    if not depth_scale > 0:
        raise ImportInputError(f"--depth-scale {depth_scale}: must be > 0 (units per metre; 1000 = millimetres)")
    dmap = numbered_files(depth_dir, (".png",), "depth")
    numbers = list(dmap)
    check_consecutive(numbers, depth_dir, "depth")
    files = list(dmap.values())
    first = read_depth_png(files[0], None, depth_scale)
    size = first.shape
    h, w = size
    prov = {
        "dataset": dataset or "unnamed depth PNG folder",
        "licence": licence or "not stated (ask the data's owner)",
        "source_dir": str(depth_dir.resolve()),
        "source_files": f"{files[0].name} .. {files[-1].name} ({len(files)} files)",
        "importer": "capture.importers.pngfolder",
        "first_frame_number": str(numbers[0]),
        "depth_scale": repr(depth_scale),
    }
    if intrinsics is not None:
        K, D = read_intrinsics(intrinsics, size)
        prov["intrinsics_source"] = str(Path(intrinsics).name)
    else:
        f = KINECT_F_640 * w / 640.0
        K, D = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]]), np.zeros(5)
        prov["intrinsics_source"] = "nominal Kinect v1 (no --intrinsics given)"
        warn(f"{depth_dir}: no --intrinsics given: using the Kinect v1 nominal f = {f:.2f} px, centred, no distortion")
    colour = None
    if colour_dir is not None:
        cmap = numbered_files(colour_dir, COLOUR_EXT, "colour")
        lack = [n for n in numbers if n not in cmap]
        if lack:
            raise ImportInputError(
                f"--colour {colour_dir}: no colour image for frame number(s) {lack[:5]}"
                f"{' …' if len(lack) > 5 else ''}; colour must have the depth's numbering"
            )
        colour = _LazyColour([cmap[n] for n in numbers], size)
        prov["colour_dir"] = str(Path(colour_dir).resolve())
    if timestamps is not None:
        t_s = read_timestamps(timestamps, files)
        dev_us = np.round(t_s * 1e6).astype(np.int64)
        stamps = np.round(t_s * 1e9).astype(np.int64)
        clock = f"imported: times of {Path(timestamps).name}"
        prov["timestamps_file"] = str(Path(timestamps).name)
    else:
        dev_us = np.round(np.arange(len(files)) * 1e6 / fps).astype(np.int64)
        stamps = np.round(np.arange(len(files)) * 1e9 / fps).astype(np.int64)
        clock = f"imported: no timestamps; frame i at i/{fps:g} s from 0"
    ref = None
    ref_meta: dict[str, str] = {}
    if joints is not None:
        P, names = read_joints(joints, numbers)
        mapping, absent = joint_mapping(names)
        if not mapping:
            raise ImportInputError(
                f"--joints {joints}: none of the names {list(names)[:6]} is a kinlab joint"
                f" ({' '.join(JOINTS14)}); rename the columns/names to kinlab's joints"
            )
        if absent:
            warn(f"--joints {joints}: no {' '.join(absent)}: these joints are missing (flag 2) in every frame")
        ref = build_reference(P, names, mapping, joints_source, frozen_frames)
        ref_meta = {"joints_file": str(Path(joints).name)}
        prov["joints_file"] = str(Path(joints).name)
    sess = {k: v for k, v in (session or {}).items() if v}
    sess.update({"source": "import:png", "clock": clock})
    return ImportedSession(
        name=depth_dir.name,
        depth=_LazyDepth(files, size, depth_scale),
        width=w,
        height=h,
        K=K,
        D=D,
        device_timestamps_us=dev_us,
        stamps_ns=stamps,
        session=sess,
        provenance=prov,
        device={
            "spec": "import:png",
            "vendor": "",
            "name": "depth PNG folder",
            "uri": str(depth_dir),
            "serial": "",
            "fps": repr(float(fps)) if timestamps is None else "",
            "depth_registration": "colour registered to depth (same size)"
            if colour is not None
            else "none: depth only, the camera frame is the depth camera's",
        },
        segmented=segmented,
        colour=colour,
        reference=ref,
        reference_meta=ref_meta,
    )
