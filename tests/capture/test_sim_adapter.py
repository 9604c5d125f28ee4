"""The virtual lab recorded through the real recorder: capture.devices.sim + capture.simsession."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from capture import topics
from capture.sessionreader import SessionReader

REPO = Path(__file__).resolve().parents[2]


def kinlab(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "kinlab", *map(str, args)], capture_output=True, text=True, cwd=cwd or REPO, timeout=600
    )


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "S2_M05_T1"
    r = kinlab(
        "sim",
        "trial",
        out,
        "--subject",
        "S2",
        "--motion",
        "M5",
        "--seconds",
        "1.0",
        "--background",
        "0.4",
        "--seed",
        "3",
        "--mocap-format",
        "c3d",
    )
    assert r.returncode == 0, r.stderr
    return out


def test_sim_trial_is_a_30hz_session_without_drops(trial):
    r = kinlab("info", trial, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    text = json.dumps(info)
    assert "drop" in text
    with SessionReader(trial) as s:
        assert s.metadata["session"]["subject"] == "S2" and s.metadata["session"]["motion"] == "M05"
        assert s.drops() == []
        st = s.frame_stamps("depth")
        idx = [x.frame_index for x in st]
        assert idx == list(range(idx[0], idx[0] + len(idx))) and len(idx) >= 30
        dt = np.diff([x.device_timestamp_us for x in st]) / 1e6
        assert abs(1 / np.median(dt) - 30.0) < 0.1
        assert s.topics[topics.COLOR].count == s.topics[topics.DEPTH].count
        assert s.topics[topics.BG_DEPTH].count >= 12
        sync = s.sync_events()
        assert sync[0].kind == "trigger" and sum(e.kind == "frame" for e in sync) > 150


def test_background_clip_never_shows_the_subject(trial):
    """Background frames are frames the truth marks as outside the trial (no subject)."""
    truth = np.load(trial / "truth" / "kinect_joints.npz")
    in_trial = dict(zip(truth["frame_index"].tolist(), truth["in_trial"].tolist()))
    with SessionReader(trial) as s:
        bg = [f.sequence for f in s.iter_frames(topics.BG_DEPTH)]
        assert bg and not any(in_trial[i] for i in bg)


def test_mocap_export_opens_with_the_c3d_library(trial):
    import ezc3d

    c = ezc3d.c3d(str(trial / "mocap.c3d"))
    assert c["parameters"]["POINT"]["RATE"]["value"][0] == pytest.approx(200.0)
    assert c["data"]["points"].shape[1] >= 26


def test_trc_export_parses(tmp_path):
    out = tmp_path / "t"
    r = kinlab("sim", "trial", out, "--seconds", "0.4", "--background", "0", "--seed", "1")
    assert r.returncode == 0, r.stderr
    lines = (out / "mocap.trc").read_text().splitlines()
    assert lines[0].startswith("PathFileType\t4\t(X/Y/Z)")
    header = dict(zip(lines[1].split("\t"), lines[2].split("\t")))
    assert float(header["DataRate"]) == 200.0 and header["Units"] == "mm"


def test_same_seed_same_bytes_other_seed_differs(tmp_path):
    digests = []
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        r = kinlab("sim", "trial", tmp_path / name, "--seconds", "0.3", "--background", "0.2", "--seed", seed)
        assert r.returncode == 0, r.stderr
        digests.append(
            tuple(hashlib.sha256((tmp_path / name / f).read_bytes()).hexdigest() for f in ("capture.mcap", "mocap.trc"))
        )
    assert digests[0] == digests[1]
    assert digests[0][0] != digests[2][0] and digests[0][1] != digests[2][1]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--subject", "S9"], "S9"),
        (["--motion", "M23"], "M23"),
        (["--mocap-format", "xls"], "xls"),
        (["--background", "-1"], "--background"),
        (["--motion", "amc:/nonexistent.asf:/nonexistent.amc"], "/nonexistent.asf"),
    ],
)
def test_bad_sim_input_is_a_clear_error(tmp_path, args, needle):
    r = kinlab("sim", "trial", tmp_path / "x", "--seconds", "0.2", *args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x" / "capture.mcap").exists()


def test_refuses_to_overwrite_a_session(trial):
    r = kinlab("sim", "trial", trial, "--seconds", "0.2")
    assert r.returncode == 2 and "never overwrites" in r.stderr
