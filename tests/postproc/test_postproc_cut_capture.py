"""postproc on a capture cut short whose readable part holds too few MOCAP sync events (issue 11, item 6).

bench/fuzz_text.py capture.postproc (seed 3106): 100 of 1000 truncated captures were refused with the
cause of an intact file — "the trial was recorded without the MOCAP link" or "check that the MOCAP file
belongs to this capture" — while the events had been lost with the file's end. Now the error says the
capture is incomplete and what to do (restore it or re-record), exit 2, nothing written.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from postproc_helpers import run_cli
from test_postproc_virtual_lab import _ideal_calibration


@pytest.fixture(scope="module")
def short_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("cut") / "S1_M02_T1"
    code, _, err = run_cli(["sim", "trial", str(d), "--seconds", "0.4", "--background", "0.1", "--seed", "0"])
    if code != 0:
        pytest.fail(f"kinlab sim trial failed: {err[-2000:]}")
    _ideal_calibration(d / "truth" / "truth.json", d.parent / "calibration.yaml")
    return d


def test_capture_cut_before_its_sync_events_is_called_incomplete(short_trial: Path, cut_copy) -> None:
    s = cut_copy(short_trial)  # the header and the first records only
    code, _, err = run_cli(["postproc", str(s), "--calibration", str(short_trial.parent / "calibration.yaml")])
    assert code == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert len(lines) == 1, err
    line = lines[0]
    assert f"{s / 'capture.mcap'} is incomplete" in line and "sync events still readable" in line
    assert "restore capture.mcap from a copy or re-record the trial" in line
    assert "recorded without the MOCAP link" not in line
    assert not (s / "groundtruth.mcap").exists()
