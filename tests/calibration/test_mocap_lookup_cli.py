"""``kinlab calibrate extrinsics`` on a session holding both mocap.trc and mocap.c3d: refused, not guessed."""

from __future__ import annotations

from tests.calibration.conftest import run_cli


def test_extrinsics_session_with_both_exports_is_refused(lab, tmp_path):
    s = tmp_path / "s"
    code, _, err = run_cli(["record", s, "--device", "pattern", "--seconds", "0.2", "--background", "0"])
    assert code == 0, err
    for n in ("mocap.trc", "mocap.c3d"):
        (s / n).write_bytes(b"not read: the lookup refuses first")
    code, _, err = run_cli(
        [
            "calibrate",
            "extrinsics",
            s,
            "--board",
            lab["board"],
            "--intrinsics",
            lab["intrinsics"],
            "-o",
            tmp_path / "c.yaml",
        ]
    )
    assert code == 2 and err.startswith("kinlab: error: ") and "Traceback" not in err, err
    assert "both mocap.trc and mocap.c3d" in err and "--mocap" in err
    assert not (tmp_path / "c.yaml").exists() and not (s / "calibration.mcap").exists()
