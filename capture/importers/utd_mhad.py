"""UTD-MHAD (Chen, Jafari, Kehtarnavaz, ICIP 2015): Kinect v1 depth + Kinect SDK skeleton.

Input, per sequence ``a{action}_s{subject}_t{trial}``: ``*_depth.mat`` with ``d_depth``
uint16 (240, 320, T) millimetres, background removed (only the person is non-zero), and
``*_skeleton.mat`` with ``d_skel`` float64 (20, 3, T) metres in Kinect SDK skeleton space
(docs/importers.md).

Frames (measured on the data, docs/importers.md "Handedness"):

* SDK skeleton space is right-handed, y up, z away from the sensor, so +x points to the
  *sensor's left* — the right of a person facing the sensor. The SDK's joint labels are the
  person's own (anatomical) sides.
* The stored depth image is the SDK's *mirrored* image: its column grows with SDK x,
  ``u = 160 + 285.63·x/z`` — a person's right hand appears on the image's right.

The importer flips every depth image left-right (column ``u -> 319 − u``), so it becomes
a real camera image, and turns the skeleton into kinlab's camera optical frame by a
rotation of 180° about z: ``(x, y, z)_cam = (−x, −y, z)_sdk``. Then
``K = [[285.63, 0, 159], [0, 285.63, 120], [0, 0, 1]]`` projects each joint onto the
person in the stored (flipped) image, and the person's right arm lies on the image's left.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from capture.importers.depthunits import check_depth_mm
from capture.importers.errors import ImportInputError
from capture.importers.output import ImportedSession
from capture.importers.reference import FROZEN_FRAMES, build_reference

DATASET = "UTD-MHAD"
LICENCE = (
    'research use only; cite C. Chen, R. Jafari, N. Kehtarnavaz, "UTD-MHAD: A Multimodal Dataset for Human'
    ' Action Recognition Utilizing a Depth Camera and a Wearable Inertial Sensor", ICIP 2015'
)
URL = "https://personal.utdallas.edu/~kehtar/UTD-MHAD.html"
FPS = 30.0
WIDTH, HEIGHT = 320, 240
F_SDK = 285.63  # NUI_CAMERA_SKELETON_TO_DEPTH_IMAGE_MULTIPLIER_320x240 (= 571.26 / 2)
CX_SDK, CY_SDK = 160.0, 120.0  # the SDK's projection centre in the stored (mirrored) image
# joint order of Skeleton_joint_order.txt (the Kinect SDK v1 20 joints)
SDK_JOINTS = (
    "head",
    "shoulder_center",
    "spine",
    "hip_center",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_foot",
)
# kinlab's 14 joints from the SDK's (docs/importers.md): N is the shoulder mid-point, not shoulder_center
MAPPING = {
    "H": ("head",),
    "N": ("left_shoulder", "right_shoulder"),
    "RS": ("right_shoulder",),
    "LS": ("left_shoulder",),
    "RE": ("right_elbow",),
    "LE": ("left_elbow",),
    "RW": ("right_wrist",),
    "LW": ("left_wrist",),
    "RH": ("right_hip",),
    "LH": ("left_hip",),
    "RK": ("right_knee",),
    "LK": ("left_knee",),
    "RA": ("right_ankle",),
    "LA": ("left_ankle",),
}
# SDK skeleton space -> kinlab camera optical frame (a proper rotation, det +1)
R_CAM_SDK = np.diag([-1.0, -1.0, 1.0])
NAME_RE = re.compile(r"^a(\d+)_s(\d+)_t(\d+)_depth\.mat$")


def intrinsics() -> np.ndarray:
    """(3, 3) K of the imported (un-mirrored) 320×240 depth image."""
    return np.array([[F_SDK, 0.0, (WIDTH - 1) - CX_SDK], [0.0, F_SDK, CY_SDK], [0.0, 0.0, 1.0]])


def parse_name(depth_file: Path) -> tuple[int, int, int]:
    """(action, subject, trial) of ``a{A}_s{S}_t{T}_depth.mat``."""
    m = NAME_RE.match(Path(depth_file).name)
    if not m:
        raise ImportInputError(
            f"{depth_file}: not a UTD-MHAD depth file name (expected a<action>_s<subject>_t<trial>"
            "_depth.mat, e.g. a1_s1_t1_depth.mat)"
        )
    return int(m.group(1)), int(m.group(2)), int(m.group(3))


def session_name(action: int, subject: int, trial: int) -> str:
    """kinlab session name, e.g. ``S1_A01_T1``."""
    return f"S{subject}_A{action:02d}_T{trial}"


def _loadmat(path: Path, var: str, what: str) -> np.ndarray:
    import scipy.io

    if not path.is_file():
        raise ImportInputError(
            f"{path}: no such file; UTD-MHAD keeps the {what} of each sequence beside its depth"
            " file (a<A>_s<S>_t<T>_skeleton.mat next to a<A>_s<S>_t<T>_depth.mat)"
        )
    try:
        mat = scipy.io.loadmat(str(path), variable_names=[var])
    except Exception as exc:  # scipy raises ValueError / MatReadError / NotImplementedError (v7.3 HDF5)
        raise ImportInputError(
            f"{path}: cannot read it as a MATLAB file ({type(exc).__name__}: {exc});"
            " give the UTD-MHAD .mat file as published"
        ) from None
    if var not in mat:
        try:
            names = [n for n, *_ in scipy.io.whosmat(str(path))]
        except Exception:
            names = []
        raise ImportInputError(
            f"{path}: no variable {var!r} (the file holds {names or 'no variables'}); a UTD-MHAD"
            f" {what} file stores its data in {var!r}"
        )
    return np.asarray(mat[var])


def load_depth(path: Path) -> np.ndarray:
    """(T, 240, 320) uint16 mm as stored (mirrored), checked."""
    d = _loadmat(path, "d_depth", "depth")
    if d.ndim != 3 or d.shape[:2] != (HEIGHT, WIDTH):
        raise ImportInputError(f"{path}: variable 'd_depth' has shape {d.shape}, expected ({HEIGHT}, {WIDTH}, frames)")
    d = check_depth_mm(d, f"{path} variable 'd_depth'")
    return np.ascontiguousarray(np.moveaxis(d, 2, 0))


def load_skeleton(path: Path) -> np.ndarray:
    """(T, 20, 3) metres, SDK skeleton space as stored."""
    s = _loadmat(path, "d_skel", "skeleton")
    if s.ndim != 3 or s.shape[:2] != (len(SDK_JOINTS), 3):
        raise ImportInputError(
            f"{path}: variable 'd_skel' has shape {s.shape}, expected ({len(SDK_JOINTS)}, 3,"
            " frames) (20 Kinect SDK joints × x y z)"
        )
    if s.dtype.kind not in "fiu":
        raise ImportInputError(f"{path}: variable 'd_skel' is {s.dtype}, expected float metres")
    s = np.moveaxis(s.astype(float), 2, 0)
    z = s[:, :, 2][np.isfinite(s[:, :, 2]) & (s[:, :, 2] > 0)]
    if z.size and np.median(z) > 20.0:
        raise ImportInputError(
            f"{path}: variable 'd_skel' has a median depth z of {np.median(z):g}: that is"
            " millimetres, not the metres of Kinect SDK skeleton space; give the file as published"
        )
    return s


def to_camera(skel_sdk: np.ndarray) -> np.ndarray:
    """(T, J, 3) SDK skeleton space -> kinlab camera optical frame (see module docstring)."""
    return np.asarray(skel_sdk, float) @ R_CAM_SDK.T


def unmirror(depth: np.ndarray) -> np.ndarray:
    """(T, H, W) SDK (mirrored) depth images -> real camera images (left-right flip)."""
    return np.ascontiguousarray(depth[:, :, ::-1])


def read_sequence(depth_file: Path, frozen_frames: int = FROZEN_FRAMES) -> ImportedSession:
    """One UTD-MHAD sequence (depth file + the skeleton file beside it) as an :class:`ImportedSession`."""
    from capture.importers import output

    depth_file = Path(depth_file)
    action, subject, trial = parse_name(depth_file)
    skel_file = depth_file.with_name(depth_file.name.replace("_depth.mat", "_skeleton.mat"))
    depth = load_depth(depth_file)
    skel = load_skeleton(skel_file)
    if skel.shape[0] != depth.shape[0]:
        raise ImportInputError(
            f"{skel_file}: variable 'd_skel' has {skel.shape[0]} frames but {depth_file.name} variable 'd_depth' has"
            f" {depth.shape[0]}; a UTD-MHAD sequence has one skeleton per depth frame — check that the two files"
            " belong to the same sequence"
        )
    T = depth.shape[0]
    ref = build_reference(to_camera(skel), SDK_JOINTS, MAPPING, "kinect-sdk", frozen_frames)
    t_us = np.round(np.arange(T) * 1e6 / FPS).astype(np.int64)
    name = session_name(action, subject, trial)
    return output.ImportedSession(
        name=name,
        depth=unmirror(depth),
        width=WIDTH,
        height=HEIGHT,
        K=intrinsics(),
        D=np.zeros(5),
        device_timestamps_us=t_us,
        stamps_ns=np.round(np.arange(T) * 1e9 / FPS).astype(np.int64),
        session={
            "subject": f"S{subject}",
            "motion": f"A{action:02d}",
            "trial": str(trial),
            "source": "import:utd-mhad",
            "clock": "imported: frame i at i/30 s (the dataset has no timestamps)",
        },
        provenance={
            "dataset": DATASET,
            "url": URL,
            "licence": LICENCE,
            "source_files": f"{depth_file.name} {skel_file.name}",
            "source_dir": str(depth_file.parent.resolve()),
            "importer": "capture.importers.utd_mhad",
            "action": str(action),
            "subject": str(subject),
            "trial": str(trial),
            "depth_transform": "left-right flip of d_depth (the SDK image is mirrored): column u -> 319 - u",
            "skeleton_transform": "(x, y, z)_camera = (-x, -y, z)_sdk (180 deg about z)",
            "segmented": "background removed by the dataset: every non-zero pixel is the person",
        },
        device={
            "spec": "import:utd-mhad",
            "vendor": "Microsoft",
            "name": "Kinect v1, Kinect for Windows SDK",
            "uri": str(depth_file),
            "serial": "",
            "fps": repr(FPS),
            "depth_registration": "none: depth only, the camera frame is the depth camera's",
            "intrinsics": "Kinect SDK nominal: f = 285.63 px at 320x240, no distortion",
        },
        segmented=True,
        reference=ref,
        reference_meta={
            "dataset_joint_order": "Skeleton_joint_order.txt (Kinect SDK v1 20 joints)",
            "note": "the SDK places joints inside the body (the depth surface lies ~66 mm in front)",
        },
    )


def find_sequences(folder: Path) -> list[Path]:
    """Depth files ``a*_s*_t*_depth.mat`` of a folder, ordered by subject, action, trial."""
    folder = Path(folder)
    files = [p for p in folder.iterdir() if NAME_RE.match(p.name)]
    if not files:
        raise ImportInputError(f"{folder}: no UTD-MHAD depth files (a<A>_s<S>_t<T>_depth.mat) in this folder")

    def key(p: Path) -> tuple[int, int, int]:
        a, s, t = parse_name(p)
        return s, a, t

    return sorted(files, key=key)
