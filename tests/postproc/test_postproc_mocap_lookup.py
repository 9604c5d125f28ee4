"""``kinlab postproc`` on a session holding both mocap.trc and mocap.c3d: refused (exit 2), then
run with ``--mocap`` naming one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from postproc_helpers import run_cli
from postproc_synth import make_session

from postproc.mocapfile import read_mocap, write_mocap


def test_both_exports_refused_then_mocap_option_decides(tmp_path: Path) -> None:
    d = tmp_path / "both"
    make_session(d, np.random.default_rng(6), duration_s=1.0)
    write_mocap(read_mocap(d / "mocap.c3d"), d / "mocap.trc")
    cal = str(d / "calibration.yaml")
    code, _, err = run_cli(["postproc", str(d), "--calibration", cal, "--no-refine"])
    assert code == 2 and err.startswith("kinlab: error: ") and "Traceback" not in err
    assert "both mocap.trc and mocap.c3d" in err and "--mocap" in err and str(d) in err
    assert not (d / "groundtruth.mcap").exists()
    code, _, err = run_cli(["postproc", str(d), "--calibration", cal, "--no-refine", "--mocap", str(d / "mocap.trc")])
    assert code == 0, err
    assert (d / "groundtruth.mcap").is_file()
