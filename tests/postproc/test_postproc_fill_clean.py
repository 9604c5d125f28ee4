"""Gap filling and cleaning: exactness oracles on synthetic data, fault injection, real-data self-test."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from postproc_helpers import run_cli
from postproc_synth import body_motion, rot

from postproc.clean import clean, is_unlabelled
from postproc.gapfill import FillParams, fill_gaps, fill_pattern, fill_rigid, fill_spline
from postproc.markers import MarkerData
from postproc.markerset import THESIS26
from postproc.mocapfile import read_mocap
from postproc.status import Status


def _rigid_cloud(rng: np.random.Generator, T: int = 300) -> np.ndarray:
    """(T, 5, 3): five markers of one rigid body, rotating and translating smoothly."""
    local = rng.normal(0, 80, size=(5, 3))
    t = np.arange(T) / 100.0
    P = np.zeros((T, 5, 3))
    for i in range(T):
        R = rot("z", 0.8 * np.sin(t[i])) @ rot("x", 0.5 * np.sin(1.3 * t[i]))
        P[i] = local @ R.T + np.array([300 * np.sin(0.5 * t[i]), 100 * t[i], 900])
    return P


def test_rigid_fill_exact_on_rigid_body(rng: np.random.Generator) -> None:
    P = _rigid_cloud(rng)
    truth = P[100:160, 0].copy()
    Q = P.copy()
    Q[100:160, 0] = np.nan
    g = fill_rigid(Q, 0, 100, 160, [1, 2, 3, 4], FillParams(), 100.0)
    assert g is not None and np.abs(g.est - truth).max() < 1e-6


def test_spline_exact_on_cubic_and_pattern_on_translation() -> None:
    T = 100
    t = np.arange(T, dtype=float)
    P = np.zeros((T, 2, 3))
    P[:, 0] = np.stack([t**3 * 1e-3, t**2 * 0.1, 5 * t], axis=1)
    P[:, 1] = P[:, 0] + [50.0, 0, 0]
    Q = P.copy()
    Q[40:50, 0] = np.nan
    est = fill_spline(Q, 0, 40, 50, context=8)
    # natural end conditions bend the ends a little; inside a gap the fit is near-exact
    assert np.abs(est - P[40:50, 0]).max() < 0.5
    est = fill_pattern(Q, 0, 40, 50, [1], FillParams(), 100.0).est
    assert np.abs(est - P[40:50, 0]).max() < 1e-9


def test_fill_policy_max_gap_and_no_forward_fill(rng: np.random.Generator) -> None:
    P = _rigid_cloud(rng)
    Q = P.copy()
    Q[50:55, 1] = np.nan  # short: spline
    Q[100:150, 2] = np.nan  # 0.5 s at 100 Hz: rigid
    Q[0:20, 3] = np.nan  # leading gap: no spline; rigid from one side
    Q[150:290, 4] = np.nan  # 1.4 s: beyond max_gap, stays NaN
    status = np.where(np.isfinite(Q[:, :, 0]), Status.MEASURED, Status.MISSING).astype(np.uint8)
    out, st = fill_gaps(Q, status, 100.0, FillParams(max_gap_s=1.0))
    assert (st[50:55, 1] == Status.SPLINE).all()
    assert (st[100:150, 2] == Status.RIGID).all()
    assert (st[0:20, 3] == Status.RIGID).all()
    assert (st[150:290, 4] == Status.MISSING).all() and np.isnan(out[150:290, 4]).all()
    assert np.abs(out[100:150, 2] - P[100:150, 2]).max() < 1e-6
    # a marker with nothing measured is left alone
    Q2 = Q.copy()
    Q2[:, 0] = np.nan
    out2, st2 = fill_gaps(Q2, np.where(np.isfinite(Q2[:, :, 0]), 1, 0).astype(np.uint8), 100.0)
    assert np.isnan(out2[:, 0]).all() and (st2[:, 0] == Status.MISSING).all()


def _synthetic_trial(rng: np.random.Generator, T: int = 800) -> MarkerData:
    _, M = body_motion(T, 200.0, rng)
    M = M + rng.normal(0, 0.3, size=M.shape)
    return MarkerData(M, THESIS26.markers, 200.0, 1)


def test_clean_rejects_phantoms_and_repairs_swaps(rng: np.random.Generator) -> None:
    d = _synthetic_trial(rng)
    P = d.positions.copy()
    T = P.shape[0]
    labels = list(d.labels)
    a, b = labels.index("RKNEM"), labels.index("LKNEM")
    P[300:360, [a, b]] = P[300:360, [b, a]]  # left/right swap
    c, e = labels.index("RWRIM"), labels.index("RWRIL")
    P[500:520, [c, e]] = P[500:520, [e, c]]  # swap within a joint pair
    ghost = np.full((T, 1, 3), np.nan)
    ghost[100:180, 0] = P[100:180, labels.index("HEADF")] + [30.0, 0, 0]
    stray = np.full((T, 1, 3), np.nan)
    stray[400:430, 0] = [1500.0, 900.0, 200.0]
    spike_t, spike_k = 600, labels.index("LANKL")
    P[spike_t, spike_k] += [0, 0, 80.0]  # one-sample spike on a labelled marker
    data = MarkerData(np.concatenate([P, ghost, stray], axis=1), tuple(labels) + ("Unlabeled01", "*7"), 200.0, 1)
    cr = clean(data, THESIS26)
    assert cr.phantom_columns == ("Unlabeled01", "*7") and cr.data.labels == d.labels
    found = {(s[0], s[1], s[2], s[3]) for s in cr.swaps}
    assert ("RKNEM", "LKNEM", 300, 360) in found or ("LKNEM", "RKNEM", 300, 360) in found
    assert any({s[0], s[1]} == {"RWRIM", "RWRIL"} and s[2:] == (500, 520) for s in cr.swaps)
    assert cr.rejected[spike_t, spike_k]
    # after repair + fill, every marker is back within noise of the truth
    err = np.linalg.norm(cr.data.positions - d.positions, axis=2)
    assert np.nanmax(err) < 5.0
    real_rejected = cr.rejected.sum() - 1
    assert real_rejected < 0.01 * T * len(labels)
    assert (cr.status[300:360, a] == Status.SWAPPED).all()
    assert cr.status[spike_t, spike_k] in (Status.SPLINE, Status.RIGID, Status.PATTERN)


def test_unlabelled_names() -> None:
    for n in ("Unlabeled01", "unlabelled 3".replace(" ", ""), "*12", "M003", "", "Marker_17"):
        assert is_unlabelled(n), n
    for n in ("RKNEM", "HEADF", "L_HDF", "Sternum", "R.Toe.Tip", "C7"):
        assert not is_unlabelled(n), n


def test_selftest_on_real_file_and_rigid_beats_spline_for_long_gaps(test_data: Path) -> None:
    """Real data oracle: on DM_ngait (68 markers) rigid fill beats the spline for 0.5 s gaps."""
    from postproc.selftest import selftest

    d = read_mocap(test_data / "trc/DM_ngait_og1_new.trc")
    rows = selftest(d, np.random.default_rng(1), gaps_s=(0.05, 0.5), n_gaps=25)
    r = {(x.gap_s, x.method): x for x in rows}
    assert r[(0.05, "spline")].rmse_mm < 5.0
    assert r[(0.5, "rigid")].rmse_mm < 0.7 * r[(0.5, "spline")].rmse_mm
    assert r[(0.5, "rigid")].n_common >= 10


def test_cli_clean_never_overwrites_and_writes_provenance(test_data: Path, tmp_path: Path) -> None:
    src = test_data / "c3d/motion_analysis_evart_gaps.c3d"
    code, _, err = run_cli(["mocap", "clean", str(src), "-o", str(src)])
    assert code == 2 and "overwrite" in err
    out = tmp_path / "clean.trc"
    code, out_s, err = run_cli(["mocap", "clean", str(src), "-o", str(out), "--json"])
    assert code == 0, err
    assert out.exists() and (tmp_path / "clean.trc.status.json").exists()
    e = read_mocap(out)
    assert e.n_frames == 243 and e.n_markers == 22
    code, _, err = run_cli(["mocap", "clean", str(src), "-o", str(out)])
    assert code == 2 and "already exists" in err


def test_cli_selftest_runs(test_data: Path) -> None:
    code, out, err = run_cli(["mocap", "selftest", str(test_data / "trc/subject01_walk1.trc"), "--gaps", "5", "--json"])
    assert code == 0, err
    assert '"method": "rigid"' in out and '"rmse_mm"' in out


def test_marker_set_without_joint_markers_names_them(test_data: Path) -> None:
    from postproc.errors import MarkerSetError
    from postproc.markerset import choose_markerset

    d = read_mocap(test_data / "trc/DM_ngait_og1_new.trc")
    with pytest.raises(MarkerSetError) as ei:
        choose_markerset(d.labels, d.source)
    msg = str(ei.value)
    assert "HEADF" in msg and "RKNEM" in msg and "DM_ngait_og1_new.trc" in msg and "--markerset" in msg


def _two_wrists(T: int = 800) -> np.ndarray:
    """(T, 2, 3) mm: two medial wrist markers moving together (5 mm/frame), 162 mm apart except for a boxing
    guard on frames ~240..330, where they come within 40 mm of each other."""
    t = np.arange(T, dtype=float)
    c = np.stack([300 * np.sin(t / 40.0), -400 + 20 * np.cos(t / 25.0), 1270 + 10 * np.sin(t / 30.0)], axis=1)
    apart = 170.0 * (1.0 - np.clip((t - 230.0) / 15.0, 0, 1) + np.clip((t - 320.0) / 15.0, 0, 1))
    return np.stack([c + [0.0, 12.0, 38.0], c + apart[:, None] * [0.0, 1.0, 0.0]], axis=1)


def test_swap_repair_no_false_hand_over_when_a_reappearing_marker_continues_its_own_track() -> None:
    """Virtual lab S5 M18 (issue 15): RWRIM came back after a 137-frame gap one frame before LWRIM flickered out
    for a frame; the hands close together, RWRIM lay within the hand-over tolerance of LWRIM's prediction and was
    taken for a hand-over: both wrists swapped to the end of the trial (15.5 mm joint RMS). A marker seen in the
    last frames that stays nearer its own last sample is no hand-over; a real one still is."""
    from postproc.clean import CleanParams, repair_swaps

    P = _two_wrists()
    Q = P.copy()
    Q[110:268, 0] = np.nan  # a hidden for 158 frames, back at 268 (the hands together)
    Q[269, 1] = np.nan  # b flickers out for one frame right after
    assert repair_swaps(Q, [(0, 1)], CleanParams()) == []
    ok = np.isfinite(Q)
    assert np.array_equal(Q[ok], P[ok])
    # a real hand-over: b vanishes at 269 and its point is labelled a (a unseen since 110): repaired from 269
    H = P.copy()
    H[110:269, 0] = np.nan
    H[269:, 0] = P[269:, 1]
    H[269:, 1] = np.nan
    found = repair_swaps(H, [(0, 1)], CleanParams())
    assert found and found[0][2] == 269
    assert np.allclose(H[269:, 1], P[269:, 1])
