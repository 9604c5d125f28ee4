"""The virtual sync box on a pseudo-terminal through the real pyserial recorder path."""

from __future__ import annotations

import numpy as np

from capture.devices import open_device
from capture.mocaplink import open_mocap_link
from capture.recorder import Recorder, RecordOptions
from capture.sessionreader import SessionReader
from labsim.mocapclock import MocapClock
from labsim.syncbox import PtySyncBox


def test_recorder_logs_the_virtual_mocap_clock_over_a_real_serial_port(tmp_path):
    clock = MocapClock(rate_hz=200.0, start_latency_ns=50_000_000, drift_ppm=40.0, box_drift_ppm=-15.0)
    with PtySyncBox(clock) as box:
        dev = open_device("pattern:fps=30,pool=2")
        link = open_mocap_link(f"serial:{box.port}")
        rec = Recorder(
            dev,
            tmp_path / "capture.mcap",
            link=link,
            options=RecordOptions(seconds=1.5, status=False),
            device_spec="pattern",
            mocap_spec=f"serial:{box.port}",
        )
        result = rec.run(handle_signals=False)
        assert box.trigger_ns is not None and box.frames_sent > 150
    assert result.mocap_lost == ""
    with SessionReader(tmp_path) as r:
        ev = r.sync_events()
    sent = [e for e in ev if e.kind == "trigger" and e.text == "START sent"]
    frames = [e for e in ev if e.kind == "frame"]
    assert len(sent) == 1 and len(frames) > 150
    nums = np.array([e.mocap_frame for e in frames])
    assert nums[0] == 1 and np.all(np.diff(nums) == 1), "every MOCAP frame the box printed is logged, in order"
    host = np.array([e.host_time_ns for e in frames], float)
    box_us = np.array([e.box_time_us for e in frames], float)
    # receive times never precede the model's exposure times (one-sided latency)
    expo = clock.frame_host_ns(box.trigger_ns, nums)
    lat_ms = (host - expo) / 1e6
    assert lat_ms.min() > -0.5 and np.median(lat_ms) < 50
    # the box counter ticks at 1/rate per frame, with its own drift
    step = np.diff(box_us) / np.diff(nums)
    want = 1e6 / 200.0 / (1 + 40e-6) * (1 - 15e-6)
    assert abs(np.median(step) - want) < 1.0
    # the first MOCAP frame comes the start latency after the host sent START (± scheduling)
    delay_ms = (host[0] - sent[0].host_time_ns) / 1e6
    assert 49.0 < delay_ms < 50.0 + 60.0
