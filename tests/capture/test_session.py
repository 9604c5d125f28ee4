"""Session format: round trips, the independent reader, standard schemas, crash recovery."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from helpers import sigkill_when_ready

from capture import msgs, topics
from capture.errors import CaptureError, SessionCorruptError, SessionExistsError, SessionNotFoundError
from capture.images import image_array, image_fields
from capture.records import DropRecord, FrameStamp, SessionEvent, SyncEvent
from capture.repair import repair
from capture.sessionreader import SessionReader
from capture.sessionwriter import SessionWriter

REPO = Path(__file__).resolve().parents[2]


def _frames(rng, n):
    for i in range(n):
        depth = rng.integers(500, 4500, (480, 640), dtype=np.uint16)
        depth[rng.random((480, 640)) < 0.2] = 0
        rgb = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
        yield i, depth, rgb


def _write_session(path, rng, n=10, chunk_size=4 * 2**20, compression="zstd"):
    kept = []
    with SessionWriter(path, compression=compression, chunk_size=chunk_size) as w:
        w.add_metadata("session", {"subject": "S1", "motion": "M02", "trial": 1})
        for i, depth, rgb in _frames(rng, n):
            t = 1_000_000_000 + i * 33_333_333
            w.write_image(topics.DEPTH, depth, encoding="16UC1", stamp_ns=t - 5, log_time_ns=t, sequence=100 + i)
            w.write_image(topics.COLOR, rgb, encoding="rgb8", stamp_ns=t - 5, log_time_ns=t + 1, sequence=100 + i)
            w.write_frame_stamp(
                stream="depth", frame_index=100 + i, device_timestamp_us=i * 33_333, stamp_ns=t - 5, host_receive_ns=t
            )
            kept.append((depth, rgb))
        w.write_sync_event(SyncEvent("frame", 1_000_000_100, 17, 123_456, "F 17 123456"))
        w.write_drop(DropRecord("depth", 5, 6, 2, "device_gap", 1_000_000_200))
        w.write_event(SessionEvent(1_000_000_300, "info", "stopped", "recording stopped"))
    return kept


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_pixels_times_sequences(tmp_path, rng, compression):
    p = tmp_path / "capture.mcap"
    kept = _write_session(p, rng, n=6, compression=compression)
    with SessionReader(tmp_path) as r:
        assert not r.recovered
        assert r.metadata["session"] == {"subject": "S1", "motion": "M02", "trial": "1"}
        assert r.topics[topics.DEPTH].count == 6 and r.topics[topics.COLOR].typename == "sensor_msgs/msg/Image"
        depth = list(r.iter_frames(topics.DEPTH))
        color = list(r.iter_frames("color"))
        assert [f.sequence for f in depth] == list(range(100, 106))
        for f, (d, _c) in zip(depth, kept):
            assert f.image.dtype == np.uint16 and np.array_equal(f.image, d)
            assert f.encoding == "16UC1" and f.stamp_ns == f.log_time_ns - 5
        for f, (_d, c) in zip(color, kept):
            assert np.array_equal(f.image, c)
        assert r.sync_events() == [SyncEvent("frame", 1_000_000_100, 17, 123_456, "F 17 123456")]
        assert r.drops() == [DropRecord("depth", 5, 6, 2, "device_gap", 1_000_000_200)]
        assert r.events()[0].code == "stopped"
        assert r.frame_stamps("depth")[3] == FrameStamp(
            "depth", 103, 3 * 33_333, depth[3].stamp_ns, depth[3].log_time_ns
        )


def test_seek_by_frame_index_and_time(tmp_path, rng):
    p = tmp_path / "capture.mcap"
    kept = _write_session(p, rng, n=8, chunk_size=256 * 1024)
    with SessionReader(p) as r:
        f = r.frame(topics.DEPTH, 104)
        assert f.sequence == 104 and np.array_equal(f.image, kept[4][0])
        t0 = 1_000_000_000 + 2 * 33_333_333
        got = [f.sequence for f in r.iter_frames(topics.DEPTH, start_ns=t0, end_ns=t0 + 3 * 33_333_333)]
        assert got == [102, 103, 104]
        with pytest.raises(CaptureError, match="no frame with index 999"):
            r.frame(topics.DEPTH, 999)


def test_independent_reader_mcap_ros2_gives_same_pixels(tmp_path, rng):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    p = tmp_path / "capture.mcap"
    kept = _write_session(p, rng, n=3)
    seen = {topics.DEPTH: 0, topics.COLOR: 0}
    with open(p, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, dec in reader.iter_decoded_messages(topics=list(seen)):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            i = message.sequence - 100
            if channel.topic == topics.DEPTH:
                img = np.frombuffer(bytes(dec.data), dtype="<u2").reshape(dec.height, dec.width)
                assert dec.encoding == "16UC1" and np.array_equal(img, kept[i][0])
            else:
                img = np.frombuffer(bytes(dec.data), dtype=np.uint8).reshape(dec.height, dec.width, 3)
                assert dec.encoding == "rgb8" and np.array_equal(img, kept[i][1])
            seen[channel.topic] += 1
    assert seen == {topics.DEPTH: 3, topics.COLOR: 3}


# The ROS 2 Humble definitions (ros2/common_interfaces, rcl_interfaces), comments
# stripped, with dependencies in the layout rosbag2 and Foxglove use.
SEP = "=" * 80
STANDARD_IMAGE = f"""std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
{SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def test_standard_schemas_are_the_ros2_definitions(tmp_path, rng):
    from mcap.reader import make_reader

    p = tmp_path / "capture.mcap"
    with SessionWriter(p) as w:
        w.write_image(
            topics.DEPTH, np.zeros((4, 5), np.uint16), encoding="16UC1", stamp_ns=1, log_time_ns=1, sequence=0
        )
        w.write_camera_info(
            topics.COLOR_INFO, K=np.eye(3), D=[0, 0, 0, 0, 0], width=5, height=4, stamp_ns=1, log_time_ns=1
        )
        w.write_transform(
            parent="world", child="kinect_color_optical_frame", R=np.eye(3), t_m=[1, 2, 3], stamp_ns=1, log_time_ns=1
        )
    with open(p, "rb") as fh:
        schemas = {s.name: s.data.decode() for s in make_reader(fh).get_summary().schemas.values()}
    assert schemas["sensor_msgs/msg/Image"] == STANDARD_IMAGE
    info = schemas["sensor_msgs/msg/CameraInfo"].split(SEP)[0].split()
    assert info[:12] == [
        "std_msgs/Header",
        "header",
        "uint32",
        "height",
        "uint32",
        "width",
        "string",
        "distortion_model",
        "float64[]",
        "d",
        "float64[9]",
        "k",
    ]
    assert schemas["tf2_msgs/msg/TFMessage"].startswith("geometry_msgs/TransformStamped[] transforms\n")


def test_own_types_are_documented_msg_files():
    names = msgs.own_types()
    for t in (
        "kinlab_msgs/msg/SyncEvent",
        "kinlab_msgs/msg/DropRecord",
        "kinlab_msgs/msg/SessionEvent",
        "kinlab_msgs/msg/FrameStamp",
    ):
        assert t in names
        assert msgs.schema_text(t)
    doc = (REPO / "docs" / "session-format.md").read_text()
    for t in names:
        assert t.split("/")[-1] in doc, f"{t} is not documented in docs/session-format.md"


@pytest.mark.parametrize(
    "rec",
    [
        SyncEvent("trigger", 5, -1, 99, "START"),
        DropRecord("color", 3, 9, 7, "buffer_full_dropped", 11),
        SessionEvent(7, "warning", "mocap_link_lost", "port vanished"),
        FrameStamp("depth", 1, 2, 3, 4),
    ],
)
def test_records_round_trip_through_cdr(rec):
    data = msgs.serialize(rec.TYPENAME, rec.to_msg())
    assert type(rec).from_msg(msgs.deserialize(rec.TYPENAME, data)) == rec


def test_build_nested_marker_array():
    m = msgs.build(
        "visualization_msgs/msg/MarkerArray",
        {
            "markers": [
                {
                    "ns": "joints",
                    "id": 3,
                    "type": 2,
                    "pose": {"position": {"x": 1.0}},
                    "points": [{"x": 1.0}, {"y": 2.0}],
                }
            ]
        },
    )
    back = msgs.deserialize(
        "visualization_msgs/msg/MarkerArray", msgs.serialize("visualization_msgs/msg/MarkerArray", m)
    )
    assert back.markers[0].pose.position.x == 1.0 and back.markers[0].points[1].y == 2.0


def test_image_encoding_helpers_reject_mismatch():
    f = image_fields(np.arange(12, dtype=np.uint16).reshape(3, 4), "16UC1")
    assert f["step"] == 8
    with pytest.raises(CaptureError, match="does not fit encoding rgb8"):
        image_fields(np.zeros((3, 4), np.uint8), "rgb8")
    with pytest.raises(CaptureError, match="unsupported image encoding"):
        image_fields(np.zeros((3, 4), np.uint8), "yuv422")
    # padded rows (step > width * bpp) decode correctly
    msg = msgs.build(
        "sensor_msgs/msg/Image",
        {"height": 2, "width": 2, "encoding": "mono8", "step": 3, "data": np.array([1, 2, 0, 3, 4, 0], np.uint8)},
    )
    assert image_array(msg).tolist() == [[1, 2], [3, 4]]


def test_errors_name_the_file(tmp_path):
    p = tmp_path / "capture.mcap"
    SessionWriter(p).close()
    with pytest.raises(SessionExistsError, match="never overwrites"):
        SessionWriter(p)
    with pytest.raises(SessionNotFoundError, match="no session file"):
        SessionReader(tmp_path / "nope")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello world, not mcap")
    with pytest.raises(SessionCorruptError, match="not an MCAP file"):
        SessionReader(bad)
    with pytest.raises(msgs.UnknownMessageType, match="kinlab_msgs/msg"):
        msgs.schema_text("kinlab_msgs/msg/NoSuchThing")
    with pytest.raises(CaptureError, match="unknown compression"):
        SessionWriter(tmp_path / "x.mcap", compression="gzip")


def test_truncated_file_streams_complete_chunks_and_repair(tmp_path, rng):
    p = tmp_path / "capture.mcap"
    _write_session(p, rng, n=12, chunk_size=700_000)  # about one image per chunk
    data = p.read_bytes()
    cut = tmp_path / "crashed.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    digest = hashlib.sha256(cut.read_bytes()).hexdigest()
    with SessionReader(cut) as r:
        assert r.recovered and r.truncated_at is not None
        got = [f.sequence for f in r.iter_frames(topics.DEPTH)]
        assert got == list(range(100, 100 + len(got))) and 4 <= len(got) < 12
        assert r.metadata["session"]["subject"] == "S1"
    rep = repair(cut, tmp_path / "fixed.mcap")
    assert not rep.was_complete and rep.topics[topics.DEPTH] == len(got) and rep.bytes_unreadable > 0
    assert hashlib.sha256(cut.read_bytes()).hexdigest() == digest, "repair must never touch the original"
    with SessionReader(tmp_path / "fixed.mcap") as r:
        assert not r.recovered and r.topics[topics.DEPTH].count == len(got)
        assert r.metadata["session"]["motion"] == "M02"
    with pytest.raises(CaptureError, match="never rewrites the original"):
        repair(cut, cut)
    with pytest.raises(SessionExistsError):
        repair(cut, tmp_path / "fixed.mcap")


def test_sigkilled_writer_loses_at_most_the_open_chunk(tmp_path):
    """A writer process killed by SIGKILL: every chunk it closed (and fsync-ed) is recovered."""
    script = textwrap.dedent(f"""
        import sys, numpy as np
        sys.path.insert(0, {str(REPO)!r})
        from capture.sessionwriter import SessionWriter
        from capture import topics
        w = SessionWriter({str(tmp_path / "capture.mcap")!r}, chunk_size=300_000)
        w.add_metadata("session", {{"subject": "S9"}})
        rng = np.random.default_rng(1)
        for i in range(10_000):
            d = rng.integers(0, 4000, (240, 320), dtype=np.uint16)
            w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=i, log_time_ns=i, sequence=i)
            if i == 20:
                print("ready", flush=True)
    """)
    sigkill_when_ready(script)
    with SessionReader(tmp_path) as r:
        seqs = [m.sequence for m in r.iter_messages([topics.DEPTH])]
    assert r.recovered
    assert len(seqs) >= 20 and seqs == list(range(len(seqs)))


def test_disk_full_is_a_clear_error_and_the_file_stays_readable(tmp_path):
    """A real file-size limit (RLIMIT_FSIZE) makes the kernel refuse writes, as a full disk does."""
    script = textwrap.dedent(f"""
        import resource, signal, sys, numpy as np
        sys.path.insert(0, {str(REPO)!r})
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (3_000_000, 3_000_000))
        from capture.errors import DiskFullError
        from capture.sessionwriter import SessionWriter
        from capture import topics
        w = SessionWriter({str(tmp_path / "capture.mcap")!r}, chunk_size=400_000, compression="none")
        try:
            for i in range(1000):
                w.write_image(topics.DEPTH, np.full((240, 320), i, np.uint16), encoding="16UC1",
                              stamp_ns=i, log_time_ns=i, sequence=i)
        except DiskFullError as exc:
            w.abandon()
            print("DISKFULL", exc)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert "DISKFULL" in out.stdout, out.stderr
    assert "kinlab repair" in out.stdout and "capture.mcap" in out.stdout
    with SessionReader(tmp_path) as r:
        seqs = [m.sequence for m in r.iter_messages([topics.DEPTH])]
    assert r.recovered and len(seqs) > 5 and seqs == list(range(len(seqs)))


def test_zstd_level_is_a_writer_setting(tmp_path, rng):
    from capture.compression import parse_compression

    assert parse_compression("zstd") == ("zstd", 1) and parse_compression("zstd:5") == ("zstd", 5)
    assert parse_compression("lz4") == ("lz4", None)
    for bad in ("zstd:x", "zstd:0", "zstd:40", "lz4:3"):
        with pytest.raises(CaptureError, match="compression"):
            parse_compression(bad)
    sizes = {}
    for spec in ("zstd:1", "zstd:9"):
        p = tmp_path / f"{spec.replace(':', '')}.mcap"
        kept = _write_session(p, np.random.default_rng(4), n=3, compression=spec)
        sizes[spec] = p.stat().st_size
        with SessionReader(p) as r:  # both decode through the plain mcap reader path
            assert all(np.array_equal(f.image, k[0]) for f, k in zip(r.iter_frames(topics.DEPTH), kept))
    assert sizes["zstd:9"] < sizes["zstd:1"], "a higher level must actually be used"


def test_session_face_hands_on_the_owners_names_and_defines_none():
    """capture.session is the scripts' one import (docs/session-format.md): each name is the owner's object."""
    import ast
    import importlib

    from capture import session

    owners = {
        "SessionWriter": "capture.sessionwriter",
        "SessionReader": "capture.sessionreader",
        "resolve": "capture.sessionreader",
        "repair": "capture.repair",
        "RepairReport": "capture.repair",
        "image_fields": "capture.images",
        "image_array": "capture.images",
        "parse_compression": "capture.compression",
        "SessionExistsError": "capture.errors",
        "SessionNotFoundError": "capture.errors",
        "SessionCorruptError": "capture.errors",
        "SessionDamagedError": "capture.errors",
        "DiskFullError": "capture.errors",
    }
    assert set(session.__all__) == set(owners) | {"CAPTURE_FILE"}
    for name, mod in owners.items():
        assert getattr(session, name) is getattr(importlib.import_module(mod), name), name
    from capture import sessionfiles

    assert session.CAPTURE_FILE == sessionfiles.CAPTURE
    tree = ast.parse(Path(session.__file__).read_text(encoding="utf-8"))
    own = [n for n in tree.body if not isinstance(n, (ast.Expr, ast.ImportFrom))]  # docstring, imports
    assert [ast.unparse(t) for n in own for t in getattr(n, "targets", [n])] == ["__all__"], "defines nothing"
