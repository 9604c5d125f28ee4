"""MOCAP clock + sync box events: frame timing, drift, one-sided latency, window-split invariance."""

import numpy as np
import pytest

from labsim.errors import LabsimError
from labsim.mocapclock import LinkEvent, MocapClock, link_events


def test_frame_times_and_drift():
    c = MocapClock(rate_hz=200.0, start_latency_ns=50_000_000, drift_ppm=40.0)
    t = c.frame_host_ns(1_000_000_000, np.array([1, 2, 12001]))
    assert t[0] == 1_050_000_000
    assert t[1] - t[0] == pytest.approx(5e6 / (1 + 40e-6))
    # after 60 s of MOCAP time the host has seen 60 s / (1 + 40 ppm): 2.4 ms less
    assert (t[2] - t[0]) == pytest.approx(60e9 - 60e9 * 40e-6, rel=1e-9, abs=2e3)
    assert np.allclose(c.frame_mocap_s(np.array([1, 201])), [0.0, 1.0])


def test_events_one_sided_latency_and_split_invariance():
    c = MocapClock.random(np.random.default_rng(3))
    trig = 5_000_000_000
    ev = link_events(c, trig, trig - 10_000_000, trig + 2_000_000_000)
    assert ev[0].kind == "trigger" and ev[0].host_time_ns >= trig
    fr = [e for e in ev if e.kind == "frame"]
    assert fr[0].mocap_frame == 1
    lat = np.array([e.host_time_ns for e in fr]) - c.frame_host_ns(trig, np.array([e.mocap_frame for e in fr]))
    assert lat.min() >= c.receive_latency_min_ns - 1 and lat.max() < 30e6
    # splitting the window gives the same events
    mid = trig + 777_777_777
    a = link_events(c, trig, trig - 10_000_000, mid) + link_events(c, trig, mid, trig + 2_000_000_000)
    assert a == ev
    # box counter advances 5000 us per frame up to the box drift
    b = np.diff([e.box_time_us for e in fr[:100]])
    assert abs(b.mean() - 5000.0) < 1.0


def test_no_frames_before_start():
    c = MocapClock(start_latency_ns=60_000_000)
    ev = link_events(c, 0, 0, 50_000_000)
    assert [e.kind for e in ev] == ["trigger"]


def test_roundtrip_record():
    e = LinkEvent("frame", 123, 7, 99)
    assert LinkEvent.from_dict(e.to_dict()) == e


@pytest.mark.parametrize(
    "kw",
    [dict(rate_hz=-1.0), dict(rate_hz=0.0), dict(start_latency_ns=-5), dict(drift_ppm=5000.0), dict(report_every=0)],
)
def test_bad_params(kw):
    with pytest.raises(LabsimError):
        MocapClock(**kw)


def test_drift_recoverable_from_events():
    """Oracle for postproc: a straight-line fit of receive time vs frame over 30 s recovers the drift."""
    c = MocapClock(rate_hz=200.0, start_latency_ns=40_000_000, drift_ppm=-35.0, seed=4)
    ev = [e for e in link_events(c, 10**12, 10**12, 10**12 + 30 * 10**9) if e.kind == "frame"]
    f = np.array([e.mocap_frame for e in ev], float)
    t = np.array([e.host_time_ns for e in ev], float)
    slope = np.polyfit(f - f[0], t - t[0], 1)[0]
    drift = (5e6 / slope - 1) * 1e6
    assert abs(drift - (-35.0)) < 5.0
