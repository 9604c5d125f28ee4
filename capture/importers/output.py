"""Write an imported sequence as an ordinary kinlab session folder, atomically.

``capture.mcap`` (docs/session-format.md): metadata ``device``, ``session``, ``provenance``
(and ``recording`` at the end), CameraInfo on the depth and colour info topics (depth is
the camera: an imported session's camera frame is its depth camera), one ``16UC1`` depth
image per frame at the native resolution (+ ``rgb8`` colour when given), one FrameStamp
per image. ``groundtruth.mcap`` (when a reference skeleton exists): metadata
``groundtruth`` and the 14 joints on :data:`capture.topics.GT_JOINTS`, the source's own
joints on :data:`capture.topics.GT_REFERENCE_RAW` (both ``kinlab_msgs/msg/JointSet``).

Output is written into a hidden temporary folder beside the target and renamed when
complete (:func:`atomic_output`): an interrupted import leaves no ``capture.mcap`` where a
later stage would look.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from capture.importers.errors import ImportInputError
from capture.importers.reference import JOINTS14, ReferenceSkeleton
from capture.sessionfiles import GROUNDTRUTH as GT_FILE

DATASET_INDEX = "import.json"  # written at the top of a dataset folder made by one import


class Frames(Protocol):
    """T images indexable by frame number: an array (T, H, W[, 3]) or a lazy sequence that reads each."""

    def __len__(self) -> int: ...

    def __getitem__(self, i: int, /) -> np.ndarray: ...


@dataclass(frozen=True)
class ImportedSession:
    """One sequence ready to be written.

    depth : T frames, each (H, W) uint16 mm in a real (non-mirrored) camera image, indexable
    (an array (T, H, W) or a lazy sequence); colour : T frames (H, W, 3) uint8 RGB or None.
    K : (3, 3) intrinsics of the depth image; D : (5,) plumb_bob k1 k2 p1 p2 k3.
    device_timestamps_us, stamps_ns : (T,) int64 per frame (device clock; mapped host time).
    session / provenance / device : flat str->str metadata; segmented : background removed.
    reference : the reference skeleton or None; reference_meta : extra ``groundtruth`` metadata.
    """

    name: str
    depth: Frames = field(repr=False)
    width: int
    height: int
    K: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)
    device_timestamps_us: np.ndarray = field(repr=False)
    stamps_ns: np.ndarray = field(repr=False)
    session: dict[str, str]
    provenance: dict[str, str]
    device: dict[str, str]
    segmented: bool
    colour: Frames | None = field(default=None, repr=False)
    reference: ReferenceSkeleton | None = field(default=None, repr=False)
    reference_meta: dict[str, str] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return len(self.depth)


def write_session(
    seq: ImportedSession, out_dir: Path, *, compression: str = "zstd", on_frame: Callable[[int], None] | None = None
) -> dict[str, Any]:
    """Write ``seq`` into the (new or empty) folder ``out_dir``; returns a summary dict."""
    from capture import topics
    from capture.sessionfiles import CAPTURE as CAPTURE_FILE
    from capture.sessionwriter import SessionWriter
    from capture.version import version

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    T = seq.n_frames
    if T == 0:
        raise ImportInputError(f"{seq.provenance.get('source_files', seq.name)}: no frames to import")
    st = np.asarray(seq.stamps_ns, dtype=np.int64)
    dev = np.asarray(seq.device_timestamps_us, dtype=np.int64)
    if st.shape != (T,) or dev.shape != (T,):
        raise ImportInputError(f"{seq.name}: {T} frames but {st.size} timestamps")
    K = np.asarray(seq.K, float).reshape(3, 3)
    D = np.zeros(5) if seq.D is None else np.asarray(seq.D, float).reshape(-1)
    session = {**seq.session, "segmented": "true" if seq.segmented else "false", "software_version": version()}
    device = {
        **seq.device,
        "width": str(seq.width),
        "height": str(seq.height),
        "K": " ".join(repr(float(v)) for v in K.reshape(-1)),
        "D": " ".join(repr(float(v)) for v in D),
    }
    # the recorder's layout (each image in chunks of its own): postproc and track read only what they use
    with SessionWriter(out_dir / CAPTURE_FILE, compression=compression, split_images=True) as w:
        w.add_metadata("device", device)
        w.add_metadata("session", session)
        w.add_metadata("provenance", seq.provenance)
        for t in (topics.COLOR_INFO, topics.DEPTH_INFO):  # depth is the camera (registered to itself)
            w.write_camera_info(
                t, K=K, D=D, width=seq.width, height=seq.height, stamp_ns=int(st[0]), log_time_ns=int(st[0])
            )
        for i in range(T):
            img = seq.depth[i]
            if img.shape != (seq.height, seq.width) or img.dtype != np.uint16:
                raise ImportInputError(
                    f"{seq.name}: depth frame {i} is {img.shape} {img.dtype}, expected"
                    f" ({seq.height}, {seq.width}) uint16 like the first frame"
                )
            w.write_image(topics.DEPTH, img, encoding="16UC1", stamp_ns=int(st[i]), log_time_ns=int(st[i]), sequence=i)
            w.write_frame_stamp(
                stream="depth",
                frame_index=i,
                device_timestamp_us=int(dev[i]),
                stamp_ns=int(st[i]),
                host_receive_ns=int(st[i]),
            )
            if seq.colour is not None:
                w.write_image(
                    topics.COLOR,
                    seq.colour[i],
                    encoding="rgb8",
                    stamp_ns=int(st[i]),
                    log_time_ns=int(st[i]),
                    sequence=i,
                )
                w.write_frame_stamp(
                    stream="color",
                    frame_index=i,
                    device_timestamp_us=int(dev[i]),
                    stamp_ns=int(st[i]),
                    host_receive_ns=int(st[i]),
                )
            if on_frame is not None:
                on_frame(i)
        w.add_metadata(
            "recording",
            {
                "frames_depth": str(T),
                "frames_color": str(T if seq.colour is not None else 0),
                "dropped": "0",
                "stop_reason": "imported",
                "stop_text": f"all {T} frames of {seq.provenance.get('dataset', '')} {seq.provenance.get('source_files', '')}".strip(),
            },
        )
    summary: dict[str, Any] = {
        "name": seq.name,
        "frames": T,
        "width": seq.width,
        "height": seq.height,
        "session": dict(seq.session),
        "segmented": seq.segmented,
    }
    if seq.reference is not None:
        summary["reference"] = _write_reference(seq, out_dir / GT_FILE, st, compression)
    return summary


def _write_reference(seq: ImportedSession, path: Path, st: np.ndarray, compression: str) -> dict[str, Any]:
    from capture import msgs, topics
    from capture.sessionwriter import SessionWriter

    ref = seq.reference
    assert ref is not None
    if ref.n_frames != seq.n_frames:
        raise ImportInputError(
            f"{seq.name}: the reference skeleton has {ref.n_frames} frames, the depth"
            f" {seq.n_frames}; they must match frame for frame"
        )
    JS = msgs.typestore().types["kinlab_msgs/msg/JointSet"]
    meta = {
        "source": ref.source,
        "dataset": seq.provenance.get("dataset", ""),
        "frame_id": topics.COLOR_FRAME,
        "frame": "camera optical frame of the depth image (x right, y down, z forward), metres",
        "topic": topics.GT_JOINTS,
        "joints": " ".join(JOINTS14),
        "mapping": json.dumps({j: list(s) for j, s in ref.mapping}),
        "raw_topic": topics.GT_REFERENCE_RAW,
        "raw_names": " ".join(ref.raw_names),
        "flags": "0 measured, 2 missing (non-finite, zero / behind the camera, or frozen)",
        **{f"count_{k}": str(v) for k, v in ref.counts.items()},
        **seq.reference_meta,
    }
    with SessionWriter(path, compression=compression) as w:
        w.add_metadata("groundtruth", meta)
        for i in range(seq.n_frames):
            s = int(st[i])
            for topic, P, F, names in (
                (topics.GT_JOINTS, ref.joints[i], ref.flags[i], list(JOINTS14)),
                (topics.GT_REFERENCE_RAW, ref.raw[i], ref.raw_flags[i], list(ref.raw_names)),
            ):
                P = np.asarray(P, float)
                m = JS(
                    stamp_ns=s,
                    kinect_frame=i,
                    mocap_frame=float("nan"),
                    frame_id=topics.COLOR_FRAME,
                    names=names,
                    x=np.ascontiguousarray(P[:, 0]),
                    y=np.ascontiguousarray(P[:, 1]),
                    z=np.ascontiguousarray(P[:, 2]),
                    flags=np.ascontiguousarray(F, dtype=np.uint8),
                )
                w.write(topic, "kinlab_msgs/msg/JointSet", m, log_time_ns=s, sequence=i)
    return dict(ref.counts)


# --------------------------------------------------------------------------- atomic output


def is_import_output(path: Path) -> bool:
    """True for a session folder or dataset folder an earlier ``kinlab import`` wrote."""
    from capture.sessionfiles import CAPTURE as CAPTURE_FILE
    from capture.sessionreader import SessionReader

    path = Path(path)
    if (path / DATASET_INDEX).is_file():
        try:
            return "kinlab_import" in json.loads((path / DATASET_INDEX).read_text())
        except (OSError, ValueError):
            return False
    if (path / CAPTURE_FILE).is_file():
        try:
            with SessionReader(path) as r:
                return "importer" in r.metadata.get("provenance", {})
        except Exception:
            return False
    return False


@contextmanager
def atomic_output(out: Path, force: bool = False) -> Iterator[Path]:
    """Yield a hidden temporary folder beside ``out``; rename it to ``out`` when the block completes.

    The temporary is ``.NAME.PID.tmp`` (:func:`capture.atomic.temp_name`, so
    :func:`capture.atomic.is_temp` knows it and no stage reads it). ``out`` must not exist,
    unless ``force`` and it is an earlier import's output (nothing else is ever deleted); it is
    replaced only on success. On any error or interrupt the temporary folder is removed; one
    left by a killed import is removed by the next import to the same output.
    """
    import errno

    from capture.atomic import _alive, temp_name, write_error
    from capture.errors import DiskFullError

    out = Path(out)
    if out.exists() or out.is_symlink():
        if not force:
            raise ImportInputError(
                f"output {out} already exists; choose a new output, or pass --force to replace an earlier import"
            )
        if not out.is_dir() or not is_import_output(out):
            raise ImportInputError(
                f"output {out} exists and is not the output of an earlier `kinlab import`;"
                " --force replaces only those: remove it yourself or choose a new output"
            )
    parent = out.parent
    tmp = temp_name(out)
    try:
        parent.mkdir(parents=True, exist_ok=True)
        for stale in parent.glob(f".{out.name}.*.tmp"):
            pid = stale.name[len(out.name) + 2 : -4]
            if stale.is_dir() and pid.isdigit() and (int(pid) == os.getpid() or not _alive(int(pid))):
                shutil.rmtree(stale, ignore_errors=True)
        tmp.mkdir()
    except OSError as exc:
        raise write_error(out, exc) from None
    try:
        yield tmp
        if out.exists():
            old = parent / f".{out.name}.{os.getpid()}.old.tmp"
            os.rename(out, old)
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except DiskFullError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise write_error(out, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))) from None
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise write_error(out, exc) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
