"""The kinlab session format: MCAP files with ROS 2 (CDR) messages.

A session is a directory (ARCHITECTURE.md, "A session on disk"); each stage
writes its own MCAP file there (``capture.mcap`` by the recorder, then
``calibration.mcap``, ``groundtruth.mcap``, ``tracking.mcap``) and never
rewrites another's. This module writes and reads any of them.

Conventions (docs/session-format.md):

* profile ``ros2``, message encoding ``cdr``, schema encoding ``ros2msg``;
  standard ROS 2 types where one exists, the project's own types otherwise
  (:mod:`capture.msgs`);
* MCAP ``log_time`` = host clock when the data arrived; ``publish_time`` = the
  capture time mapped to host time (the header stamp); ``sequence`` = device
  frame index;
* session facts are MCAP Metadata records (``session``, ``device``, …);
* chunked (zstd / lz4 / none); at every chunk boundary the file is flushed and
  ``fsync``-ed, so a writer that is killed loses at most the open chunk, and
  :class:`SessionReader` still reads every complete chunk of such a file
  (streaming, without the index), and :func:`repair` rewrites it into a
  complete indexed file.

The writer is not thread-safe: one writer thread owns it.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from capture import msgs, sessionfiles, topics
from capture.errors import CaptureError
from capture.records import (
    DropRecord,
    Frame,
    FrameStamp,
    Message,
    SessionEvent,
    SyncEvent,
    TopicInfo,
)

CAPTURE_FILE = sessionfiles.CAPTURE
PROFILE = "ros2"


class SessionExistsError(CaptureError):
    """The output file already exists; kinlab never overwrites a recording."""


class SessionNotFoundError(CaptureError):
    """No such session directory or MCAP file."""


class SessionCorruptError(CaptureError):
    """The file is not an MCAP file, or nothing in it can be read."""


class SessionDamagedError(SessionCorruptError):
    """Part of the file cannot be read (a damaged chunk or message); ``kinlab repair`` keeps the rest."""

    def __init__(self, message: str, damages: list | None = None) -> None:
        super().__init__(message)
        self.damages = list(damages or [])


class DiskFullError(CaptureError):
    """The disk filled up while writing; the file is readable up to its last complete chunk."""


# --------------------------------------------------------------------------- images

# encoding -> (numpy dtype, channels)
ENCODINGS: dict[str, tuple[str, int]] = {
    "16UC1": ("<u2", 1),
    "mono16": ("<u2", 1),
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "8UC3": ("u1", 3),
    "32FC1": ("<f4", 1),
}


def image_fields(image: np.ndarray, encoding: str) -> dict:
    """``sensor_msgs/msg/Image`` fields (without header) for an image array.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array matching ``encoding``
    encoding : one of :data:`ENCODINGS` (e.g. ``16UC1`` depth in mm, ``rgb8``)
    """
    if encoding not in ENCODINGS:
        raise CaptureError(f"unsupported image encoding {encoding!r}; use one of {sorted(ENCODINGS)}")
    dtype, ch = ENCODINGS[encoding]
    img = np.asarray(image)
    want_ndim = 2 if ch == 1 else 3
    if img.ndim != want_ndim or (ch > 1 and img.shape[2] != ch):
        raise CaptureError(f"image of shape {img.shape} does not fit encoding {encoding}")
    if img.dtype != np.dtype(dtype):
        if img.dtype.kind != np.dtype(dtype).kind or img.dtype.itemsize != np.dtype(dtype).itemsize:
            raise CaptureError(f"image dtype {img.dtype} does not fit encoding {encoding} ({dtype})")
        img = img.astype(dtype)
    img = np.ascontiguousarray(img)
    h, w = img.shape[:2]
    return {
        "height": h,
        "width": w,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": w * ch * np.dtype(dtype).itemsize,
        "data": img.reshape(-1).view(np.uint8),
    }


def image_array(msg: Any) -> np.ndarray:
    """Image array of a decoded ``sensor_msgs/msg/Image`` (a copy, writable)."""
    enc = msg.encoding
    if enc not in ENCODINGS:
        raise CaptureError(f"unsupported image encoding {enc!r} in message")
    dtype, ch = ENCODINGS[enc]
    dt = np.dtype(dtype)
    if msg.is_bigendian:
        dt = dt.newbyteorder(">")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * ch * dt.itemsize
    buf = np.asarray(msg.data, dtype=np.uint8)
    if buf.size < h * step:
        raise CaptureError(f"image message holds {buf.size} bytes, expected {h * step} ({w}x{h} {enc})")
    rows = buf[: h * step].reshape(h, step)[:, :row]
    arr = np.ascontiguousarray(rows).view(dt).reshape((h, w) if ch == 1 else (h, w, ch))
    return arr.astype(dt.newbyteorder("="), copy=True)


# --------------------------------------------------------------------------- writer


DEFAULT_ZSTD_LEVEL = 1


def parse_compression(spec: str) -> tuple[str, int | None]:
    """``"zstd"`` / ``"zstd:N"`` / ``"lz4"`` / ``"none"`` -> (codec, zstd level or None).

    zstd defaults to level 1: on a 640×480 depth + colour stream it compresses
    about 2.5× faster than level 3 for 0.46 instead of 0.43 of the raw size
    (bench/record.py), which is what lets one writer thread keep up with 30 Hz
    on a loaded 2-core machine with room to spare.
    """
    codec, _, level = str(spec).partition(":")
    if codec not in ("zstd", "lz4", "none") or (level and codec != "zstd"):
        raise CaptureError(
            f"unknown compression {spec!r}; use zstd, zstd:LEVEL (1-19, or negative for faster), lz4 or none"
        )
    if codec != "zstd":
        return codec, None
    try:
        lv = int(level) if level else DEFAULT_ZSTD_LEVEL
    except ValueError:
        raise CaptureError(f"compression {spec!r}: the zstd level must be an integer") from None
    if not -7 <= lv <= 19 or lv == 0:
        raise CaptureError(f"compression {spec!r}: zstd level must be within -7..-1 or 1..19")
    return codec, lv


class _LevelledZstd:
    """Stands in for the ``zstandard`` module inside ``mcap.writer``.

    mcap 1.6 compresses each chunk with ``zstandard.compress(data)`` — level 3,
    with no setting. This proxy adds one: the level of the writer working in
    the current thread (each SessionWriter sets it before it writes), with one
    cached compressor per thread and level. Everything else is the real module.
    This rests on an mcap internal, so pyproject.toml pins ``mcap>=1.6,<1.7`` and
    tests/capture/test_mcap_zstd_seam.py fails loudly if an mcap release changes it.
    """

    def __init__(self, module) -> None:
        import threading

        self._module = module
        self._tl = threading.local()

    def set_level(self, level: int) -> None:
        self._tl.level = level

    def compress(self, data: bytes) -> bytes:
        level = getattr(self._tl, "level", 3)
        cache = self._tl.__dict__.setdefault("compressors", {})
        c = cache.get(level)
        if c is None:
            c = cache[level] = self._module.ZstdCompressor(level=level)
        return c.compress(data)

    def __getattr__(self, name: str):
        return getattr(self._module, name)


def _zstd_proxy() -> _LevelledZstd:
    import mcap.writer as mw

    if not isinstance(mw.zstandard, _LevelledZstd):
        mw.zstandard = _LevelledZstd(mw.zstandard)
    return mw.zstandard


def _compression(spec: str):
    from mcap.writer import CompressionType

    codec, level = parse_compression(spec)
    if level is not None:
        _zstd_proxy().set_level(level)
    return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[codec]


class SessionWriter:
    """Write one MCAP file of a session.

    Parameters
    ----------
    path : output file; must not exist (kinlab never overwrites a recording).
    compression : ``"zstd"`` (default, level 1), ``"zstd:N"`` (level N), ``"lz4"`` or ``"none"``.
    chunk_size : bytes of uncompressed messages per chunk.
    fsync : flush and ``fsync`` at every chunk boundary (crash safety).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        compression: str = "zstd",
        chunk_size: int = 4 * 2**20,
        fsync: bool = True,
    ) -> None:
        from mcap.writer import Writer

        from capture.version import version

        self.path = Path(path)
        comp = _compression(compression)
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
        self._writer = Writer(self._fh, chunk_size=chunk_size, compression=comp)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._closed = False
        self.compression = compression
        self.messages_written = 0
        self._guard(lambda: self._writer.start(profile=PROFILE, library=f"kinlab {version()}"))

    # -- plumbing
    def _guard(self, fn):
        if self._zstd_level is not None:
            _zstd_proxy().set_level(self._zstd_level)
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
        if self._closed:
            raise CaptureError(f"{self.path} is closed")
        data = msgs.serialize(typename, msg)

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
        self._guard(lambda: (self._writer.add_metadata(name, clean), self._sync()))

    def add_attachment(self, name: str, data: bytes, media_type: str, log_time_ns: int) -> None:
        """An Attachment record (e.g. the MOCAP file or a calibration report)."""
        t = int(log_time_ns)
        self._guard(
            lambda: (
                self._writer.add_attachment(create_time=t, log_time=t, name=name, media_type=media_type, data=data),
                self._sync(),
            )
        )

    def flush(self) -> None:
        """Close the open chunk and make everything so far durable."""
        self._guard(lambda: (self._writer.flush(), self._sync()))

    def close(self) -> None:
        """Finish the file (summary, index) and close it. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._guard(lambda: (self._writer.finish(), self._sync()))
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


# --------------------------------------------------------------------------- reader


def resolve(path: str | os.PathLike, name: str = CAPTURE_FILE) -> Path:
    """The MCAP file of a session: ``path`` itself if it is a file, else ``path/name``."""
    p = Path(path)
    if p.is_dir():
        p = p / name
    if not p.is_file():
        raise SessionNotFoundError(f"no session file at {p}: give a session folder holding {name}, or an .mcap file")
    return p


@dataclass
class _StreamState:
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)


class SessionReader:
    """Read a session MCAP file lazily (never the whole file into memory).

    A complete file is read through its index (time-range seeks, counts from
    the summary). A file without a summary — its writer was killed or the disk
    filled — or with a damaged one is read by streaming over its complete
    chunks (:class:`capture.mcapscan.Scan`); then ``recovered`` is True and
    ``truncated_at`` the byte offset where the readable data ends.

    Damage inside the file (a chunk that does not decompress or fails its
    CRC, a message that does not decode) raises :class:`SessionDamagedError`
    naming the file, the byte offset, what it held and what to do
    (``kinlab repair``). With ``tolerant=True`` damaged chunks are skipped
    instead and listed in :attr:`damages` (``kinlab info``, ``repair``).
    """

    def __init__(self, path: str | os.PathLike, name: str = CAPTURE_FILE, *, tolerant: bool = False) -> None:
        from mcap.reader import make_reader

        from capture.mcapscan import summary_crc_ok

        self.path = resolve(path, name)
        self.tolerant = tolerant
        self._fh = open(self.path, "rb")
        head = self._fh.read(8)
        if head[:5] != b"\x89MCAP":
            self._fh.close()
            raise SessionCorruptError(f"{self.path} is not an MCAP file (bad magic); is it a kinlab session?")
        self._fh.seek(0)
        self.recovered = False
        self.summary_damaged = False
        self.damages: list = []
        self._truncated_at: int | None = None
        self._scanned = False
        self._summary = None
        self._reader = None
        if summary_crc_ok(self.path) is False:
            self.summary_damaged = True
        else:
            try:
                self._reader = make_reader(self._fh, validate_crcs=True)
                self._summary = self._reader.get_summary()
                if self._summary is not None:
                    self._check_summary(self._summary)
            except Exception:
                self.summary_damaged = self._tail_is_footer()
                self._summary = None
        if self._summary is None:
            self.recovered = True
            self._reader = None
        self._topics: dict[str, TopicInfo] | None = None
        self._metadata: dict[str, dict[str, str]] | None = None
        self._pass: tuple | None = None

    def _tail_is_footer(self) -> bool:
        size = self.path.stat().st_size
        if size < 16:
            return False
        with open(self.path, "rb") as fh:
            fh.seek(size - 8)
            return fh.read(8) == b"\x89MCAP0\r\n"

    def _check_summary(self, s) -> None:
        """Reject a summary whose cross-references do not hold (a damaged file that passed the CRC)."""
        size = self.path.stat().st_size
        for ch in s.channels.values():
            if ch.schema_id != 0 and ch.schema_id not in s.schemas:
                raise ValueError("channel without schema")
        for ci in s.chunk_indexes:
            if ci.chunk_start_offset + ci.chunk_length > size:
                raise ValueError("chunk index past the end")
            for cid in ci.message_index_offsets:
                if cid not in s.channels:
                    raise ValueError("chunk index names an unknown channel")

    # -- damage
    def _topic_of(self) -> dict[int, str]:
        if self._summary is not None:
            return {cid: ch.topic for cid, ch in self._summary.channels.items()}
        return dict(getattr(self, "_stream_topic_of", {}))

    def _damaged(self, where: str, exc: BaseException | None = None) -> SessionDamagedError:
        """A SessionDamagedError for damage met while reading; describes every damaged range of the file."""
        from capture.mcapscan import Scan

        scan = Scan(self.path)
        topic_of: dict[int, str] = {}
        try:
            from mcap.records import Channel

            for _off, rec in scan.records():
                if isinstance(rec, Channel):
                    topic_of[rec.id] = rec.topic
        except Exception:
            pass
        topic_of.update(self._topic_of())
        mid = scan.mid_damages
        parts = [d.describe(topic_of) for d in mid[:3]]
        more = f" (and {len(mid) - 3} more)" if len(mid) > 3 else ""
        why = "; ".join(parts) + more if parts else (f"{type(exc).__name__}: {exc}" if exc else "unreadable data")
        return SessionDamagedError(
            f"{self.path} is damaged ({where}): {why}. The file is never rewritten: run "
            f"`kinlab repair {self.path} -o NEW.mcap` to copy every readable chunk into a new file, "
            f"then use the copy (what was lost is recorded in it)",
            damages=mid,
        )

    # -- raw iteration
    def _stream_records(self, emit_chunks: bool = False) -> Iterator[Any]:
        """Top-level records in file order, each readable chunk's records in its place (tolerant scan)."""
        from mcap.records import Channel

        from capture.mcapscan import Scan

        scan = Scan(self.path)
        topic_of: dict[int, str] = {}
        self._stream_topic_of = topic_of
        seen = 0
        try:
            for _off, rec in scan.records():
                if len(scan.mid_damages) > seen:
                    seen = len(scan.mid_damages)
                    if not self.tolerant:
                        raise self._damaged("while streaming")
                if isinstance(rec, Channel):
                    topic_of[rec.id] = rec.topic
                yield rec
        except SessionDamagedError:
            raise
        except Exception as exc:
            raise self._damaged("while streaming", exc) from None
        self.damages = list(scan.damages)
        self._truncated_at, self._scanned = scan.readable_end, True
        if scan.mid_damages and not self.tolerant:
            raise self._damaged("while streaming")

    @property
    def truncated_at(self) -> int | None:
        """Byte offset where the readable data of a damaged file ends (None for a complete file)."""
        if not self.recovered:
            return None
        if not self._scanned:
            for _ in self._stream_records():
                pass
        return self._truncated_at

    def _iter_raw(self, topics_: Iterable[str] | None, start_ns: int | None, end_ns: int | None):
        """Yield (typename, channel topic, mcap Message) in file order (streaming) or log-time order (indexed)."""
        want = None if topics_ is None else set(topics_)
        if not self.recovered and not self.tolerant:
            try:
                for schema, channel, message in self._reader.iter_messages(
                    topics=None if want is None else list(want),
                    starting_at=start_ns,
                    ending_before=end_ns,
                    log_time_order=True,
                ):
                    yield ("" if schema is None else schema.name), channel.topic, message
            except SessionDamagedError:
                raise
            except Exception as exc:
                raise self._damaged("reading its chunks", exc) from None
            return
        from mcap.records import Channel, Schema
        from mcap.records import Message as McapMessage

        st = _StreamState()
        if self._summary is not None:  # tolerant read of an indexed file: its summary knows every channel
            st.schemas.update(self._summary.schemas)
            st.channels.update(self._summary.channels)
        for rec in self._stream_records():
            if isinstance(rec, Schema):
                st.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                st.channels[rec.id] = rec
            elif isinstance(rec, McapMessage):
                ch = st.channels.get(rec.channel_id)
                if ch is None:
                    continue
                if want is not None and ch.topic not in want:
                    continue
                if start_ns is not None and rec.log_time < start_ns:
                    continue
                if end_ns is not None and rec.log_time >= end_ns:
                    continue
                sc = st.schemas.get(ch.schema_id)
                yield ("" if sc is None else sc.name), ch.topic, rec

    def iter_messages(
        self, topics: Iterable[str] | None = None, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[Message]:
        """Decoded messages of ``topics`` (all if None) with ``start_ns <= log_time < end_ns``."""
        for typename, topic, m in self._iter_raw(topics, start_ns, end_ns):
            try:
                decoded = msgs.deserialize(typename, m.data)
            except Exception as exc:
                raise SessionDamagedError(
                    f"{self.path}: a message on {topic} (log time {m.log_time} ns, sequence {m.sequence}) does not "
                    f"decode as {typename or 'its type'} ({type(exc).__name__}: {str(exc)[:120]}); the file is "
                    f"damaged or was not written by kinlab. Run `kinlab repair {self.path} -o NEW.mcap` for a copy "
                    "with every readable chunk (a damaged message inside a readable chunk stays damaged: "
                    "re-export the file if you can)"
                ) from None
            yield Message(topic, typename, m.log_time, m.publish_time, m.sequence, decoded)

    def iter_frames(self, topic: str, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Frame]:
        """Images of an image topic as :class:`Frame` records, in log-time order."""
        if topic in topics.STREAM_TOPICS:  # allow stream names ("depth", "color")
            topic = topics.STREAM_TOPICS[topic]
        for m in self.iter_messages([topic], start_ns, end_ns):
            if m.typename != "sensor_msgs/msg/Image":
                raise CaptureError(f"{self.path}: topic {topic} carries {m.typename}, not images")
            yield Frame(
                topic=topic,
                sequence=m.sequence,
                stamp_ns=msgs.time_ns(m.msg.header.stamp),
                log_time_ns=m.log_time_ns,
                encoding=m.msg.encoding,
                image=image_array(m.msg),
                frame_id=m.msg.header.frame_id,
            )

    def frame_stamps(self, stream: str | None = None) -> list[FrameStamp]:
        """Timing records of every frame of ``stream`` (all streams if None), in file order."""
        out = []
        for m in self.iter_messages([topics.FRAME_STAMPS]):
            rec = FrameStamp.from_msg(m.msg)
            if stream is None or rec.stream == stream:
                out.append(rec)
        return out

    def frame(self, topic: str, sequence: int) -> Frame:
        """The image with device frame index ``sequence`` on ``topic``, found through the index."""
        stream = topics.TOPIC_STREAMS.get(topic, topic)
        topic = topics.STREAM_TOPICS.get(topic, topic)
        cands = [s for s in self.frame_stamps(stream) if s.frame_index == sequence]
        for s in cands:
            for f in self.iter_frames(topic, s.host_receive_ns, s.host_receive_ns + 1):
                if f.sequence == (sequence & 0xFFFFFFFF):
                    return f
        for f in self.iter_frames(topic):  # sessions written without frame stamps
            if f.sequence == sequence:
                return f
        raise CaptureError(f"{self.path}: no frame with index {sequence} on {topic}")

    def sync_events(self) -> list[SyncEvent]:
        return [SyncEvent.from_msg(m.msg) for m in self.iter_messages([topics.SYNC])]

    def drops(self) -> list[DropRecord]:
        return [DropRecord.from_msg(m.msg) for m in self.iter_messages([topics.DROPS])]

    def events(self) -> list[SessionEvent]:
        return [SessionEvent.from_msg(m.msg) for m in self.iter_messages([topics.EVENTS])]

    def camera_info(self, topic: str = topics.COLOR_INFO) -> Any | None:
        """The last CameraInfo message on ``topic`` (a rosbags object), or None."""
        last = None
        for m in self.iter_messages([topic]):
            last = m.msg
        return last

    # -- summary facts
    def _full_pass(self) -> None:
        """One streaming pass collecting topic counts, time range and metadata (files read without an index)."""
        if getattr(self, "_pass", None) is not None:
            return
        from mcap.records import Channel, Metadata, Schema
        from mcap.records import Message as McapMessage

        st = _StreamState()
        if self._summary is not None:
            st.schemas.update(self._summary.schemas)
            st.channels.update(self._summary.channels)
        counts: dict[str, list] = {}
        meta: dict[str, dict[str, str]] = {}
        lo = hi = None
        for rec in self._stream_records():
            if isinstance(rec, Schema):
                st.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                st.channels.setdefault(rec.id, rec)
            elif isinstance(rec, McapMessage):
                ch = st.channels.get(rec.channel_id)
                if ch is None:
                    continue
                sc = st.schemas.get(ch.schema_id)
                counts.setdefault(ch.topic, ["" if sc is None else sc.name, 0])[1] += 1
                lo = rec.log_time if lo is None else min(lo, rec.log_time)
                hi = rec.log_time if hi is None else max(hi, rec.log_time)
            elif isinstance(rec, Metadata):
                meta.setdefault(rec.name, {}).update(rec.metadata)
        self._pass = ({t: TopicInfo(t, v[0], v[1]) for t, v in counts.items()}, None if lo is None else (lo, hi), meta)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic → (type, message count); read from the file itself when it has no (trusted) index."""
        if self._topics is None:
            if not self.recovered and not self.tolerant:
                s = self._summary
                counts = s.statistics.channel_message_counts if s.statistics else {}
                self._topics = {
                    ch.topic: TopicInfo(
                        ch.topic,
                        s.schemas[ch.schema_id].name if ch.schema_id in s.schemas else "",
                        int(counts.get(cid, 0)),
                    )
                    for cid, ch in s.channels.items()
                }
            else:
                self._full_pass()
                self._topics = self._pass[0]
        return self._topics

    @property
    def time_range(self) -> tuple[int, int] | None:
        """(first, last) message log time in ns, or None for an empty file."""
        if (
            not self.recovered
            and not self.tolerant
            and self._summary.statistics
            and self._summary.statistics.message_count
        ):
            st = self._summary.statistics
            return st.message_start_time, st.message_end_time
        self._full_pass()
        return self._pass[1]

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (a later record of the same name updates the earlier)."""
        if self._metadata is None:
            out: dict[str, dict[str, str]] = {}
            if not self.recovered:
                try:
                    for rec in self._reader.iter_metadata():
                        out.setdefault(rec.name, {}).update(rec.metadata)
                except Exception as exc:
                    raise SessionDamagedError(
                        f"{self.path} is damaged: a metadata record cannot be read ({type(exc).__name__}: "
                        f"{str(exc)[:120]}); run `kinlab repair {self.path} -o NEW.mcap` for a copy with every "
                        "readable record"
                    ) from None
            else:
                self._full_pass()
                out = self._pass[2]
            self._metadata = out
        return self._metadata

    def attachments(self) -> list[tuple[str, str, bytes]]:
        """(name, media type, data) of every attachment."""
        if not self.recovered:
            try:
                return [(a.name, a.media_type, a.data) for a in self._reader.iter_attachments()]
            except Exception as exc:
                raise SessionDamagedError(
                    f"{self.path} is damaged: an attachment cannot be read ({type(exc).__name__}); run "
                    f"`kinlab repair {self.path} -o NEW.mcap` for a copy with every readable record"
                ) from None
        from mcap.records import Attachment

        return [(a.name, a.media_type, a.data) for a in self._stream_records() if isinstance(a, Attachment)]

    def integrity(self):
        """How complete the file is: a :class:`capture.integrity.Integrity` (reads the file once if it was not)."""
        from capture.integrity import integrity_of

        return integrity_of(self)

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> SessionReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------- repair


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` recovered, and what it could not."""

    source: str
    output: str
    messages: int
    topics: dict[str, int]
    metadata: int
    attachments: int
    was_complete: bool
    bytes_unreadable: int
    messages_lost: int | None = 0  #: messages of the source that are not in the output (None: unknown)
    damaged: tuple[str, ...] = ()  #: one description per unreadable byte range of the source
    lost_topics: tuple[tuple[str, int], ...] = ()  #: (topic, messages lost) where known

    @property
    def lossless(self) -> bool:
        return self.messages_lost == 0 and not self.damaged


def repair(src: str | os.PathLike, dst: str | os.PathLike, compression: str = "zstd") -> RepairReport:
    """Rewrite a crashed or damaged session file into a complete, indexed one.

    Reads ``src`` record by record (:class:`capture.mcapscan.Scan`: the source is opened read-only
    and never modified; its index is not trusted), skips every chunk or record that cannot be read
    and keeps every readable one — schemas, channels, messages with their log/publish times and
    sequences, metadata, attachments — in the new file ``dst``, written atomically. Counts what was
    lost (from the message indexes after a damaged chunk, or the source's statistics) and records
    it in a ``repair`` metadata record of ``dst``, so later stages warn about the loss.
    """
    import json

    from mcap.records import Attachment, Channel, Metadata, Schema
    from mcap.records import Message as McapMessage
    from mcap.writer import Writer

    from capture.atomic import atomic_output
    from capture.integrity import REPAIR_RECORD
    from capture.mcapscan import Scan
    from capture.version import version

    src_p = resolve(src)
    dst_p = Path(dst)
    if dst_p.resolve() == src_p.resolve():
        raise CaptureError("repair never rewrites the original: give an output path (-o) different from the input")
    if dst_p.exists():
        raise SessionExistsError(f"{dst_p} already exists; choose a new output path")
    if not dst_p.parent.is_dir():
        raise CaptureError(f"cannot create {dst_p}: its folder does not exist")
    probe = SessionReader(src_p, tolerant=True)
    was_complete = not probe.recovered
    summary = probe._summary
    probe.close()
    known_schemas: dict[int, Any] = dict(summary.schemas) if summary is not None else {}
    known_channels: dict[int, Any] = dict(summary.channels) if summary is not None else {}
    expected_total = None
    expected_by_channel: dict[int, int] = {}
    if summary is not None and summary.statistics is not None:
        expected_total = int(summary.statistics.message_count)
        expected_by_channel = {int(k): int(v) for k, v in summary.statistics.channel_message_counts.items()}
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    counts: dict[str, int] = {}
    by_channel: dict[int, int] = {}
    topic_of: dict[int, str] = {cid: ch.topic for cid, ch in known_channels.items()}
    orphans = 0
    n = n_meta = n_att = 0
    scan = Scan(src_p)

    def _schema(sid: int, w) -> int:
        if sid == 0:
            return 0
        if sid not in schema_map:
            sc = known_schemas.get(sid)
            if sc is None:
                return -1
            schema_map[sid] = w.register_schema(sc.name, sc.encoding, sc.data)
        return schema_map[sid]

    def _channel(cid: int, w) -> int | None:
        if cid in channel_map:
            return channel_map[cid]
        ch = known_channels.get(cid)
        if ch is None:
            return None
        sid = _schema(ch.schema_id, w)
        if sid < 0:
            return None
        channel_map[cid] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))
        topic_of[cid] = ch.topic
        return channel_map[cid]

    with atomic_output(dst_p) as tmp:
        with open(tmp, "xb") as out:
            w = Writer(out, chunk_size=4 * 2**20, compression=_compression(compression))
            w.start(profile=PROFILE, library=f"kinlab {version()} (repair)")
            try:
                for _off, rec in scan.records():
                    if isinstance(rec, Schema):
                        known_schemas.setdefault(rec.id, rec)
                    elif isinstance(rec, Channel):
                        known_channels.setdefault(rec.id, rec)
                        topic_of.setdefault(rec.id, rec.topic)
                    elif isinstance(rec, McapMessage):
                        cid = _channel(rec.channel_id, w)
                        if cid is None:
                            orphans += 1
                            continue
                        w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                        n += 1
                        by_channel[rec.channel_id] = by_channel.get(rec.channel_id, 0) + 1
                        t = topic_of[rec.channel_id]
                        counts[t] = counts.get(t, 0) + 1
                    elif isinstance(rec, Metadata):
                        if rec.name == REPAIR_RECORD:
                            continue  # an earlier repair's record: this repair writes its own
                        w.add_metadata(rec.name, dict(rec.metadata))
                        n_meta += 1
                    elif isinstance(rec, Attachment):
                        w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
                        n_att += 1
            except ValueError as exc:  # bad magic: not an MCAP file at all
                raise SessionCorruptError(f"{src_p}: {exc}; nothing to recover") from None
            if n == 0 and n_meta == 0:
                raise SessionCorruptError(f"{src_p}: no complete chunk could be read; nothing to recover")
            # what was lost: the damaged chunks' message indexes, orphans, or the source's own statistics
            lost_ch: dict[int, int] = {}
            unknown = False
            for d in scan.damages:
                if d.tail and summary is None:
                    continue  # a killed writer's unfinished end: those messages were never complete
                if d.messages:
                    for c, k in d.messages.items():
                        lost_ch[c] = lost_ch.get(c, 0) + k
                elif d.what == "chunk" or not d.tail:
                    unknown = True
            if expected_total is not None:
                lost = max(expected_total - n, 0)
                lost_ch = {
                    c: k - by_channel.get(c, 0) for c, k in expected_by_channel.items() if k > by_channel.get(c, 0)
                }
                unknown = False
            else:
                lost = sum(lost_ch.values()) + orphans
            size = src_p.stat().st_size
            unreadable = sum(d.end - d.offset for d in scan.damages)
            damaged = tuple(d.describe(topic_of) for d in scan.damages)
            lost_topics = tuple(sorted((topic_of.get(c, f"channel {c}"), k) for c, k in lost_ch.items()))
            messages_lost = None if (unknown and lost == 0) else lost
            w.add_metadata(
                REPAIR_RECORD,
                {
                    "source": str(src_p),
                    "source_bytes": str(size),
                    "source_complete": "yes" if was_complete else "no",
                    "messages_kept": str(n),
                    "messages_lost": "unknown" if messages_lost is None else str(messages_lost),
                    "bytes_unreadable": str(unreadable),
                    "damaged_ranges": str(len(scan.mid_damages)),
                    "lost_topics": json.dumps(dict(lost_topics)),
                    "damage": json.dumps(list(damaged)[:50]),
                },
            )
            w.finish()
            out.flush()
    return RepairReport(
        str(src_p),
        str(dst_p),
        n,
        counts,
        n_meta,
        n_att,
        was_complete and not scan.damages,
        unreadable,
        messages_lost,
        damaged,
        lost_topics,
    )


__all__ = [
    "SessionWriter",
    "SessionReader",
    "repair",
    "RepairReport",
    "image_fields",
    "image_array",
    "resolve",
    "CAPTURE_FILE",
    "SessionExistsError",
    "SessionNotFoundError",
    "SessionCorruptError",
    "SessionDamagedError",
    "DiskFullError",
]
