"""A MOCAP link that fails at the trigger must stop the recording with a reason, never silently."""

from __future__ import annotations

import pytest

from capture.devices import open_device
from capture.errors import CaptureError
from capture.recorder import Recorder, RecordOptions
from capture.sessionreader import SessionReader


class _BrokenTriggerLink:
    """A link whose trigger raises, as a sync box driver bug or a dead USB adapter would."""

    virtual_clock = False

    def open(self):
        return {"link": "broken"}

    def trigger(self):
        raise CaptureError("sync box did not accept START")

    def poll(self, until_host_ns=None):
        return []

    def stop(self):
        return []

    def close(self):
        pass


@pytest.mark.parametrize("background", [0.0, 0.3])
def test_trigger_failure_stops_with_a_reason_and_a_readable_file(tmp_path, background):
    rec = Recorder(
        open_device("pattern:fps=30,pool=2"),
        tmp_path / "capture.mcap",
        link=_BrokenTriggerLink(),
        options=RecordOptions(seconds=2.0, background_s=background, status=False),
        device_spec="pattern",
    )
    res = rec.run(handle_signals=False)
    assert res.stop_reason == "grab_error"
    assert "sync box did not accept START" in res.stop_text
    with SessionReader(tmp_path) as r:
        assert not r.recovered
        assert "sync box did not accept START" in r.metadata["recording"]["stop_text"]
        assert r.metadata["recording"]["stop_reason"] == "grab_error"
