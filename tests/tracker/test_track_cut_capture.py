"""kinlab track on a capture cut before its first depth frame (issue 11, item 6).

bench/fuzz_text.py capture.track (seed 3110): 53 of 1000 truncated captures were refused with an intact
file's cause, "record the trial with the depth stream enabled"; the frames had been lost with the cut.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from kinlab.__main__ import main


def _cli(args: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    code = 0
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            main(args)
        except SystemExit as exc:
            code = int(exc.code) if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return code, err.getvalue()


@pytest.fixture(scope="module")
def short_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("cut") / "S1_M02_T1"
    code, err = _cli(["sim", "trial", str(d), "--seconds", "0.4", "--background", "0.1", "--seed", "0"])
    if code != 0:
        pytest.fail(f"kinlab sim trial failed: {err[-2000:]}")
    return d


def test_capture_cut_before_its_depth_frames_is_called_incomplete(short_trial: Path, cut_copy) -> None:
    s = cut_copy(short_trial)  # the header and the first records only
    code, err = _cli(["track", str(s), "--no-video"])
    assert code == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert len(lines) == 1, err
    assert f"{s / 'capture.mcap'} is incomplete" in lines[0] and "none of its depth frames is readable" in lines[0]
    assert "restore capture.mcap from a copy or re-record the trial" in lines[0]
    assert "depth stream enabled" not in lines[0]
    assert not (s / "tracking.mcap").exists()
