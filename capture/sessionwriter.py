"""Writing one MCAP file of a session (ROS 2 profile, CDR messages).

Conventions (docs/session-format.md):

* profile ``ros2``, message encoding ``cdr``, schema encoding ``ros2msg``;
  standard ROS 2 types where one exists, the project's own types otherwise
  (:mod:`capture.msgs`);
* MCAP ``log_time`` = host clock when the data arrived; ``publish_time`` = the
  capture time mapped to host time (the header stamp); ``sequence`` = device
  frame index;
* session facts are MCAP Metadata records (``session``, ``device``, …);
* chunked (zstd / lz4 / none, :mod:`capture.compression`); at every chunk boundary
  the file is flushed and ``fsync``-ed, so a writer that is killed loses at most the
  open chunk (:class:`capture.sessionreader.SessionReader` still reads every complete
  chunk of such a file, and :func:`capture.repair.repair` rewrites it into a complete
  indexed file);
* ``split_images=True`` (the recorder's capture.mcap): each image topic gets chunks of its
  own and the small topics (sync events, frame stamps, camera info, events) share
  theirs, so a reader that wants the sync events and the depth frames decompresses
  neither the colour frames nor anything else (:meth:`SessionWriter._close_lanes`).

The writer is not thread-safe: one writer thread owns it.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from capture import msgs, topics
from capture.compression import compression_type, parse_compression, set_zstd_level
from capture.errors import CaptureError, DiskFullError, SessionExistsError
from capture.images import image_fields
from capture.records import DropRecord, FrameStamp, SessionEvent, SyncEvent

PROFILE = "ros2"
IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"})  #: topics with a lane each
_MESSAGE_RECORD = 9 + 22  #: an MCAP message record's bytes besides its data (opcode, length; its header)
_NEVER = 2**62  #: the library's chunk size when this class sets the boundaries


class SessionWriter:
    """Write one MCAP file of a session.

    Parameters
    ----------
    path : output file; must not exist (kinlab never overwrites a recording).
    compression : ``"zstd"`` (default, level 1), ``"zstd:N"`` (level N), ``"lz4"`` or ``"none"``.
    chunk_size : bytes of uncompressed messages per chunk.
    fsync : flush and ``fsync`` at every chunk boundary (crash safety).
    split_images : one *lane* per image topic (``sensor_msgs/msg/Image``) and one for every other topic, each
        written as chunks of its own. The boundary is shared: once the lanes together hold more than
        ``chunk_size`` bytes of messages, every lane is written (image lanes first, in the order their topics
        appeared, one chunk per image; then the small topics, one chunk) and the file ``fsync``-ed once — the
        same bytes between two boundaries as without lanes, so a killed writer loses no more than before (the
        open lanes; killed during a boundary's writes, the chunks not yet written lose that boundary's messages).
        Each topic's messages keep their order in the file; only the interleaving across topics changes, which
        an indexed reader undoes (log-time order). Readers need nothing new: a chunk of one topic is an ordinary
        chunk. Off by default (the stages' own outputs keep their layout, byte for byte).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        compression: str = "zstd",
        chunk_size: int = 4 * 2**20,
        fsync: bool = True,
        split_images: bool = False,
    ) -> None:
        from mcap.writer import Writer

        from capture.version import version

        self.path = Path(path)
        comp = compression_type(compression)
        self._zstd_level = parse_compression(compression)[1]
        if chunk_size <= 0:
            raise CaptureError(f"chunk_size must be positive, got {chunk_size}")
        try:
            self._fh = open(self.path, "xb")
        except FileExistsError:
            raise SessionExistsError(
                f"{self.path} already exists; kinlab never overwrites a recording — choose a new output"
            ) from None
        except FileNotFoundError:
            raise CaptureError(f"cannot create {self.path}: its folder does not exist") from None
        self._fsync = fsync
        self._split = bool(split_images)
        self._chunk_size = int(chunk_size)
        #: lane ('' for the small topics, else the image topic) -> pending (channel, log, data, publish, sequence)
        self._lanes: dict[str, list[tuple[int, int, bytes, int, int]]] = {}
        self._pending = 0  #: message record bytes in the lanes
        # with lanes the boundaries are this class's: the library never closes a chunk on its own
        self._writer = Writer(self._fh, chunk_size=_NEVER if self._split else chunk_size, compression=comp)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._closed = False
        self.compression = compression
        self.messages_written = 0
        self._guard(lambda: self._writer.start(profile=PROFILE, library=f"kinlab {version()}"))

    # -- plumbing
    def _guard(self, fn):
        if self._zstd_level is not None:
            set_zstd_level(self._zstd_level)
        try:
            return fn()
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
                raise DiskFullError(
                    f"disk full while writing {self.path} ({os.strerror(exc.errno)}); the recording stopped. "
                    f"Everything up to the last complete chunk is readable: run "
                    f"`kinlab repair {self.path} -o NEW.mcap` on a disk with free space"
                ) from None
            raise CaptureError(f"cannot write {self.path}: {exc}") from None

    def _sync(self) -> None:
        self._fh.flush()
        if self._fsync:
            os.fsync(self._fh.fileno())

    def _channel(self, topic: str, typename: str) -> int:
        ch = self._channels.get(topic)
        if ch is not None:
            if ch[1] != typename:
                raise CaptureError(f"topic {topic} already carries {ch[1]}, cannot write {typename} to it")
            return ch[0]
        sid = self._schemas.get(typename)
        if sid is None:
            sid = self._writer.register_schema(
                name=typename, encoding="ros2msg", data=msgs.schema_text(typename).encode()
            )
            self._schemas[typename] = sid
        cid = self._writer.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        self._channels[topic] = (cid, typename)
        return cid

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the file so far (the open chunk not included)."""
        return self._fh.tell() if not self._fh.closed else self.path.stat().st_size

    # -- generic
    def write(
        self,
        topic: str,
        typename: str,
        msg: Any,
        *,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Write one message; ``msg`` is a rosbags message object or a dict of its fields."""
        self.write_cdr(
            topic,
            typename,
            msgs.serialize(typename, msg),
            log_time_ns=log_time_ns,
            publish_time_ns=publish_time_ns,
            sequence=sequence,
        )

    def write_cdr(
        self,
        topic: str,
        typename: str,
        data: bytes | memoryview,
        *,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Write one message already serialised as CDR bytes of ``typename`` (as :func:`capture.msgs.serialize` gives)."""
        if self._closed:
            raise CaptureError(f"{self.path} is closed")

        if self._split:
            self._guard(lambda: self._add_to_lane(topic, typename, data, log_time_ns, publish_time_ns, sequence))
            self.messages_written += 1
            return

        def add():
            cid = self._channel(topic, typename)
            before = self._fh.tell()
            self._writer.add_message(
                channel_id=cid,
                log_time=int(log_time_ns),
                data=bytes(data),
                publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
                sequence=int(sequence) & 0xFFFFFFFF,
            )
            if self._fh.tell() != before:  # a chunk was closed: make it durable
                self._sync()

        self._guard(add)
        self.messages_written += 1

    def _add_to_lane(
        self,
        topic: str,
        typename: str,
        data: bytes | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None,
        sequence: int,
    ) -> None:
        # the channel (and its schema) is registered now, so its record sits in the library's open chunk, which
        # is written at the next boundary before any lane's messages: a streaming reader meets it first
        cid = self._channel(topic, typename)
        lane = topic if typename in IMAGE_TYPES else ""
        q = self._lanes.get(lane)
        if q is None:
            q = self._lanes[lane] = []
        b = bytes(data)
        lt = int(log_time_ns)
        q.append((cid, lt, b, lt if publish_time_ns is None else int(publish_time_ns), int(sequence) & 0xFFFFFFFF))
        self._pending += _MESSAGE_RECORD + len(b)
        if self._pending > self._chunk_size:
            self._close_lanes()
            self._sync()

    def _close_lanes(self) -> None:
        """Write the lanes: each image as a chunk of its own (a reader that picks a few frames decompresses only
        theirs; the file hardly grows: a 90 s trial, 1.6947 GB with one chunk per boundary and lane, 1.6974 GB
        with one per image, 1.6874 GB in one shared chunk stream), the image lanes in the order they appeared, then the small topics as one chunk (so
        at equal log times an image still comes before its frame stamp, as in one shared chunk)."""
        order = [k for k in self._lanes if k != ""] + ([""] if "" in self._lanes else [])
        add, flush = self._writer.add_message, self._writer.flush
        for k in order:
            q = self._lanes[k]
            if not q:
                continue
            for cid, lt, b, pt, seq in q:
                add(channel_id=cid, log_time=lt, data=b, publish_time=pt, sequence=seq)
                if k:
                    flush()  # one chunk (and its message index) per image
            q.clear()
            if not k:
                flush()  # one chunk for the boundary's small topics
        self._pending = 0

    # -- typed helpers
    def write_image(
        self,
        topic: str,
        image: np.ndarray,
        *,
        encoding: str,
        stamp_ns: int,
        log_time_ns: int,
        sequence: int,
        frame_id: str = topics.COLOR_FRAME,
    ) -> None:
        """``sensor_msgs/msg/Image``: header stamp = capture time in host clock."""
        fields = image_fields(image, encoding)
        fields["header"] = {"stamp": msgs.time_msg(stamp_ns), "frame_id": frame_id}
        self.write(
            topic,
            "sensor_msgs/msg/Image",
            fields,
            log_time_ns=log_time_ns,
            publish_time_ns=stamp_ns,
            sequence=sequence,
        )

    def write_frame_stamp(
        self, *, stream: str, frame_index: int, device_timestamp_us: int, stamp_ns: int, host_receive_ns: int
    ) -> None:
        rec = FrameStamp(stream, int(frame_index), int(device_timestamp_us), int(stamp_ns), int(host_receive_ns))
        self.write(
            topics.FRAME_STAMPS,
            FrameStamp.TYPENAME,
            rec.to_msg(),
            log_time_ns=host_receive_ns,
            publish_time_ns=stamp_ns,
            sequence=frame_index,
        )

    def write_camera_info(
        self,
        topic: str,
        *,
        K: np.ndarray,
        D: Iterable[float],
        width: int,
        height: int,
        stamp_ns: int,
        log_time_ns: int,
        distortion_model: str = "plumb_bob",
        frame_id: str = topics.COLOR_FRAME,
        R: np.ndarray | None = None,
        P: np.ndarray | None = None,
    ) -> None:
        """``sensor_msgs/msg/CameraInfo`` (K 3×3, D plumb_bob k1 k2 p1 p2 k3)."""
        K = np.asarray(K, dtype=float).reshape(3, 3)
        R = np.eye(3) if R is None else np.asarray(R, dtype=float).reshape(3, 3)
        if P is None:
            P = np.zeros((3, 4))
            P[:, :3] = K
        self.write(
            topic,
            "sensor_msgs/msg/CameraInfo",
            {
                "header": {"stamp": msgs.time_msg(stamp_ns), "frame_id": frame_id},
                "height": int(height),
                "width": int(width),
                "distortion_model": distortion_model,
                "d": np.asarray(list(D), dtype=float),
                "k": K.reshape(-1),
                "r": R.reshape(-1),
                "p": np.asarray(P, dtype=float).reshape(-1),
            },
            log_time_ns=log_time_ns,
            publish_time_ns=stamp_ns,
        )

    def write_transform(
        self,
        *,
        parent: str,
        child: str,
        R: np.ndarray,
        t_m: np.ndarray,
        stamp_ns: int,
        log_time_ns: int,
        topic: str = topics.TF_STATIC,
    ) -> None:
        """``tf2_msgs/msg/TFMessage`` with one transform ``T_parent_child`` (t in metres)."""
        from scipy.spatial.transform import Rotation

        x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()
        t = np.asarray(t_m, dtype=float)
        self.write(
            topic,
            "tf2_msgs/msg/TFMessage",
            {
                "transforms": [
                    {
                        "header": {"stamp": msgs.time_msg(stamp_ns), "frame_id": parent},
                        "child_frame_id": child,
                        "transform": {
                            "translation": {"x": t[0], "y": t[1], "z": t[2]},
                            "rotation": {"x": x, "y": y, "z": z, "w": w},
                        },
                    }
                ]
            },
            log_time_ns=log_time_ns,
        )

    def write_sync_event(self, ev: SyncEvent) -> None:
        self.write(
            topics.SYNC, SyncEvent.TYPENAME, ev.to_msg(), log_time_ns=ev.host_time_ns, sequence=max(ev.mocap_frame, 0)
        )

    def write_drop(self, rec: DropRecord) -> None:
        self.write(
            topics.DROPS,
            DropRecord.TYPENAME,
            rec.to_msg(),
            log_time_ns=rec.host_time_ns,
            sequence=max(rec.first_index, 0),
        )

    def write_event(self, ev: SessionEvent) -> None:
        self.write(topics.EVENTS, SessionEvent.TYPENAME, ev.to_msg(), log_time_ns=ev.host_time_ns)

    def add_metadata(self, name: str, data: dict[str, Any]) -> None:
        """A Metadata record (written at once, outside chunks); values are turned into strings."""
        clean = {str(k): "" if v is None else str(v) for k, v in data.items()}

        def op() -> None:
            self._writer.add_metadata(name, clean)
            self._sync()

        self._guard(op)

    def add_attachment(self, name: str, data: bytes, media_type: str, log_time_ns: int) -> None:
        """An Attachment record (e.g. the MOCAP file or a calibration report)."""
        t = int(log_time_ns)

        def op() -> None:
            self._writer.add_attachment(create_time=t, log_time=t, name=name, media_type=media_type, data=data)
            self._sync()

        self._guard(op)

    def flush(self) -> None:
        """Close the open chunk and make everything so far durable."""

        def op() -> None:
            self._close_lanes()
            self._writer.flush()
            self._sync()

        self._guard(op)

    def close(self) -> None:
        """Finish the file (summary, index) and close it. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:

            def op() -> None:
                self._close_lanes()
                self._writer.finish()
                self._sync()

            self._guard(op)
        finally:
            try:
                self._fh.close()
            except OSError:
                pass

    def abandon(self) -> None:
        """Close the file handle without writing the summary (used after a disk-full error)."""
        self._closed = True
        try:
            self._fh.close()
        except OSError:
            pass

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is not None and isinstance(exc[1], DiskFullError):
            self.abandon()
        else:
            self.close()
