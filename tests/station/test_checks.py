"""Pre-trial checks through `kinlab check`: each check passing and failing (sim device, pattern device
with fault injection, the real OpenNI2 runtime, the virtual sync box on a pseudo-terminal)."""

from __future__ import annotations

import datetime as _dt
import json

import pytest
from station_helpers import run_cli, run_sub, write_calibration, write_protocol

from labsim.mocapclock import MocapClock
from labsim.syncbox import PtySyncBox
from station.checks import CheckResult


def _check(capsys, proto, *extra):
    code, out, err = run_cli(["check", proto, "--json", *extra], capsys)
    assert "Traceback" not in err
    d = json.loads(out)
    return code, {r["name"]: r for r in d["checks"]}


def test_all_checks_pass_against_the_sim_device_and_the_virtual_sync_box(tmp_path, capsys):
    (tmp_path / "S1.yaml").write_text("name: S1\nsex: male\nheight_m: 1.78\n")
    write_calibration(tmp_path / "calib" / "calibration.yaml")
    with PtySyncBox(MocapClock(rate_hz=200.0)) as box:
        p = write_protocol(
            tmp_path / "p.yaml", mocap=f"serial:{box.port}", subject_file="S1.yaml", calibration="calib", disk_trials=1
        )
        code, rows = _check(capsys, p, "--window", "0.5")
        assert box.trigger_ns is not None and "STOP" in box.received  # the test trigger was sent and stopped
    assert code == 0, rows
    assert all(r["status"] == "pass" for r in rows.values()), rows
    assert 27 <= rows["sensor"]["value"] <= 33 and "virtual clock" in rows["sensor"]["detail"]
    assert 180 <= rows["mocap"]["value"] <= 220
    assert rows["calibration"]["detail"].endswith("today")
    # the table form
    code, out, _ = run_cli(["check", p, "--fast"], capsys)
    assert code == 0 and "all checks passed" in out and "calibration" in out


def test_sensor_absent_fails_with_what_to_do(tmp_path):
    p = write_protocol(tmp_path / "p.yaml", device="openni")  # no Kinect on this machine
    r = run_sub(["check", p, "--json", "--timeout", "2"])
    assert r.returncode == 1, r.stderr
    rows = {x["name"]: x for x in json.loads(r.stdout)["checks"]}
    assert rows["sensor"]["status"] == "fail" and "no" in rows["sensor"]["detail"].lower()
    assert "plug the sensor in" in rows["sensor"]["fix"]
    assert rows["registration"]["status"] == "fail"


def test_sensor_not_streaming_fails(tmp_path, capsys):
    p = write_protocol(tmp_path / "p.yaml", device="pattern:stall_after=1")
    code, rows = _check(capsys, p, "--timeout", "1.5")
    assert code == 1 and rows["sensor"]["status"] == "fail"
    assert "does not stream" in rows["sensor"]["detail"] and "replug" in rows["sensor"]["fix"]


def test_sensor_below_nominal_rate_fails(tmp_path, capsys):
    p = write_protocol(tmp_path / "p.yaml", device="pattern:fps=15")
    code, rows = _check(capsys, p, "--window", "0.8")
    assert code == 1 and rows["sensor"]["status"] == "fail"
    assert 13 <= rows["sensor"]["value"] <= 17 and "nominal 30" in rows["sensor"]["detail"]
    assert rows["registration"]["status"] == "pass"  # the pattern device registers depth to colour


def test_registration_of_a_playback_file_fails(tmp_path, test_data):
    oni = test_data / "oni" / "kinect_room_12frames.oni"  # carried (tests/data/SOURCES.md)
    p = write_protocol(tmp_path / "p.yaml", device=f"openni:{oni}")
    r = run_sub(["check", p, "--json", "--window", "0.2"])
    rows = {x["name"]: x for x in json.loads(r.stdout)["checks"]}
    assert r.returncode == 1, r.stderr
    assert rows["sensor"]["status"] == "pass", rows["sensor"]  # the real runtime plays it at 30 fps
    assert rows["registration"]["status"] == "fail" and "unsupported" in rows["registration"]["detail"]
    # the same protocol with registration: any passes that row
    write_protocol(tmp_path / "p.yaml", device=f"openni:{oni}", registration="any")
    r = run_sub(["check", p, "--json", "--window", "0.2"])
    rows = {x["name"]: x for x in json.loads(r.stdout)["checks"]}
    assert rows["registration"]["status"] == "pass"


@pytest.mark.parametrize("case", ["silent", "rate", "absent"])
def test_mocap_link_failures(tmp_path, capsys, case):
    if case == "absent":
        p = write_protocol(tmp_path / "p.yaml", device="pattern", mocap=f"serial:{tmp_path}/ttyUSB9")
        code, rows = _check(capsys, p, "--window", "0.2")
        r = rows["mocap"]
        assert "cannot open serial port" in r["detail"] and "sync box" in r["fix"]
    else:
        # silent: the box answers HELLO and acks the trigger, but the MOCAP system never starts
        clock = MocapClock(start_latency_ns=10**13) if case == "silent" else MocapClock(rate_hz=100.0)
        with PtySyncBox(clock) as box:
            p = write_protocol(tmp_path / "p.yaml", device="pattern", mocap=f"serial:{box.port}")
            code, rows = _check(capsys, p, "--window", "0.2")
        r = rows["mocap"]
        if case == "silent":
            assert "reported 0 MOCAP frames" in r["detail"] and "not running or not armed" in r["fix"]
        else:
            assert 90 <= r["value"] <= 110 and "expects 200 Hz" in r["detail"]
    assert code == 1 and r["status"] == "fail"


def test_disk_fails_when_too_few_trials_fit(tmp_path, capsys):
    p = write_protocol(tmp_path / "p.yaml", disk_trials=10**9)
    code, rows = _check(capsys, p, "--fast")
    assert code == 1 and rows["disk"]["status"] == "fail"
    assert "nominal estimate" in rows["disk"]["detail"] and "free at least" in rows["disk"]["fix"]


def test_calibration_today_old_missing_and_damaged(tmp_path, capsys):
    write_calibration(tmp_path / "old.yaml", _dt.datetime.now(_dt.timezone.utc) - _dt.timedelta(days=3))
    (tmp_path / "bad.yaml").write_text("image_width: 640\n")
    want = {
        "old.yaml": ("warn", "3 day(s) old"),
        "none.yaml": ("fail", "not found"),
        "bad.yaml": ("fail", "calibration"),
    }
    for name, (status, text) in want.items():
        p = write_protocol(tmp_path / "p.yaml", calibration=name)
        code, rows = _check(capsys, p, "--fast")
        assert rows["calibration"]["status"] == status and text in rows["calibration"]["detail"], rows
        assert code == (1 if status == "fail" else 0)
    p = write_protocol(tmp_path / "p.yaml")
    _, rows = _check(capsys, p, "--fast")
    assert rows["calibration"]["status"] == "warn" and "no calibration" in rows["calibration"]["detail"]


def test_subject_file_missing_or_not_a_mapping(tmp_path, capsys):
    p = write_protocol(tmp_path / "p.yaml", subject_file="S1.yaml")
    code, rows = _check(capsys, p, "--fast")
    assert code == 1 and rows["subject"]["status"] == "fail" and "not found" in rows["subject"]["detail"]
    (tmp_path / "S1.yaml").write_text("- just a list\n")
    code, rows = _check(capsys, p, "--fast")
    assert code == 1 and "not a YAML mapping" in rows["subject"]["detail"]
    (tmp_path / "S1.yaml").write_text("name: S1\nheight_m: 1.8\n")
    code, rows = _check(capsys, p, "--fast")
    assert code == 0 and rows["subject"]["status"] == "pass"


def test_output_that_is_a_file_fails(tmp_path, capsys):
    (tmp_path / "out").write_text("x")
    p = write_protocol(tmp_path / "p.yaml")
    code, rows = _check(capsys, p, "--fast")
    assert code == 1 and rows["output"]["status"] == "fail"


def test_bad_check_arguments(tmp_path, capsys):
    p = write_protocol(tmp_path / "p.yaml")
    code, _, err = run_cli(["check", p, "--window", "0"], capsys)
    assert code == 2 and "--window" in err


def test_check_result_round_trip():
    r = CheckResult("disk", "fail", "1 GB free", "free space", 3.0)
    assert CheckResult.from_dict(r.to_dict()) == r


def test_checks_and_takes_back_to_back_on_one_virtual_sync_box(tmp_path, capsys):
    """The station checks the link, then records take after take on the same box: each START begins a
    new MOCAP take numbered from frame 1 with the start latency (labsim.syncbox)."""
    from capture.mocaplink import open_mocap_link

    with PtySyncBox(MocapClock(rate_hz=200.0, start_latency_ns=30_000_000)) as box:
        p = write_protocol(tmp_path / "p.yaml", device="pattern", mocap=f"serial:{box.port}")
        for _ in range(2):
            code, rows = _check(capsys, p, "--fast")
            assert rows["output"]["status"] == "pass"
            link = open_mocap_link(f"serial:{box.port}")
            link.open()
            t0 = link.trigger().host_time_ns
            frames = []
            while len(frames) < 5:
                frames += [e for e in link.poll() if e.kind == "frame"]
            link.stop()
            link.close()
            assert frames[0].mocap_frame == 1 and 0.02 < (frames[0].host_time_ns - t0) / 1e9 < 0.5
