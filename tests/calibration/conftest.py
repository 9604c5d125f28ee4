"""Fixtures of the calibration tests: the Bouguet images, virtual-lab runs written as plain files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1] / "data" / "calibration"


@pytest.fixture(scope="session")
def bouguet_dir(test_data) -> Path:
    return test_data / "chessboard" / "bouguet"


@pytest.fixture(scope="session")
def bouguet_board() -> Path:
    return DATA / "bouguet_9x6_30mm.yaml"


def write_pngs(frames, folder: Path) -> list[Path]:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for f in frames:
        p = folder / f"{f.frame_index:05d}.png"
        cv2.imwrite(str(p), np.ascontiguousarray(f.rgb[:, :, ::-1]))
        out.append(p)
    return out


def run_cli(args: list[str]) -> tuple[int, str, str]:
    """Run ``kinlab`` in-process; returns (exit code, stdout, stderr)."""
    import contextlib
    import io

    from kinlab.__main__ import main

    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="session")
def lab(tmp_path_factory):
    """One virtual-lab intrinsics run (PNG folder), calibrated once; shared by the tests.

    Returns a dict with the folder, the board YAML, the intrinsics.yaml path and the worlds' optics.
    """
    from labsim.calibscene import CalibrationWorld

    d = tmp_path_factory.mktemp("lab")
    wi = CalibrationWorld("intrinsics", seed=11, views=18, hold_frames=2, move_frames=3)
    wi.write_board_yaml(d / "board.yaml")
    write_pngs(wi.kinect_frames(), d / "intr")
    code, out, err = run_cli(
        ["calibrate", "intrinsics", d / "intr", "--sequence", "--board", d / "board.yaml", "-o", d / "intrinsics.yaml"]
    )
    assert code == 0, err
    return {
        "dir": d,
        "board": d / "board.yaml",
        "intrinsics": d / "intrinsics.yaml",
        "optics": wi.optics,
        "intr_frames": d / "intr",
    }
