"""Unit tests of the recorder's parts: clock mapping, drop ledger, pairing, bounded buffer, records."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from capture.clockmap import ClockMap
from capture.devices.base import DeviceInfo
from capture.framebuffer import FrameBuffer
from capture.ledger import DropLedger
from capture.pairing import pair_stats
from capture.recorder import RecordOptions, RecordResult


def test_clockmap_lower_envelope_recovers_offset_despite_latency_spikes(rng):
    true_off = 1_700_000_000_000_000_000
    dev_us = np.arange(3000) * 33_333
    lat_ns = rng.exponential(2e6, dev_us.size).astype(np.int64) + 300_000  # >= 0.3 ms
    lat_ns[rng.random(dev_us.size) < 0.05] += 40_000_000  # scheduling spikes of 40 ms
    cm = ClockMap()
    stamps = [cm.update(int(d), true_off + int(d) * 1000 + int(lt)) for d, lt in zip(dev_us, lat_ns)]
    # never later than the receive time, and the estimate converges to offset + min latency
    recv = true_off + dev_us * 1000 + lat_ns
    assert np.all(np.array(stamps) <= recv)
    assert cm.offset_ns == true_off + lat_ns.min()
    # after the first 100 frames the mapped stamps are within 1 ms of the true exposure time
    err = np.array(stamps[100:]) - (true_off + dev_us[100:] * 1000)
    assert np.all(err >= 0) and err.max() < 1_000_000


def test_ledger_runs_cover_exactly_the_missing_and_late_indices(rng):
    led = DropLedger()
    recs = []
    delivered = sorted(set(rng.choice(500, 430, replace=False).tolist()))
    late = set(rng.choice(delivered, 60, replace=False).tolist())
    for i in delivered:
        recs += led.delivered("depth", i, i)
        if i in late:
            recs += led.mark("depth", i, "late", i)
    recs += led.flush()
    gaps = {i for r in recs if r.reason == "device_gap" for i in range(r.first_index, r.last_index + 1)}
    lates = {i for r in recs if r.reason == "late" for i in range(r.first_index, r.last_index + 1)}
    assert gaps == set(range(delivered[0], delivered[-1] + 1)) - set(delivered)
    assert lates == late
    assert all(r.count == r.last_index - r.first_index + 1 for r in recs)
    s = led.summary()["depth"]
    assert s["expected"] == delivered[-1] - delivered[0] + 1 and s["delivered"] == len(delivered)
    assert s["n_device_gap"] == len(gaps) and s["n_late"] == len(late)


def test_ledger_gap_across_background_to_trial_uses_device_index():
    led = DropLedger()
    for i in range(5):
        led.delivered("background_depth", i, i)
    recs = led.delivered("depth", 8, 8, prev_index=4)
    assert [(r.stream, r.first_index, r.last_index, r.reason) for r in recs] == [("depth", 5, 7, "device_gap")]


def _pair_slow(d, c, period):
    """Independent slow path: mutual nearest neighbours within half a period, by loops."""
    d, c = sorted(d), sorted(c)
    pairs = []
    for i, x in enumerate(d):
        j = min(range(len(c)), key=lambda k: (abs(c[k] - x), k))
        back = min(range(len(d)), key=lambda k: (abs(d[k] - c[j]), k))
        if back == i and abs(c[j] - x) <= period / 2:
            pairs.append(abs(c[j] - x))
    return len(pairs), (max(pairs) if pairs else None)


@pytest.mark.parametrize("seed", range(5))
def test_pair_stats_matches_slow_path(seed):
    r = np.random.default_rng(seed)
    period = 33_333_333
    base = np.arange(60) * period
    d = (base + r.integers(0, 2_000_000, 60))[r.random(60) > 0.1]
    c = (base + r.integers(-15_000_000, 15_000_000, 60))[r.random(60) > 0.15]
    got = pair_stats(d, c, period)
    n, mx = _pair_slow(d.tolist(), c.tolist(), period)
    assert got["pairs"] == n
    assert got["unpaired_depth"] == d.size - n and got["unpaired_color"] == c.size - n
    if n:
        assert got["dt_max_ms"] == pytest.approx(mx / 1e6)


def test_pair_stats_empty_stream():
    s = pair_stats(np.array([1, 2]), np.array([], dtype=np.int64), 33e6)
    assert s["pairs"] == 0 and s["unpaired_depth"] == 2 and np.isnan(s["dt_median_ms"])


def test_framebuffer_block_policy_waits_and_keeps_everything():
    buf = FrameBuffer(100, "block")
    assert buf.put_frame("a", 60) == (False, [])
    got = []

    def consumer():
        time.sleep(0.1)
        got.append(buf.get(1).payload)

    t = threading.Thread(target=consumer)
    t.start()
    waited, dropped = buf.put_frame("b", 60)  # must wait for the consumer
    t.join()
    assert waited and dropped == [] and got == ["a"]
    assert buf.get(0.1).payload == "b" and buf.get(0.01) is None


def test_framebuffer_drop_oldest_keeps_controls():
    buf = FrameBuffer(100, "drop-oldest")
    buf.put_frame("f1", 60)
    buf.put_control("sync", "s1")
    waited, dropped = buf.put_frame("f2", 60)
    assert not waited and [d.payload for d in dropped] == ["f1"]
    assert [buf.get(0.1).payload for _ in range(2)] == ["s1", "f2"]
    assert buf.peak_bytes == 60


def test_framebuffer_accepts_oversized_frame_when_empty():
    buf = FrameBuffer(10, "block")
    assert buf.put_frame("big", 1000) == (False, [])


def test_record_result_round_trip():
    r = RecordResult(
        path="x",
        stop_reason="duration",
        stop_text="1 s",
        frames_written={"depth": 3},
        ledger={"depth": {"expected": 3, "n_late": 1}},
        pairing={"pairs": 3},
        sync_events=2,
        bytes_written=10,
        duration_s=1.0,
        peak_buffer_mb=0.5,
        grab_blocked_s=0.0,
        wall_s=1.0,
        mocap_lost="",
    )
    assert RecordResult.from_dict(r.to_dict()) == r
    assert r.late == 1 and r.dropped == 0


def test_record_options_validate_names_the_option():
    for kw, word in (
        ({"seconds": 0}, "--seconds"),
        ({"buffer_mb": -1}, "--buffer-mb"),
        ({"policy": "x"}, "--policy"),
        ({"compression": "gz"}, "--compression"),
    ):
        with pytest.raises(Exception, match=word):
            RecordOptions(**kw).validate()


def test_device_info_metadata_is_flat_strings():
    info = DeviceInfo(
        "u",
        "v",
        "n",
        "s",
        640,
        480,
        30.0,
        K=((1.0, 0.0, 2.0), (0.0, 1.0, 3.0), (0.0, 0.0, 1.0)),
        D=(0.1, 0, 0, 0, 0),
        notes=(("depth_registration", "x"),),
    )
    md = info.metadata()
    assert all(isinstance(v, str) for v in md.values())
    assert [float(v) for v in md["K"].split()] == [1, 0, 2, 0, 1, 3, 0, 0, 1]
    assert md["depth_registration"] == "x"


def test_pattern_device_is_seeded_and_sensor_like():
    from capture.devices import open_device

    a, b, c = (open_device(f"pattern:fps=0,seed={s}") for s in (1, 1, 2))
    for d in (a, b, c):
        d.open()
        d.start()
    fa, fb, fc = a.read(1), b.read(1), c.read(1)
    assert [f.stream for f in fa] == ["depth", "color"] and fa[0].frame_index == 0
    assert np.array_equal(fa[0].image, fb[0].image) and not np.array_equal(fa[0].image, fc[0].image)
    depth = fa[0].image
    holes = (depth == 0).mean()
    assert depth.dtype == np.uint16 and depth.shape == (480, 640) and 0.005 < holes < 0.2
    assert 1000 < depth[depth > 0].min() and depth.max() <= 4500
    assert fa[1].image.dtype == np.uint8 and fa[1].image.shape == (480, 640, 3)
    assert a.read(1)[0].frame_index == 1


def test_pattern_bad_option_names_the_key():
    from capture.devices import open_device
    from capture.devices.base import DeviceError

    with pytest.raises(DeviceError, match="bad option 'colour=red'"):
        open_device("pattern:colour=red")
    with pytest.raises(DeviceError, match="fps='fast' is not a number"):
        open_device("pattern:fps=fast")
