"""The recorder end to end through the CLI: pattern and replay devices, policies, faults."""

from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import time

import numpy as np
import pytest
from helpers import popen_cli, run_cli

from capture import topics
from capture.sessionreader import SessionReader


def _indices(r, stream):
    return [s.frame_index for s in r.frame_stamps(stream)]


def test_pattern_trial_with_background_metadata_and_no_drops(tmp_path, capsys):
    code, _, err = run_cli(
        [
            "record",
            tmp_path / "s",
            "--device",
            "pattern",
            "--seconds",
            "1",
            "--background",
            "0.5",
            "--subject",
            "S1",
            "--motion",
            "M02",
            "--trial",
            "1",
            "--operator",
            "ana",
            "--no-status",
        ],
        capsys,
    )
    assert code == 0, err
    with SessionReader(tmp_path / "s") as r:
        assert not r.recovered
        bg, tr = _indices(r, "background_depth"), _indices(r, "depth")
        assert bg == list(range(len(bg))) and tr == list(range(len(bg), len(bg) + len(tr)))  # contiguous
        assert _indices(r, "color") == tr and _indices(r, "background_color") == bg
        assert 14 <= len(bg) <= 17 and 29 <= len(tr) <= 32  # 0.5 s and 1 s at 30 Hz
        assert r.drops() == []
        md = r.metadata
        assert {k: md["session"][k] for k in ("subject", "motion", "trial", "operator")} == {
            "subject": "S1",
            "motion": "M02",
            "trial": "1",
            "operator": "ana",
        }
        assert md["session"]["software_version"] and md["session"]["started_at"].startswith("20")
        assert md["recording"]["stop_reason"] == "duration"
        assert md["device"]["K"].split()[0] == "525.0"
        ci = r.camera_info(topics.COLOR_INFO)
        assert ci is not None and ci.k[0] == 525.0
        codes = [e.code for e in r.events()]
        assert codes == ["background_start", "trial_start", "recording_stop"]
        # header stamp = device time mapped to host time: never after the receive time
        for s in r.frame_stamps("depth"):
            assert s.stamp_ns <= s.host_receive_ns
        f = r.frame(topics.DEPTH, tr[3])
        assert f.sequence == tr[3] and f.image.dtype == np.uint16 and f.image.shape == (480, 640)
    code, out, _ = run_cli(["info", tmp_path / "s", "--json"], capsys)
    info = json.loads(out)
    assert info["streams"]["depth"]["count"] == len(tr) and info["pairing"]["pairs"] == len(tr)
    assert abs(info["streams"]["depth"]["device_fps"] - 30) < 0.01 and info["drops"] == {}


def test_drop_oldest_ledger_accounts_for_every_frame(tmp_path, capsys):
    """Unthrottled source, 4 MB buffer, drop-oldest: frames are dropped, each one in the ledger."""
    code, _, err = run_cli(
        [
            "record",
            tmp_path / "s",
            "--device",
            "pattern:fps=0",
            "--seconds",
            "0.8",
            "--buffer-mb",
            "4",
            "--policy",
            "drop-oldest",
            "--compression",
            "zstd",
            "--no-status",
        ],
        capsys,
    )
    assert code == 0, err
    with SessionReader(tmp_path / "s") as r:
        drops = r.drops()
        for stream in ("depth", "color"):
            written = set(_indices(r, stream))
            dropped = {
                i
                for d in drops
                if d.stream == stream and d.reason == "buffer_full"
                for i in range(d.first_index, d.last_index + 1)
            }
            lo, hi = min(written | dropped), max(written | dropped)
            assert dropped, "an unthrottled source must overflow a 4 MB buffer"
            assert written.isdisjoint(dropped)
            assert written | dropped == set(range(lo, hi + 1))  # expected = written + dropped, exactly
            assert all(d.count == d.last_index - d.first_index + 1 for d in drops)
        md = r.metadata["recording"]
        assert int(md["depth.n_buffer_full"]) == sum(d.count for d in drops if d.stream == "depth")


def test_block_policy_loses_nothing_and_counts_late_frames(tmp_path, capsys):
    code, _, err = run_cli(
        ["record", tmp_path / "s", "--device", "pattern:fps=0", "--seconds", "0.8", "--buffer-mb", "4", "--no-status"],
        capsys,
    )
    assert code == 0, err
    with SessionReader(tmp_path / "s") as r:
        idx = _indices(r, "depth")
        assert idx == list(range(len(idx)))  # nothing lost
        late = [d for d in r.drops() if d.reason == "late"]
        assert late and all(d.reason != "buffer_full" for d in r.drops())
        late_idx = {i for d in late if d.stream == "depth" for i in range(d.first_index, d.last_index + 1)}
        assert late_idx <= set(idx)


def test_device_index_gaps_are_in_the_ledger(tmp_path, capsys):
    code, _, err = run_cli(
        ["record", tmp_path / "s", "--device", "pattern:fps=60,skip_every=7", "--seconds", "0.5", "--no-status"], capsys
    )
    assert code == 0, err
    with SessionReader(tmp_path / "s") as r:
        idx = _indices(r, "depth")
        missing = set(range(idx[0], idx[-1] + 1)) - set(idx)
        gaps = {
            i
            for d in r.drops()
            if d.stream == "depth" and d.reason == "device_gap"
            for i in range(d.first_index, d.last_index + 1)
        }
        assert missing and gaps == missing
    code, out, _ = run_cli(["info", tmp_path / "s", "--json"], capsys)
    info = json.loads(out)
    assert info["streams"]["depth"]["missing"] == len(missing) == info["drops"]["depth"]["device_gap"]


@pytest.mark.parametrize(
    "fault, word",
    [("stop_after=20", "stopped delivering after 20"), ("stall_after=20", "delivered no frame for 0.5 s")],
)
def test_device_stops_mid_trial_session_closes_cleanly(tmp_path, capsys, fault, word):
    code, _, err = run_cli(
        [
            "record",
            tmp_path / "s",
            "--device",
            f"pattern:{fault}",
            "--seconds",
            "5",
            "--stall-timeout",
            "0.5",
            "--no-status",
        ],
        capsys,
    )
    assert code == 2 and "recording stopped early" in err and word in err and "readable" in err
    with SessionReader(tmp_path / "s") as r:
        assert not r.recovered  # closed cleanly, indexed
        assert _indices(r, "depth") == list(range(20))
        ev = r.events()
        assert any(e.level == "error" and e.code in ("device_stopped", "device_stalled") for e in ev)
        assert r.metadata["recording"]["stop_reason"] in ("device_stopped", "device_stalled")


def test_out_dir_with_a_capture_is_never_overwritten(tmp_path, capsys):
    assert run_cli(["record", tmp_path / "s", "--device", "pattern", "--seconds", "0.2", "--no-status"], capsys)[0] == 0
    f = tmp_path / "s" / "capture.mcap"
    before = hashlib.sha256(f.read_bytes()).hexdigest(), f.stat().st_mtime_ns
    code, _, err = run_cli(["record", tmp_path / "s", "--device", "pattern", "--seconds", "0.2"], capsys)
    assert code == 2 and "already holds a capture" in err and "never overwrites" in err
    assert (hashlib.sha256(f.read_bytes()).hexdigest(), f.stat().st_mtime_ns) == before


@pytest.mark.parametrize(
    "args, word",
    [
        (["--device", "nosuch"], "unknown device 'nosuch'"),
        (["--device", "pattern:speed=3"], "bad option 'speed=3'"),
        (["--device", "pattern", "--policy", "newest"], "--policy"),
        (["--device", "pattern", "--compression", "gzip"], "--compression"),
        (["--device", "pattern", "--seconds", "-1"], "--seconds"),
        (["--device", "replay:/nonexistent/session"], "replay: no session file"),
    ],
)
def test_bad_record_options_are_clear_errors(tmp_path, capsys, args, word):
    code, _, err = run_cli(["record", tmp_path / "s", *args], capsys)
    assert code == 2 and word in err and "Traceback" not in err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_or_ctrl_c_stops_cleanly(tmp_path, sig):
    p = popen_cli(["record", tmp_path / "s", "--device", "pattern"])  # status line on (stderr is a pipe)
    deadline = time.monotonic() + 30
    f = tmp_path / "s" / "capture.mcap"
    while time.monotonic() < deadline and not (f.exists() and f.stat().st_size > 5e6):
        time.sleep(0.05)
    p.send_signal(sig)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    status = [ln for ln in err.splitlines() if "fps" in ln and "buffer" in ln and "MB written" in ln]
    assert status, err  # the status line (fps per stream, buffer fill, drops, MB written)
    with SessionReader(f) as r:
        assert not r.recovered and r.metadata["recording"]["stop_reason"] == "interrupted"
        assert len(_indices(r, "depth")) > 3


def test_sigkill_then_repair_recovers_all_but_the_last_chunk(tmp_path, capsys):
    p = popen_cli(["record", tmp_path / "s", "--device", "pattern", "--no-status"])
    f = tmp_path / "s" / "capture.mcap"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not (f.exists() and f.stat().st_size > 20e6):
        time.sleep(0.05)
    time.sleep(0.5)
    kill_ns = time.time_ns()
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=30)
    assert p.returncode == -signal.SIGKILL
    raw = f.read_bytes()
    code, out, _ = run_cli(["info", tmp_path / "s", "--json"], capsys)
    assert code == 0 and json.loads(out)["complete"] is False
    code, _, err = run_cli(["repair", tmp_path / "s", "-o", tmp_path / "fixed"], capsys)
    assert code == 0, err
    assert f.read_bytes() == raw  # the original is never touched
    with SessionReader(tmp_path / "fixed") as r:
        assert not r.recovered
        st = r.frame_stamps("depth")
        idx = [s.frame_index for s in st]
        assert idx == list(range(len(idx)))
        # every frame received more than 1 s before the kill is there
        assert max(s.host_receive_ns for s in st) >= kill_ns - 1_000_000_000
        imgs = list(r.iter_frames(topics.DEPTH))
        assert len(imgs) == len(idx)
        assert r.metadata["session"]["device"] == "pattern"


def _tmpfs(path, size):
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {r.stderr.decode().strip()}")
    return path


def test_disk_full_stops_with_clear_message_and_readable_file(tmp_path, capsys):
    disk = _tmpfs(tmp_path / "disk", "24m")
    try:
        code, _, err = run_cli(["record", disk / "s", "--device", "pattern", "--seconds", "20", "--no-status"], capsys)
        assert code == 2 and "disk full" in err and "kinlab repair" in err
        f = disk / "s" / "capture.mcap"
        with SessionReader(f) as r:
            seqs = [fr.sequence for fr in r.iter_frames(topics.DEPTH)]
            stamped = {s.frame_index for s in r.frame_stamps("depth")}
            assert len(seqs) > 3 and r.recovered
            assert r.metadata["session"]["device"] == "pattern"
        code, _, err = run_cli(["repair", f, "-o", tmp_path / "fixed.mcap"], capsys)
        assert code == 0, err
        with SessionReader(tmp_path / "fixed.mcap") as r:
            # every readable frame with its frame stamp; the images of a boundary the full disk cut before its
            # frame stamps were written are dropped (counted lost), as the open chunk is
            kept = [fr.sequence for fr in r.iter_frames(topics.DEPTH)]
            assert kept == [k for k in seqs if k in stamped]
            assert len(r.frame_stamps("depth")) == len(kept) > 3
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_replay_restreams_a_session_with_original_indices_and_pixels(tmp_path, capsys):
    assert (
        run_cli(
            [
                "record",
                tmp_path / "a",
                "--device",
                "pattern:skip_every=5",
                "--seconds",
                "0.5",
                "--background",
                "0.2",
                "--no-status",
            ],
            capsys,
        )[0]
        == 0
    )
    t0 = time.monotonic()
    assert run_cli(["record", tmp_path / "b", "--device", f"replay:{tmp_path / 'a'}", "--no-status"], capsys)[0] == 0
    wall = time.monotonic() - t0
    with SessionReader(tmp_path / "a") as a, SessionReader(tmp_path / "b") as b:
        for stream, topic in (("depth", topics.DEPTH), ("color", topics.COLOR)):
            sa, sb = a.frame_stamps(stream), b.frame_stamps(stream)
            assert [(s.frame_index, s.device_timestamp_us) for s in sa] == [
                (s.frame_index, s.device_timestamp_us) for s in sb
            ]
            for fa, fb in zip(a.iter_frames(topic), b.iter_frames(topic)):
                assert np.array_equal(fa.image, fb.image)
        assert a.topics.get(topics.BG_DEPTH) and not b.topics.get(topics.BG_DEPTH)  # trial only
        span = (sa[-1].host_receive_ns - sa[0].host_receive_ns) / 1e9
        assert wall >= span  # original timing: a replay never runs ahead of the recording
        # the replay keeps the original's device gaps, and records them as such
        assert {(d.first_index, d.last_index) for d in b.drops() if d.stream == "depth"} == {
            (d.first_index, d.last_index)
            for d in a.drops()
            if d.stream == "depth" and d.first_index > sa[0].frame_index
        }


def test_virtual_clock_recording_is_byte_identical(tmp_path, capsys):
    """With a virtual-clock device nothing written comes from the wall clock: same data → same bytes."""
    assert run_cli(["record", tmp_path / "a", "--device", "pattern", "--seconds", "0.4", "--no-status"], capsys)[0] == 0
    for out in ("v1", "v2"):
        assert (
            run_cli(
                [
                    "record",
                    tmp_path / out,
                    "--device",
                    f"replay:{tmp_path / 'a'}?virtual=1",
                    "--buffer-mb",
                    "3",
                    "--no-status",
                ],
                capsys,
            )[0]
            == 0
        )
    assert (tmp_path / "v1" / "capture.mcap").read_bytes() == (tmp_path / "v2" / "capture.mcap").read_bytes()
    with SessionReader(tmp_path / "v1") as r:
        assert r.metadata["session"]["clock"].startswith("virtual")
        with SessionReader(tmp_path / "a") as a:
            assert [s.host_receive_ns for s in r.frame_stamps("depth")] == [
                s.host_receive_ns for s in a.frame_stamps("depth")
            ]
