"""What postproc says about the depth-consistency refinement, and how it reports it (strict JSON).

The verdict (:func:`postproc.groundtruth.refinement_verdict`) is fed real refinements computed by the
estimator (:func:`postproc.refine.refine_from_residuals`) on constructed residual cubes; the short-trial
case runs the real CLI on a virtual-lab trial too short for the halves check.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from postproc_helpers import run_cli
from test_postproc_virtual_lab import virtual_trial
from test_refine_estimator import _cube

from postproc.groundtruth import Options, json_safe, refinement_verdict
from postproc.refine import MIN_HALF_FRAMES, refine_from_residuals


def _strict_loads(text: str) -> object:
    def bad(c: str) -> object:
        raise AssertionError(f"non-finite number {c} in JSON")

    return json.loads(text, parse_constant=bad)


def test_consistent_refinement_is_applied_without_warning(rng: np.random.Generator) -> None:
    r, grid = _cube(rng, 120, np.full(120, -13.0), 4, 8)
    ref = refine_from_residuals(r, grid, rng, n_boot=60)
    apply, warn = refinement_verdict(ref, Options(), "cap.mcap")
    assert apply and warn == [], warn


def test_too_few_frames_say_so(rng: np.random.Generator) -> None:
    F = 2 * MIN_HALF_FRAMES - 8
    r, grid = _cube(rng, F, np.full(F, -5.0), 2, 3)
    ref = refine_from_residuals(r, grid, rng, n_boot=60)
    assert ref.sigma_ns == np.inf
    apply, warn = refinement_verdict(ref, Options(), "cap.mcap")
    assert not apply and len(warn) == 1, warn
    w = warn[0]
    assert w.startswith("cap.mcap: ") and f"only {F} Kinect frames overlap the MOCAP recording" in w, w
    assert f"≥ 2×{MIN_HALF_FRAMES}" in w and "not applied" in w, w
    assert "nan" not in w and "inf" not in w and "hardly moves" not in w, w


def test_missing_depth_only_check_is_named(rng: np.random.Generator) -> None:
    """Only markers on holes: the depth values alone carry no V, so σ has no depth-only part — applied
    (σ is within the gate) but the warning says which check is missing."""
    r, grid = _cube(rng, 120, np.full(120, -13.0), 8, 0)
    ref = refine_from_residuals(r, grid, rng, n_boot=60)
    assert np.isnan(ref.depth_only_offset_ns) and np.isfinite(ref.sigma_ns) and abs(ref.offset_ns / 1e6 - 13.0) < 0.5
    apply, warn = refinement_verdict(ref, Options(), "cap.mcap")
    assert apply and len(warn) == 1, warn
    assert "depth-only check" in warn[0] and "found no minimum; σ lacks that check" in warn[0], warn
    # with the bootstrap switched off σ is inf, not NaN: never applied
    ref0 = refine_from_residuals(r, grid, rng, n_boot=0)
    assert ref0.sigma_ns == np.inf and not refinement_verdict(ref0, Options(), "cap.mcap")[0]


def test_json_safe_makes_strict_json() -> None:
    rep = {
        "refinement": {
            "offset_ms": float("nan"),
            "sigma_ms": float("inf"),
            "halves_ms": [float("nan"), -np.inf],
            "depth_only_ms": np.float64("nan"),
            "sigma_boot_ms": np.float32(1.5),
            "frames": np.int64(12),
            "at_edge": np.bool_(True),
            "grid": np.array([1.0, np.nan]),
        },
        "none": None,
        "s": "x",
    }
    out = json_safe(rep)
    text = json.dumps(out, allow_nan=False)
    back = _strict_loads(text)
    assert back == {
        "refinement": {
            "offset_ms": None,
            "sigma_ms": None,
            "halves_ms": [None, None],
            "depth_only_ms": None,
            "sigma_boot_ms": 1.5,
            "frames": 12,
            "at_edge": True,
            "grid": [1.0, None],
        },
        "none": None,
        "s": "x",
    }
    assert math.isnan(rep["refinement"]["offset_ms"])  # the input is not modified


def test_short_trial_via_cli(tmp_path: Path) -> None:
    """A 0.5 s virtual trial (≈ 13 Kinect frames inside the MOCAP recording): the refinement is undetermined,
    the warning names the frame count, and report/quality.json is strict JSON with null for the σ parts."""
    d, _ = virtual_trial(tmp_path, "M16", 3, 0.5)
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(tmp_path / "calibration.yaml")])
    assert code == 0, err
    assert "Kinect frames overlap the MOCAP recording (the depth-consistency refinement needs" in err, err
    assert "hardly moves" not in err and "nan" not in err, err
    q = _strict_loads((d / "report" / "quality.json").read_text())
    ref = q["refinement"]
    assert ref["frames"] < 2 * MIN_HALF_FRAMES and not ref["applied"], ref
    assert ref["sigma_ms"] is None and ref["halves_ms"] == [None, None], ref
    assert any(f"only {ref['frames']} Kinect frames" in w for w in q["warnings"]), q["warnings"]
    # the --json report on stdout is strict JSON as well
    code, out, err = run_cli(
        ["postproc", str(d), "--calibration", str(tmp_path / "calibration.yaml"), "--json", "--force"]
    )
    assert code == 0, err
    rep = _strict_loads(out)
    assert rep["refinement"]["sigma_ms"] is None and not rep["refinement"]["applied"], rep["refinement"]
