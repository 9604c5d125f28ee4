"""Issue 15: the Kinect stamp latency measured on a moving board (sync gesture / board run) in the virtual lab,
recorded through the real recorder with the MOCAP link; its bad inputs through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibration.errors import InputError
from calibration.latency import KinectLatency
from tests.calibration.conftest import run_cli

DEV = {"device_serial": "TEST-KINECT-15", "host": "test-host-15"}


def _true_latency_ms(session: Path) -> float:
    """Median (whole-recording envelope stamp − true exposure) over the depth frames: what the latency means."""
    from capture.clockmap import fit_device_clock
    from capture.sessionreader import SessionReader

    tr = json.loads((session / "truth" / "calibration_truth.json").read_text())
    expo = np.array(tr["kinect_exposure_host_ns"], float)
    with SessionReader(session) as r:
        st = [s for s in r.frame_stamps() if s.stream == "depth"]
    fit = fit_device_clock([s.device_timestamp_us for s in st], [s.host_receive_ns for s in st])
    return float(np.median(fit.stamp_ns([s.device_timestamp_us for s in st]) - expo[[s.frame_index for s in st]]) / 1e6)


def _ideal_calibration(session: Path, out: Path) -> Path:
    from calibration.camera import CameraModel, camera_info_dict

    tr = json.loads((session / "truth" / "calibration_truth.json").read_text())
    i = tr["intrinsics"]
    K = np.array([[i["fx"], 0, i["cx"]], [0, i["fy"], i["cy"]], [0, 0, 1.0]])
    cam = CameraModel.from_arrays(K, np.array(i["dist"]), i["width"], i["height"])
    out.write_text(
        yaml.safe_dump(
            {**camera_info_dict(cam), "kinlab_calibration": 1, "T_world_camera": {"matrix": tr["T_world_camera"]}}
        )
    )
    return out


def _record(world, out: Path, link: bool) -> Path:
    from capture.devices.sim import SimDevice, SimMocapLink
    from capture.simsession import _record as record

    out.mkdir(parents=True)
    dev = SimDevice(world, label="sim:test")
    record(
        dev,
        out,
        SimMocapLink(world, dev) if link else None,
        background_s=0.0,
        session={"motion": "test"},
        compression="zstd",
        status=False,
    )
    world.write_mocap(out / "mocap.trc", "trc")
    world.write_truth(out / "truth")
    world.write_board_yaml(out / "board.yaml")
    return out


@pytest.fixture(scope="module")
def gesture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from capture.simsession import simulate_gesture

    d = tmp_path_factory.mktemp("gest") / "sync"
    simulate_gesture(d, seed=15, seconds=2.0, status=False, world_options=DEV)
    _ideal_calibration(d, d.parent / "calibration.yaml")
    return d


def test_same_device_and_host_same_latency_across_runs() -> None:
    from labsim.calibscene import CalibrationWorld
    from labsim.kinect import device_host_timing
    from labsim.world import TrialWorld

    a = TrialWorld("S1", "M02", seed=1, seconds=0.2, **DEV).kinect_clock
    b = TrialWorld("S3", "M15", seed=2, trial=2, seconds=0.2, **DEV).kinect_clock
    c = CalibrationWorld("gesture", seed=9, gesture_s=1.0, **DEV).kinect_clock
    d = TrialWorld("S1", "M02", seed=1, seconds=0.2, device_serial="OTHER-KINECT", host=DEV["host"]).kinect_clock
    assert (a.latency_min_ns, a.latency_extra_ns, a.drift_ppm) == (b.latency_min_ns, b.latency_extra_ns, b.drift_ppm)
    assert (c.latency_min_ns, c.drift_ppm) == (a.latency_min_ns, a.drift_ppm)
    assert a.device_offset_us != b.device_offset_us  # the offset is a power-up's, not the device's
    assert d.latency_min_ns != a.latency_min_ns
    drift, lat, extra = device_host_timing(DEV["device_serial"], DEV["host"])
    assert 10e6 <= lat <= 18e6 and 1e6 <= extra <= 4e6 and abs(drift) <= 30


def test_gesture_latency_against_the_truth_through_the_cli(gesture: Path) -> None:
    """``kinlab calibrate latency`` on a 2 s sync gesture: within 1 ms of the truth, σ below 1 ms, the device
    and host recorded; a second run never overwrites latency.yaml."""
    out = gesture.parent / "latency.yaml"
    args = [
        "calibrate",
        "latency",
        str(gesture),
        "--calibration",
        str(gesture.parent / "calibration.yaml"),
        "--board",
        str(gesture / "board.yaml"),
        "-o",
        str(out),
    ]
    code, so, err = run_cli(args)
    assert code == 0, err
    lat = KinectLatency.from_dict(yaml.safe_load(out.read_text())["kinect_latency"])
    truth = _true_latency_ms(gesture)
    assert lat.determined and lat.method == "sync-gesture" and "wrote" in so, lat.reason
    assert abs(lat.value_ms - truth) < 1.0, (lat, truth)
    assert 0 < lat.sigma_ms < 1.0 and lat.n_frames >= 40
    assert (lat.device_serial, lat.host, lat.clock) == (DEV["device_serial"], DEV["host"], "box-anchored")
    code, so, err = run_cli(args)
    assert code == 2 and "already exists" in err


def test_cli_board_that_never_moves_is_not_determined(tmp_path: Path) -> None:
    from labsim.calibscene import CalibrationWorld

    d = _record(CalibrationWorld("extrinsics", seed=4, placements=1, hold_s=0.5, **DEV), tmp_path / "still", link=True)
    cal = _ideal_calibration(d, tmp_path / "calibration.yaml")
    out = tmp_path / "latency.yaml"
    code, so, err = run_cli(
        ["calibrate", "latency", str(d), "--calibration", str(cal), "--board", str(d / "board.yaml"), "-o", str(out)]
    )
    assert code == 2 and "not determined: the board moves" in err and "nothing written" in err, err
    assert not out.exists() and "Traceback" not in err


@pytest.fixture(scope="module")
def nolink(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    from labsim.calibscene import CalibrationWorld

    t = tmp_path_factory.mktemp("nolink")
    d = _record(CalibrationWorld("gesture", seed=5, gesture_s=1.0, **DEV), t / "nolink", link=False)
    return d, _ideal_calibration(d, t / "calibration.yaml")


def test_cli_session_without_the_mocap_link(nolink: tuple[Path, Path], tmp_path: Path) -> None:
    d, cal = nolink
    code, so, err = run_cli(
        [
            "calibrate",
            "latency",
            str(d),
            "--calibration",
            str(cal),
            "--board",
            str(d / "board.yaml"),
            "-o",
            str(tmp_path / "l.yaml"),
        ]
    )
    assert code == 2 and "MOCAP frame sync events" in err and "--mocap" in err


def test_extrinsics_without_the_link_records_not_determined(nolink: tuple[Path, Path]) -> None:
    """A board run recorded without the MOCAP link: the calibration.yaml block says so and holds no value."""
    from types import SimpleNamespace

    from calibration.board import load_board
    from calibration.calibfile import load_calibration
    from calibration.inputs import open_frames
    from calibration.latency import latency_into, session_latency

    d, cal_yaml = nolink
    cal = load_calibration(cal_yaml)
    res = SimpleNamespace(camera=cal.camera, fit=SimpleNamespace(R=cal.R_world_camera, t=cal.t_world_camera_mm))
    lat = session_latency(open_frames([d]), res, load_board(d / "board.yaml"), None)
    doc = latency_into(lat, {"warnings": []})
    assert doc["kinect_latency"]["value_ms"] is None and "sync events" in doc["kinect_latency"]["reason"]
    assert doc["kinect_latency"]["device_serial"] == DEV["device_serial"]
    assert any("not determined" in w for w in doc["warnings"])


def test_latency_record_round_trip_and_bad_blocks() -> None:
    a = KinectLatency(12.5, 0.2, "S", "H", "calibration-board", 57, "", 0.05, (12.4, 12.6), "box-anchored", "x")
    assert KinectLatency.from_dict(a.to_dict()) == a
    none = KinectLatency(None, None, "S", "H", "calibration-board", 0, "not determined: still")
    assert KinectLatency.from_dict(none.to_dict()) == none and not none.determined
    with pytest.raises(InputError, match="lacks 'host'"):
        KinectLatency.from_dict({k: v for k, v in a.to_dict().items() if k != "host"}, "c.yaml")
    with pytest.raises(InputError, match="without a positive sigma_ms"):
        KinectLatency.from_dict({**a.to_dict(), "sigma_ms": None}, "c.yaml")
