"""Quick QC's MOCAP-link verdict on constructed captures (station/qc.py, ``QCLimits.sync_in_flight``).

Each test writes a small capture.mcap with the session writer — a trigger, MOCAP frame reports at 200 Hz on the
host clock, the stop, a few depth frames and the recorder's metadata — and calls :func:`station.qc.quick_qc` on
it. The take is short (0.2 s: ≈40 reports), where the 2 % share alone would allow less than one report:
up to ``sync_in_flight`` (3) reports not yet received at the stop, with no gap in their frame numbers, are not a
reason to redo; a fourth is, and so is one report missing inside the stream.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from station.qc import QCLimits, quick_qc

RATE_HZ = 200.0
PERIOD_NS = 5_000_000  # 1 / 200 Hz
EXPECTED = 40  # reports the stop's time says there were
T0 = 1_000_000_000_000


def _capture(folder: Path, numbers: list[int]) -> Path:
    """A completed capture whose sync box reported ``numbers`` (MOCAP frames 0..EXPECTED-1 were due)."""
    from capture import topics
    from capture.records import SyncEvent
    from capture.sessionwriter import SessionWriter

    folder.mkdir(parents=True)
    first = T0 + 2_000_000  # the MOCAP clock starts a little after the trigger
    stop = first + (EXPECTED - 1) * PERIOD_NS + PERIOD_NS // 2  # half a period after the last due report
    with SessionWriter(folder / "capture.mcap", fsync=False) as w:
        w.add_metadata("session", {"subject": "S1", "motion": "M02", "trial": "1"})
        w.add_metadata("device", {"spec": "test", "fps": "30"})
        w.add_metadata("mocap", {"spec": "serial:/dev/null", "mocap_rate_hz": RATE_HZ})
        w.write_sync_event(SyncEvent("trigger", T0))
        depth = np.full((48, 64), 2000, np.uint16)
        for i in range(6):  # 0.2 s at 30 Hz
            t = T0 + i * 33_333_333
            w.write_image(topics.DEPTH, depth, encoding="16UC1", stamp_ns=t, log_time_ns=t, sequence=i)
        for n in numbers:
            w.write_sync_event(SyncEvent("frame", first + n * PERIOD_NS, mocap_frame=n))
        w.write_sync_event(SyncEvent("stop", stop))
        w.add_metadata("recording", {"stop_reason": "duration", "duration_s": (stop - T0) / 1e9})
    return folder


@pytest.mark.parametrize("in_flight", [0, 1, 2, 3])
def test_up_to_three_reports_still_in_flight_at_the_stop_pass(tmp_path, in_flight):
    q = quick_qc(_capture(tmp_path / "s", list(range(EXPECTED - in_flight))))
    assert (q.sync_expected, q.sync_frames, q.sync_missing) == (EXPECTED, EXPECTED - in_flight, 0), q
    assert q.verdict == "ok" and q.line == "OK", q.line


def test_four_reports_short_at_the_stop_suggest_a_redo(tmp_path):
    q = quick_qc(_capture(tmp_path / "s", list(range(EXPECTED - 4))))
    assert (q.sync_expected, q.sync_frames, q.sync_missing) == (EXPECTED, EXPECTED - 4, 0), q
    assert q.verdict == "redo" and q.reasons == (f"MOCAP: {EXPECTED - 4} of ≈{EXPECTED} frame reports received",)


def test_one_report_missing_inside_the_stream_suggests_a_redo(tmp_path):
    numbers = [n for n in range(EXPECTED) if n != EXPECTED // 2]
    q = quick_qc(_capture(tmp_path / "s", numbers))
    assert (q.sync_expected, q.sync_frames, q.sync_missing) == (EXPECTED, EXPECTED - 1, 1), q
    assert q.verdict == "redo" and q.reasons == ("MOCAP: 1 frame reports missing",)


def test_the_tolerance_is_the_limit_not_a_constant(tmp_path):
    """The same 3-short take against ``sync_in_flight=2``: the limit the caller gives decides."""
    s = _capture(tmp_path / "s", list(range(EXPECTED - 3)))
    assert quick_qc(s).verdict == "ok"
    assert quick_qc(s, QCLimits(sync_in_flight=2)).verdict == "redo"
