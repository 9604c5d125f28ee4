"""Issue 15 in post-processing: the calibration's Kinect latency applied, the trial's refinement as a check,
and the bad inputs (no latency in an older calibration.yaml, a latency of another device, not determined)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from postproc_helpers import run_cli
from postproc_synth import make_session

from postproc.groundtruth import Options
from postproc.latency import AGREE_K, reconcile, restamp
from postproc.refine import Refinement


def _lat(value=12.0, sigma=0.2, serial="DEV-1", host="syn-host", clock="box-anchored"):
    from calibration.latency import KinectLatency

    return KinectLatency(value, sigma, serial, host, "calibration-board", 60, clock=clock)


def _ref(offset_ms: float, sigma_ms: float) -> Refinement:
    z = np.zeros(3)
    return Refinement(
        offset_ms * 1e6,
        sigma_ms * 1e6,
        200,
        2000,
        1.0,
        0.5,
        z,
        z,
        False,
        0.5e6,
        (offset_ms * 1e6, offset_ms * 1e6),
        offset_ms * 1e6,
        10,
    )


def _decide(lat, ref, ok=True, notes=()):
    warns, infos = [], []
    d = reconcile(lat, ref, ok, list(notes), Options(), "cap.mcap", "box-anchored", warns.append, infos.append)
    return d, warns, infos


def test_agreeing_well_determined_trial_refines_the_calibration() -> None:
    d, warns, _ = _decide(_lat(12.0, 0.2), _ref(12.5, 1.0))
    assert not warns and d.source == "calibration+trial"
    w1, w2 = 1 / 0.2**2, 1 / 1.0**2
    assert d.offset_ns / 1e6 == pytest.approx((w1 * 12.0 + w2 * 12.5) / (w1 + w2))
    assert d.sigma_ns / 1e6 == pytest.approx((w1 + w2) ** -0.5) and d.sigma_ns / 1e6 < 0.2


def test_disagreeing_trial_is_reported_and_the_calibration_kept() -> None:
    comb = np.hypot(0.2, 1.0)
    d, warns, _ = _decide(_lat(12.0, 0.2), _ref(12.0 + AGREE_K * comb + 0.5, 1.0))
    assert d.source == "calibration" and d.offset_ns == 12.0e6
    assert len(warns) == 1 and "disagrees with the calibration's 12.00" in warns[0] and "trust it" in warns[0]
    assert d.report["verdict"].startswith("disagrees")


def test_undetermined_trial_check_is_noted_not_dropped() -> None:
    d, warns, infos = _decide(_lat(12.0, 0.2), _ref(40.0, 60.0), ok=False, notes=["not determined (σ 60 ms)"])
    assert d.offset_ns == 12.0e6 and not warns
    assert len(infos) == 1 and "not determined" in infos[0] and "12.00 ± 0.20 ms is applied" in infos[0]
    assert d.report["trial"]["determined"] is False


def test_uncertain_agreeing_trial_leaves_the_calibration() -> None:
    d, warns, _ = _decide(_lat(12.0, 0.2), _ref(13.0, 3.0))  # σ above the 2 ms refine_warn_sigma_ms
    assert d.offset_ns == 12.0e6 and not warns and "less certain" in d.report["verdict"]


def test_without_a_latency_the_trial_estimate_is_used_behind_its_gate() -> None:
    d, warns, _ = _decide(None, _ref(15.0, 1.0))
    assert d.source == "trial" and d.offset_ns == 15.0e6
    d, warns, _ = _decide(None, _ref(15.0, 9.0), ok=False, notes=["refinement not determined"])
    assert d.source == "none" and d.offset_ns == 0.0 and warns == ["refinement not determined"]


def test_envelope_base_warns_about_the_link_latency() -> None:
    warns: list[str] = []
    reconcile(_lat(), _ref(12.0, 1.0), True, [], Options(), "cap.mcap", "lower-envelope", warns.append, warns.append)
    assert any("lower envelope" in w and "sync box" in w for w in warns)


def test_restamp_follows_the_device_drift() -> None:
    """A device crystal 30 ppm slow over 90 s: the recorder's running minimum falls behind by ~2.7 ms, the
    whole-recording envelope stays within the jitter of the true latency."""
    from capture.clockmap import ClockMap

    rng = np.random.default_rng(3)
    n = 2700
    expo = 1.77e18 + np.arange(n) * 1e9 / 30.0
    dev_us = (np.arange(n) * 1e6 / 30.0 * (1 - 30e-6)).astype(np.int64) + 5_000_000
    rx = (expo + 14e6 + rng.exponential(2e6, n)).astype(np.int64)
    cm = ClockMap()
    rec = np.array([cm.update(int(d), int(h)) for d, h in zip(dev_us, rx)], dtype=np.int64)
    st = [("depth", i + 1, int(dev_us[i]), int(rx[i])) for i in range(n)]
    new, info = restamp(np.arange(1, n + 1), rec, st, "cap.mcap")
    lat_new = (new - expo) / 1e6
    lat_rec = (rec - expo) / 1e6
    assert lat_new.max() - lat_new.min() < 0.3 and abs(np.median(lat_new) - 14.0) < 0.3
    assert lat_rec.max() - lat_rec.min() > 2.0  # the running minimum drifts away
    assert info["drift_ppm"] == pytest.approx(-30.0, abs=0.5)
    # without frame stamps the recorder's are kept, and the report says so
    same, info2 = restamp(np.arange(1, n + 1), rec, [], "cap.mcap")
    assert np.array_equal(same, rec) and "recorder" in info2["method"]


@pytest.fixture(scope="module")
def syn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("lat") / "S1_M01_T1"
    make_session(d, np.random.default_rng(21), duration_s=4.0, device_serial="DEV-1")
    return d


def _with_latency(src: Path, tmp: Path, block: dict | None) -> tuple[Path, Path]:
    d = tmp / src.name
    shutil.copytree(src, d)
    cal = yaml.safe_load((d / "calibration.yaml").read_text())
    if block is not None:
        cal["kinect_latency"] = block
    (d / "calibration.yaml").write_text(yaml.safe_dump(cal))
    return d, d / "calibration.yaml"


BLOCK = {
    "value_ms": 1.0,
    "sigma_ms": 0.2,
    "device_serial": "DEV-1",
    "host": "syn-host",
    "method": "calibration-board",
    "n_frames": 60,
    "reason": "",
    "clock": "lower-envelope",
}


def test_cli_calibration_latency_is_applied(syn: Path, tmp_path: Path) -> None:
    d, cal = _with_latency(syn, tmp_path, BLOCK)
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(cal), "--json"])
    assert code == 0, err
    rep = json.loads(out)
    assert rep["latency"]["source"] in ("calibration", "calibration+trial")
    assert rep["latency"]["chosen"]["device_serial"] == "DEV-1"
    assert rep["refinement"]["applied"]
    q = json.loads((d / "report" / "quality.json").read_text())
    assert q["latency"]["calibration_ms"] == 1.0 and "joint_availability" in q


def test_cli_older_calibration_without_latency_falls_back_with_a_warning(syn: Path, tmp_path: Path) -> None:
    d, cal = _with_latency(syn, tmp_path, None)
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(cal), "--json", "--no-refine"])
    assert code == 0, err
    assert "has no Kinect latency (an older calibration.yaml)" in err and str(cal) in err
    rep = json.loads(out)
    assert rep["latency"]["source"] == "none" and rep["latency"]["chosen"]["source"] is None


def test_cli_latency_of_another_device_is_not_applied_and_named(syn: Path, tmp_path: Path) -> None:
    d, cal = _with_latency(syn, tmp_path, {**BLOCK, "device_serial": "DEV-OTHER"})
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(cal), "--json", "--no-refine"])
    assert code == 0, err
    assert "measured on device DEV-OTHER" in err and "recorded with device DEV-1" in err
    assert json.loads(out)["latency"]["source"] == "none"


def test_cli_undetermined_latency_writes_no_value_and_falls_back(syn: Path, tmp_path: Path) -> None:
    d, cal = _with_latency(
        syn,
        tmp_path,
        {**BLOCK, "value_ms": None, "sigma_ms": None, "reason": "not determined: the board moves in 0 Kinect frames"},
    )
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(cal), "--json", "--no-refine"])
    assert code == 0, err
    assert "was not determined at calibration (not determined: the board moves in 0" in err


def test_cli_malformed_latency_block_is_an_error(syn: Path, tmp_path: Path) -> None:
    d, cal = _with_latency(syn, tmp_path, {**BLOCK, "value_ms": "fast"})
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(cal), "--no-refine"])
    assert code == 2 and "kinect_latency.value_ms must be a number or null" in err and str(cal) in err
    assert "Traceback" not in err


def test_cli_missing_latency_file_is_an_error(syn: Path, tmp_path: Path) -> None:
    d, cal = _with_latency(syn, tmp_path, BLOCK)
    code, out, err = run_cli(
        ["postproc", str(d), "--calibration", str(cal), "--latency", str(tmp_path / "nope.yaml"), "--no-refine"]
    )
    assert code == 2 and "nope.yaml not found" in err and "kinlab calibrate latency" in err
