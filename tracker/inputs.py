"""What ``kinlab track`` reads from a session: depth frames, background clip, calibration,
subject file, ground truth — each checked at the entry with a message that says what to run.

Sessions are read through ``capture.sessionreader.SessionReader``; the calibration through the
calibration room's ``load_calibration``; the subject file and ``groundtruth.mcap`` are
post-processing's (``docs/postproc.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from capture import sessionfiles, topics
from tracker import skeleton as sk
from tracker.errors import TrackerError

if TYPE_CHECKING:
    from tracker.staticbg import StaticScene

GT_FILE = sessionfiles.GROUNDTRUTH
GT_TOPIC = topics.GT_JOINTS
SUBJECT_FILE = sessionfiles.SUBJECT


class InputError(TrackerError):
    """A session lacks something the tracker needs."""


@dataclass(frozen=True)
class Inputs:
    """Everything a tracking run needs besides the frames.

    K : (3, 3); dist : (5,); dims : subject's body dimensions; background : (H, W) uint16 mm
    or None (depth gate); gt : {kinect frame index: (14, 3) metres, NaN where missing} or None.
    """

    session: Path
    K: np.ndarray
    dist: np.ndarray
    dims: sk.BodyDims
    background: np.ndarray | None = field(repr=False)
    gt: dict[int, np.ndarray] | None = field(repr=False)
    n_depth: int
    calibration: str
    subject_file: str
    segmented: bool = False  # the depth holds the person only (imported, background removed)
    static_scene: StaticScene | None = field(default=None, repr=False)  # tracker.staticbg: no background clip


def _reader(session: Path, name: str = sessionfiles.CAPTURE):
    from capture.sessionreader import SessionReader

    p = Path(session)
    if not (p / name).is_file() and not (p.is_file() and p.name == name):
        raise InputError(f"{p}: no {name} — is this a session folder (from `kinlab record` or `kinlab sim trial`)?")
    return SessionReader(p, name) if p.is_dir() else SessionReader(p.parent, name)


def depth_count(session: Path) -> int:
    from capture import topics

    with _reader(session) as r:
        info = r.topics.get(topics.DEPTH)
        return 0 if info is None else int(getattr(info, "count", 0) or 0)


def find_calibration(session: Path, calibration: Path | None) -> Path:
    """The calibration.yaml: given, else the one post-processing used, else beside the session."""
    if calibration is not None:
        return Path(calibration)
    gt = Path(session) / GT_FILE
    if gt.is_file():
        with _reader(session, GT_FILE) as r:
            meta = r.metadata.get("postproc", {})
        c = meta.get("calibration")
        if c and Path(c).is_file():
            return Path(c)
    for c in (Path(session) / sessionfiles.CALIBRATION_YAML, Path(session).parent / sessionfiles.CALIBRATION_YAML):
        if c.is_file():
            return c
    raise InputError(
        f"{session}: no calibration found (none given, none recorded by postproc, no calibration.yaml "
        "beside the session); pass --calibration calibration.yaml (from `kinlab calibrate extrinsics`)"
    )


def no_ground_truth(session: Path) -> str:
    """Why a session has no ground truth to use, for an error message: the file is missing, or it is
    there but holds no readable joint rows (cut or damaged; ``read_ground_truth`` returned nothing)."""
    p = Path(session) / GT_FILE
    if not p.exists():
        return f"no ground truth ({GT_FILE})"
    return f"{GT_FILE} holds no readable ground truth (the file is cut or damaged)"


def read_ground_truth(session: Path) -> dict[int, np.ndarray] | None:
    """Joints of groundtruth.mcap by Kinect frame index, metres, NaN where flagged missing."""
    p = Path(session) / GT_FILE
    if not p.is_file():
        return None
    out: dict[int, np.ndarray] = {}
    with _reader(session, GT_FILE) as r:
        for m in r.iter_messages([GT_TOPIC]):
            js = m.msg
            names = list(js.names)
            if names != list(sk.EVAL_JOINTS):
                idx = [names.index(j) for j in sk.EVAL_JOINTS]
            else:
                idx = list(range(14))
            J = np.stack([np.asarray(js.x, float), np.asarray(js.y, float), np.asarray(js.z, float)], axis=1)[idx]
            flags = np.asarray(js.flags)[idx]
            J[flags == 2] = np.nan
            out[int(js.kinect_frame)] = J
    return out


def capture_camera(session: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """Intrinsics (K (3, 3), D (5,)) of the depth images as the capture's CameraInfo states them."""
    with _reader(session) as r:
        for t in (topics.DEPTH_INFO, topics.COLOR_INFO):
            if t in r.topics:
                ci = r.camera_info(t)
                if ci is not None:
                    K = np.asarray(ci.k, float).reshape(3, 3)
                    D = np.zeros(5)
                    d = np.asarray(ci.d, float)[:5]
                    D[: d.size] = d
                    if np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0:
                        return K, D
    return None


def session_facts(session: Path) -> dict[str, str]:
    """The capture's ``session`` metadata record ({} when it has none)."""
    with _reader(session) as r:
        return dict(r.metadata.get("session", {}))


def reference_source(session: Path) -> str | None:
    """What the ground truth is: ``"mocap"`` (post-processing), the importer's named source (e.g.
    ``"kinect-sdk"``), or None without groundtruth.mcap."""
    p = Path(session) / GT_FILE
    if not p.is_file():
        return None
    with _reader(session, GT_FILE) as r:
        md = r.metadata
    if "postproc" in md:
        return "mocap"
    return str(md.get("groundtruth", {}).get("source", "unknown"))


SUBJECT_SOURCES = ("auto", "file", "reference", "depth")


def load(
    session: Path,
    calibration: Path | None = None,
    subject: Path | None = None,
    need_gt: bool = False,
    subject_from: str = "auto",
    static_background: bool = False,
) -> Inputs:
    """Check and load a session's inputs (module docstring). Raises :class:`InputError`.

    Camera: the calibration (given, post-processing's, or beside the session); an imported
    session (``kinlab import``) without one uses the intrinsics its capture states. Subject:
    ``subject_from`` "file" (``--subject`` or ``SESSION/subject.yaml``), "reference" (bone
    lengths and depth suppression from the reference skeleton in groundtruth.mcap,
    :mod:`tracker.bodymodel`), "depth" (from depth alone, :mod:`tracker.bodyfit`), "auto" (the
    file if there is one, else the reference skeleton of an imported session). Background: the
    session's background clip; without one (an imported dataset), and with ``static_background``
    (opt-in), the static scene estimated from the sequence itself (:mod:`tracker.staticbg`), which
    the tracker removes from the frames it sees.
    """
    session = Path(session)
    if subject_from not in SUBJECT_SOURCES:
        raise InputError(f"--subject-from {subject_from!r}: use one of {', '.join(SUBJECT_SOURCES)}")
    n = depth_count(session)
    if n == 0:
        raise InputError(
            f"{session}/capture.mcap has no depth frames on {topics.DEPTH}; the tracker works on depth "
            "— record the trial with the depth stream enabled"
        )
    facts = session_facts(session)
    imported = str(facts.get("source", "")).startswith("import:")
    segmented = str(facts.get("segmented", "false")).lower() == "true"
    try:
        cpath = find_calibration(session, calibration)
    except InputError:
        if not imported:
            raise
        cpath = None
    if cpath is not None:
        from calibration.calibfile import load_calibration
        from calibration.errors import CalibrationError

        try:
            cal = load_calibration(cpath)
        except CalibrationError as exc:
            raise InputError(f"calibration: {exc}") from None
        K, dist = cal.camera.K, cal.camera.D
        camera = str(cpath)
    else:
        cam = capture_camera(session)
        if cam is None:
            raise InputError(
                f"{session}: imported session without a calibration and without a usable CameraInfo; "
                "re-import it with the intrinsics (--intrinsics) or pass --calibration"
            )
        K, dist = cam
        camera = f"{session / sessionfiles.CAPTURE} CameraInfo (imported session)"
    gt = read_ground_truth(session)
    ref = reference_source(session)
    spath = Path(subject) if subject is not None else session / SUBJECT_FILE
    how = subject_from
    if how == "auto":
        how = (
            "file" if (subject is not None or spath.is_file()) else ("reference" if (gt and ref != "mocap") else "file")
        )
    if how == "file":
        if not spath.is_file():
            hint = (
                f"run `kinlab postproc {session} --calibration {cpath}` first, or pass --subject FILE"
                if not imported
                else "pass --subject FILE, or --subject-from reference|depth"
            )
            raise InputError(f"{session}: no subject file {spath.name} (bone lengths, depth suppression); {hint}")
        dims = sk.BodyDims.from_yaml(spath)
        subject_file = str(spath)
    elif how == "reference":
        if not gt:
            raise InputError(
                f"{session}: --subject-from reference needs a reference skeleton ({GT_FILE}); use --subject-from depth"
            )
        dims = _dims_from_reference(session, gt, K, facts.get("subject", ""), ref or "reference")
        subject_file = f"{session / GT_FILE} ({ref} skeleton: median bone lengths)"
    else:
        from tracker import bodyfit

        dims = bodyfit.dims_from_session(session, K, dist, facts.get("subject", ""))
        subject_file = f"{session / sessionfiles.CAPTURE} (bone lengths from depth alone)"
    if need_gt and not gt:
        raise InputError(
            f"{session}: --init truth needs ground truth, and {no_ground_truth(session)}; run `kinlab postproc "
            f"{session} --calibration {cpath}` (again), or use --init auto"
        )
    bg = None
    with _reader(session) as r:
        if topics.BG_DEPTH in r.topics:
            from tracker.detect import background_model

            frames = [f.image for f in r.iter_frames(topics.BG_DEPTH)]
            if frames:
                bg = background_model(np.stack(frames))
    scene = None
    if bg is None and static_background:
        from tracker import staticbg

        with _reader(session) as r:
            scene = staticbg.from_frames(r.iter_frames(topics.DEPTH), n, segmented)
    return Inputs(
        session,
        np.asarray(K, float),
        np.asarray(dist, float),
        dims,
        bg,
        gt,
        n,
        camera,
        subject_file,
        segmented,
        scene,
    )


def _dims_from_reference(
    session: Path, gt: dict[int, np.ndarray], K: np.ndarray, subject: str, source: str
) -> sk.BodyDims:
    """Body model from the reference skeleton of ``gt`` and up to 30 of the session's depth frames."""
    from tracker import bodymodel

    keys = sorted(gt)
    J = np.stack([gt[k] for k in keys])
    pick = set(keys[:: max(1, len(keys) // 30)])
    depths, idx = [], []
    with _reader(session) as r:
        for f in r.iter_frames(topics.DEPTH):
            if int(f.sequence) in pick:
                depths.append(f.image)
                idx.append(keys.index(int(f.sequence)))
    return bodymodel.dims_from_reference(J, depths, idx, K, subject, f"{session / GT_FILE} ({source})")
