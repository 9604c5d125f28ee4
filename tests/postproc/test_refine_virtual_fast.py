"""The refinement on a fast motion in the virtual lab (tests may read truth/; postproc never does).

M04 (punching, one hand after the other), 6 s, through the real recorder (``kinlab sim trial``), an
ideal calibration from truth.json, ``kinlab postproc``. Fast motions are where the depth-consistency
search used to be confidently wrong (−5 ms with σ 1–1.5 ms, applied). Here the estimate's σ must
cover its error against the truth (applied or not), and an undetermined refinement must be left
unapplied with a warning the user sees.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from postproc_helpers import run_cli
from test_postproc_virtual_lab import virtual_trial

from capture.sessionreader import SessionReader
from postproc.clock import ClockFit


def test_fast_motion_refinement_is_not_confidently_wrong(tmp_path: Path) -> None:
    d, _ = virtual_trial(tmp_path, "M04", 21, 6)
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(tmp_path / "calibration.yaml"), "--json"])
    assert code == 0, err
    rep = json.loads(out)
    ref = rep["refinement"]
    mt = np.load(d / "truth" / "mocap_truth.npz")
    kt = np.load(d / "truth" / "kinect_joints.npz")
    frames, expo = mt["mocap_frame"].astype(float), mt["exposure_host_ns"].astype(float)
    with SessionReader(d) as rr:
        st = {s.frame_index: s.stamp_ns for s in rr.frame_stamps("depth")}
    stamps = np.array([st.get(int(f), np.nan) for f in kt["frame_index"]], dtype=float)
    ke = kt["exposure_host_ns"].astype(float)
    ok = kt["in_trial"] & np.isfinite(stamps) & (ke > expo[0]) & (ke < expo[-1])
    true_frame = np.interp(ke[ok], expo, frames)
    unref = ClockFit.from_dict({**rep["clock"]["final"], "refinement_ns": 0.0})
    need_ms = float(np.mean(unref.mocap_frame(stamps[ok]) - true_frame) / rep["mocap"]["rate_hz"] * 1e3)
    assert 8.0 < need_ms < 22.0  # the Kinect stamps' latency the refinement has to find
    left = need_ms - ref["offset_ms"]
    assert np.isfinite(ref["offset_ms"]) and ref["frames"] > 150, ref
    assert abs(left) <= 2.0 * ref["sigma_ms"] + 0.3, (left, ref)  # σ covers the error, applied or not
    final = ClockFit.from_dict(rep["clock"]["final"])
    if ref["applied"]:
        assert ref["sigma_ms"] <= 5.0
        assert abs(float(np.mean(final.mocap_frame(stamps[ok]) - true_frame)) / rep["mocap"]["rate_hz"] * 1e3) < 3.0
    else:
        assert rep["clock"]["final"]["refinement_ns"] == 0.0
        assert "warning" in err and "refinement" in err and "not applied" in err
