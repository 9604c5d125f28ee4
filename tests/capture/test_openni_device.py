"""The ``openni`` device through the real OpenNI2 runtime (playback of real Kinect recordings)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import oni12, popen_cli, run_cli  # noqa: F401  (fixture)

from capture import topics
from capture.sessionreader import SessionReader


def _runtime_frames(path, tmp_path):
    """Independent path: every frame straight from the OpenNI2 runtime, in its own process."""
    out = tmp_path / "runtime.npz"
    subprocess.run(
        [sys.executable, str(Path(__file__).with_name("oni_dump.py")), str(path), str(out)], check=True, timeout=60
    )
    z = np.load(out)
    return {
        k: [(int(i), int(t), im) for i, t, im in zip(z[f"{k}_index"], z[f"{k}_ts"], z[f"{k}_img"])]
        for k in ("depth", "color")
    }


def test_record_oni_is_pixel_identical_with_device_indices_and_timestamps(tmp_path, oni12, capsys):
    code, _, err = run_cli(
        [
            "record",
            tmp_path / "s",
            "--device",
            f"openni:{oni12}",
            "--playback",
            "fast",
            "--subject",
            "S1",
            "--motion",
            "M02",
            "--trial",
            "1",
            "--no-status",
        ],
        capsys,
    )
    assert code == 0, err
    truth = _runtime_frames(oni12, tmp_path)
    assert len(truth["depth"]) == 12 and len(truth["color"]) == 12
    with SessionReader(tmp_path / "s") as r:
        assert not r.recovered
        for stream, topic in (("depth", topics.DEPTH), ("color", topics.COLOR)):
            frames = list(r.iter_frames(topic))
            assert len(frames) == 12
            stamps = {s.frame_index: s for s in r.frame_stamps(stream)}
            for f, (idx, ts, img) in zip(sorted(frames, key=lambda f: f.sequence), truth[stream]):
                assert f.sequence == idx
                assert stamps[idx].device_timestamp_us == ts
                assert f.image.dtype == img.dtype and np.array_equal(f.image, img)
        md = r.metadata
        assert md["session"]["subject"] == "S1" and md["session"]["motion"] == "M02"
        assert "unsupported" in md["device"]["depth_registration"]  # playback files cannot register
        assert md["device"]["depth_color_sync"] == "on"
        assert [e.code for e in r.events()][-2:] == ["device_end", "recording_stop"]

    code, out, err = run_cli(["info", tmp_path / "s", "--json", "--frames"], capsys)
    assert code == 0, err
    info = json.loads(out)
    for stream in ("depth", "color"):
        s = info["streams"][stream]
        assert s["count"] == 12 and s["first_index"] == 1 and s["last_index"] == 12 and s["missing"] == 0
        assert [(f["index"], f["device_timestamp_us"]) for f in s["frames"]] == [(i, t) for i, t, _ in truth[stream]]
    assert info["pairing"]["pairs"] == 12 and info["complete"] is True
    assert info["drops"] == {}


def test_record_oni_independent_reader_gives_same_pixels(tmp_path, oni12, capsys):
    """mcap's own reader + mcap_ros2 decoding (no kinlab code) sees the same depth pixels."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    assert (
        run_cli(["record", tmp_path / "s", "--device", f"openni:{oni12}", "--playback", "fast", "--no-status"], capsys)[
            0
        ]
        == 0
    )
    truth = _runtime_frames(oni12, tmp_path)
    with open(tmp_path / "s" / "capture.mcap", "rb") as f:
        got = [
            (m.sequence, np.frombuffer(bytes(d.data), "<u2").reshape(d.height, d.width))
            for _s, _c, m, d in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[topics.DEPTH]
            )
        ]
    assert [s for s, _ in got] == [i for i, _, _ in truth["depth"]]
    assert all(np.array_equal(a, b[2]) for (_, a), b in zip(got, truth["depth"]))


def test_oni_real_speed_playback_keeps_timing(tmp_path, oni12, capsys):
    # The real OpenNI2 runtime itself crashes now and then playing this intact file at real speed
    # (SIGSEGV in 1 of 11 runs at load 33-38; kinlab contains it: tests/capture/test_oni_child_crash.py).
    # Only that crash, said so by kinlab, earns another try; any other failure fails at once.
    for _attempt in range(3):
        shutil.rmtree(tmp_path / "s", ignore_errors=True)
        code, _, err = run_cli(["record", tmp_path / "s", "--device", f"openni:{oni12}", "--no-status"], capsys)
        if not (code == 2 and "the OpenNI2 runtime crashed" in err):
            break
    assert code == 0, err
    with SessionReader(tmp_path / "s") as r:
        st = r.frame_stamps("depth")
    host_span = (st[-1].host_receive_ns - st[0].host_receive_ns) / 1e3
    dev_span = st[-1].device_timestamp_us - st[0].device_timestamp_us
    assert host_span >= 0.9 * dev_span  # real-speed playback cannot run ahead of the recording's clock


@pytest.mark.parametrize(
    "spec, words",
    [
        ("openni", ["no OpenNI2 device found", "build_freenect_driver.sh"]),
        ("openni:freenect://0", ["unknown URI 'freenect://0'", "no device"]),
    ],
)
def test_openni_no_sensor_clear_error(tmp_path, spec, words):
    """Run as a user does, one process per recording (this runtime keeps closed playback
    files in its device list and crashes at exit if one lists devices after playing a file)."""
    p = popen_cli(["record", tmp_path / "out", "--device", spec, "--no-status"])
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2, err
    assert err.startswith("kinlab: error: ") and "Traceback" not in err
    for w in words:
        assert w in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "spec, words",
    [
        ("openni:{tmp}/missing.oni", ["missing.oni does not exist"]),
        ("openni:{tmp}/garbage.oni", ["garbage.oni is not an OpenNI recording"]),
        ("openni:{tmp}/truncated.oni", ["truncated.oni could not be opened", "truncated"]),
        ("openni:{shared}/oni/empty_no_frames.oni", ["empty_no_frames.oni holds no frames"]),
    ],
)
def test_openni_bad_input_clear_error_no_session_left(tmp_path, shared_file, oni12, capsys, spec, words):
    (tmp_path / "garbage.oni").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "truncated.oni").write_bytes(oni12.read_bytes()[:5000])
    if "{shared}" in spec:  # a real zero-frame recording the repository may not carry
        spec = spec.replace("{shared}/oni/empty_no_frames.oni", str(shared_file("oni/empty_no_frames.oni")))
    spec = spec.format(tmp=tmp_path)
    code, _, err = run_cli(["record", tmp_path / "out", "--device", spec, "--no-status"], capsys)
    assert code == 2
    assert err.startswith("kinlab: error: ") and "Traceback" not in err
    for w in words:
        assert w in err
    assert not (tmp_path / "out").exists()


def test_openni_fps_other_than_30_is_refused(tmp_path, oni12, capsys):
    code, _, err = run_cli(["record", tmp_path / "out", "--device", f"openni:{oni12}", "--fps", "60"], capsys)
    assert code == 2 and "--fps 60" in err
