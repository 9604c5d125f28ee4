"""The tracker against virtual-lab truth (the third oracle): labsim renders, the tracker never sees labsim.

A short trial (S3, M1 raise arms sideways, 1.5 s) is rendered in-process by labsim's
TrialWorld; the tracker gets only depth frames, the background clip, the true camera and bone
lengths from the subject's true joints; it is scored against the true joint centres.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import simlab  # noqa: E402

from tracker import detect as dt  # noqa: E402
from tracker import inputs, metrics, runner  # noqa: E402
from tracker import skeleton as sk  # noqa: E402


@dataclass(frozen=True)
class _Frame:
    sequence: int
    stamp_ns: int
    image: np.ndarray


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    labsim_world = pytest.importorskip("labsim.world")
    d = tmp_path_factory.mktemp("labsim") / "S3_M01_T1"
    w = labsim_world.TrialWorld(subject="S3", motion="M01", trial=1, seed=3, seconds=1.5, background_seconds=0.3)
    frames = [f for f in w.kinect_frames()]
    w.write_truth(d / "truth")
    return d, w, frames


def test_tracks_a_virtual_lab_trial(trial):
    d, w, frames = trial
    from calibration.calibfile import load_calibration

    cal = load_calibration(simlab.calibration_from_truth(d, d / "calib.yaml"))
    dims = sk.BodyDims.from_yaml(simlab.subject_from_truth(d, d / "subject.yaml"))
    fi, J = simlab.truth_joints(d)
    gt = {int(k): J[i] for i, k in enumerate(fi)}
    bg = dt.background_model(np.stack([f.depth for f in frames if f.phase == "background"]))
    inp = inputs.Inputs(d, cal.camera.K, cal.camera.D, dims, bg, gt, len(frames), "truth", "truth")
    trial_frames = [_Frame(f.frame_index, f.host_time_ns, f.depth) for f in frames if f.phase == "trial"]
    res = runner.track(inp, trial_frames, runner.TrackOptions(seed=0))
    s = metrics.score(res.joints, runner.gt_array(inp, res.frames))
    assert s.n_scored > 0.9 * 14 * len(trial_frames)
    assert s.oae < 0.10, s.jae  # the thesis' real-data average is 10.7 cm
    # the head is found and identified in nearly every frame, within the 20 cm rule
    H = res.endpoints[:, 0].copy()
    H[:, 2] += dims.suppression[sk.PT["H"]]
    ok = np.linalg.norm(H - runner.gt_array(inp, res.frames)[:, 0], axis=1) < 0.20
    assert ok.mean() > 0.9
