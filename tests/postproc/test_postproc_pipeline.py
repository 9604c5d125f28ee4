"""``kinlab postproc`` end to end on small synthetic sessions (own generator, not the virtual lab),
and its bad-input cases through the CLI."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from postproc_helpers import run_cli
from postproc_synth import make_session, true_joints_at

from capture.sessionreader import SessionReader
from postproc.clock import ClockFit


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    d = tmp_path_factory.mktemp("syn") / "S1_M01_T1"
    truth = make_session(d, np.random.default_rng(11), duration_s=5.0, min_latency_ms=1.8, drift_ppm=-40.0)
    return d, truth


def _copy(session: tuple[Path, dict], tmp_path: Path) -> Path:
    dst = tmp_path / session[0].name
    shutil.copytree(session[0], dst)
    for p in ("groundtruth.mcap", "subject.yaml", "report"):
        q = dst / p
        if q.is_dir():
            shutil.rmtree(q)
        elif q.exists():
            q.unlink()
    return dst


def test_postproc_end_to_end(session: tuple[Path, dict], tmp_path: Path) -> None:
    d = _copy(session, tmp_path)
    truth = session[1]
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml"), "--json"])
    assert code == 0, err
    rep = json.loads(out)
    fit = ClockFit.from_dict(rep["clock"]["final"])
    assert rep["clock"]["base"] == "lower-envelope" and rep["clock"]["box_anchored"] is None
    frames = np.arange(1, 1000)
    err_ms = np.abs(fit.host_ns(frames) - truth["host_true"][frames - 1]).max() / 1e6
    assert err_ms < 1.5, rep["refinement"]  # 5 s of toy motion: bootstrap σ ≈ 0.5 ms
    assert abs(fit.drift_ppm - truth["drift_ppm"]) < 1.0
    ff = ClockFit.from_dict(rep["clock"]["first_frame"])
    assert np.abs(ff.host_ns(frames) - truth["host_true"][frames - 1]).max() / 1e6 > err_ms
    assert rep["refinement"]["applied"]  # applied only when its bootstrap σ < 2 ms
    # joints at Kinect times vs the generator's truth
    J, st = [], []
    with SessionReader(d, name="groundtruth.mcap") as r:
        for m in r.iter_messages(["/groundtruth/joints"]):
            J.append(np.stack([m.msg.x, m.msg.y, m.msg.z], axis=1))
            st.append(m.msg.stamp_ns)
            assert list(m.msg.names)[:2] == ["H", "N"] and m.msg.frame_id == "kinect_color_optical_frame"
        tops = r.topics
    J = np.array(J) * 1000.0
    e = np.linalg.norm(J - true_joints_at(truth, np.array(st)), axis=2)
    assert np.sqrt(np.nanmean(e**2)) < 2.0
    assert {"/groundtruth/markers", "/groundtruth/joints", "/groundtruth/joints_viz"} <= set(tops)
    assert tops["/groundtruth/joints_viz"].typename == "visualization_msgs/msg/MarkerArray"
    assert tops["/groundtruth/markers"].count == truth["host_true"].size
    assert (d / "report" / "quality.json").exists() and (d / "report" / "marker_availability.png").stat().st_size > 1000
    import yaml

    subj = yaml.safe_load((d / "subject.yaml").read_text())
    assert subj["subject"] == "SYN" and abs(subj["depth_suppression"]["RK"]["value"] - 50.0) < 0.5
    # a second run refuses to replace the result unless told
    code, _, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml")])
    assert code == 2 and "--force" in err


def test_no_sync_events(tmp_path: Path) -> None:
    d = tmp_path / "nosync"
    make_session(d, np.random.default_rng(3), duration_s=1.0, sync=False)
    code, _, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml"), "--no-refine"])
    assert code == 2 and "no MOCAP frame sync events" in err and "capture.mcap" in err


def test_mocap_shorter_than_kinect_warns_and_flags(tmp_path: Path) -> None:
    d = tmp_path / "short"
    make_session(d, np.random.default_rng(4), duration_s=2.0, mocap_extra_s=-0.8)
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml"), "--json"])
    assert code == 0, err
    assert "shorter than the Kinect trial" in err and "mocap.c3d" in err
    rep = json.loads(out)
    assert (
        rep["kinect"]["outside_mocap"] > 0
        and rep["kinect"]["joint_flags"]["missing"] >= 14 * rep["kinect"]["outside_mocap"]
    )


def test_calibration_from_another_board_warns(tmp_path: Path) -> None:
    d = tmp_path / "otherboard"
    make_session(d, np.random.default_rng(5), duration_s=1.0, board_id="board-B")
    code, _, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml"), "--no-refine"])
    assert code == 0, err
    assert "warning" in err and "board-B" in err and "board-A" in err


def test_marker_set_without_joint_markers(session: tuple[Path, dict], tmp_path: Path) -> None:
    from postproc.markers import MarkerData
    from postproc.mocapfile import read_mocap, write_mocap

    d = _copy(session, tmp_path)
    m = read_mocap(d / "mocap.c3d")
    labels = tuple("RKNEX" if n == "RKNEM" else n for n in m.labels)
    (d / "mocap.c3d").unlink()
    write_mocap(MarkerData(m.positions, labels, m.rate_hz, m.first_frame), d / "mocap.trc")
    code, _, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml")])
    assert code == 2 and "RKNEM" in err and "mocap.trc" in err


def test_absurd_clock_fit(session: tuple[Path, dict], tmp_path: Path) -> None:
    """A MOCAP file at the wrong rate for the capture's sync events: the fit is refused."""
    from postproc.markers import MarkerData
    from postproc.mocapfile import read_mocap, write_mocap

    d = _copy(session, tmp_path)
    m = read_mocap(d / "mocap.c3d")
    (d / "mocap.c3d").unlink()
    write_mocap(MarkerData(m.positions, m.labels, 60.0, m.first_frame), d / "mocap.c3d")
    code, _, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml")])
    assert code == 2 and "ppm" in err and "capture.mcap" in err


def test_missing_calibration_and_mocap(session: tuple[Path, dict], tmp_path: Path) -> None:
    d = _copy(session, tmp_path)
    code, _, err = run_cli(["postproc", str(d), "--calibration", str(d / "nope.yaml")])
    assert code == 2 and "nope.yaml" in err and "not found" in err
    (d / "mocap.c3d").unlink()
    code, _, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml")])
    assert code == 2 and "--mocap" in err


def test_calibration_from_another_day_warns(session: tuple[Path, dict], tmp_path: Path) -> None:
    import yaml

    d = _copy(session, tmp_path)
    doc = yaml.safe_load((d / "calibration.yaml").read_text())
    doc["date"] = "2026-11-02T09:00:00+00:00"
    (d / "calibration.yaml").write_text(yaml.safe_dump(doc))
    code, _, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml"), "--no-refine"])
    assert code == 0, err
    assert "warning" in err and "2026-11-02" in err and "2026-12-12" in err


def test_static_subject_refinement_not_applied(tmp_path: Path) -> None:
    """No motion, no timing signal: the refinement must say so and leave the clock alone."""
    d = tmp_path / "static"
    make_session(d, np.random.default_rng(6), duration_s=2.0, static=True)
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml"), "--json"])
    assert code == 0, err
    rep = json.loads(out)
    assert not rep["refinement"]["applied"] and rep["clock"]["final"]["refinement_ns"] == 0.0
    assert "refinement" in err and "warning" in err
