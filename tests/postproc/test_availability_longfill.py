"""Issue 15 item 4: why joint samples are missing (per joint, per reason), and the long-gap PCA fill over a
whole long trial (against the generator's truth; a trial too short, a gap that fails its practice check)."""

from __future__ import annotations

import numpy as np

from postproc.availability import joint_availability, summary_line
from postproc.clean import CleanResult
from postproc.longfill import LongFillParams, fill_long_gaps
from postproc.markers import MarkerData
from postproc.markerset import THESIS26, joint_markers
from postproc.resample import FLAG_MISSING, interpolate
from postproc.status import Status


def _status(T: int, labels: tuple[str, ...]) -> np.ndarray:
    return np.full((T, len(labels)), Status.MEASURED, dtype=np.uint8)


def test_every_reason_is_found_where_it_was_made() -> None:
    labels = tuple(THESIS26.markers)
    T, rate = 1000, 100.0
    st = _status(T, labels)
    k = labels.index
    st[100:400, k("LELBM")] = Status.MISSING  # 3 s > 1 s fill limit -> occluded_long (LE)
    st[500:505, k("RKNEL")] = Status.REJECTED  # rejected, not refilled -> phantom_rejected (RK)
    st[600:640, : int(0.8 * len(labels))] = Status.MISSING  # most markers gone -> out_of_volume
    st[700:720, k("RWRIM")] = Status.MISSING  # short gap every fill declined -> occluded (RW)
    st[980:, k("LANKM")] = Status.MISSING  # touches the end -> occluded_edge (LA)
    meas = np.stack(
        [
            ~np.isin(st[:, [k(m) for m in mk]], [Status.MISSING, Status.REJECTED]).any(axis=1)
            for mk in joint_markers(THESIS26).values()
        ],
        axis=1,
    )
    J = np.zeros((T, 14, 3))
    J[~meas] = np.nan
    fidx = np.concatenate([np.arange(0, T - 1, 10 / 3), [T + 5.0]])  # 30 Hz Kinect frames; last one outside
    _, flags = interpolate(J, meas, fidx)
    ja = joint_availability(st, labels, joint_markers(THESIS26), fidx, flags, rate, 1.0)
    pj = ja["per_joint"]
    assert set(pj["LE"]["missing"]) <= {"occluded_long", "out_of_volume", "outside_recording"}
    assert pj["LE"]["missing"]["occluded_long"] >= 85
    assert pj["RK"]["missing"].get("phantom_rejected", 0) >= 1
    assert pj["RW"]["missing"].get("occluded", 0) >= 5
    assert pj["LA"]["missing"].get("occluded_edge", 0) >= 5
    assert pj["H"]["missing"] == {"out_of_volume": pj["H"]["missing"]["out_of_volume"], "outside_recording": 1}
    assert sum(ja["missing_by_reason"].values()) == ja["missing_samples"] == int((flags == FLAG_MISSING).sum())
    assert "joint samples present" in summary_line(ja) and "occluded long" in summary_line(ja)


def _periodic_arm(T: int, rate: float, rng: np.random.Generator) -> tuple[np.ndarray, tuple[str, ...]]:
    """Markers of a walking-like periodic motion (period ~1.1 s): a torso, a swinging two-segment arm,
    a swinging leg; slowly varying amplitude so no two strides are the same. (T, 10, 3) mm."""
    t = np.arange(T) / rate
    ph = 2 * np.pi * t / 1.1
    amp = 1.0 + 0.15 * np.sin(2 * np.pi * t / 17.0)
    root = np.stack([200 * np.sin(2 * np.pi * t / 23.0), 15 * np.sin(2 * ph), 1000 + 10 * np.cos(2 * ph)], axis=1)
    sh = root + [0, 0, 450]
    a1 = 0.6 * amp * np.sin(ph)
    a2 = a1 + 0.5 + 0.3 * amp * np.sin(ph + 0.8)
    el = sh + 300 * np.stack([np.sin(a1), np.zeros(T), -np.cos(a1)], axis=1)
    wr = el + 260 * np.stack([np.sin(a2), np.zeros(T), -np.cos(a2)], axis=1)
    l1 = -0.5 * amp * np.sin(ph)
    kn = root + 420 * np.stack([np.sin(l1), np.zeros(T), -np.cos(l1)], axis=1)
    side = np.array([0, 40.0, 0])
    M = np.stack(
        [
            root + [100, 0, 0],
            root - [100, 0, 0],
            sh + [0, 80, 0],
            sh - [0, 80, 0],
            el + side,
            el - side,
            wr + side,
            wr - side,
            kn + side,
            kn - side,
        ],
        axis=1,
    )
    names = ("T1", "T2", "S1", "S2", "ELBL", "ELBM", "WRIL", "WRIM", "KNEL", "KNEM")
    return M + rng.normal(0, 0.3, M.shape), names


def _clean_result(P: np.ndarray, names: tuple[str, ...], rate: float, st: np.ndarray) -> CleanResult:
    Q = P.copy()
    Q[np.isin(st, [Status.MISSING, Status.REJECTED])] = np.nan
    return CleanResult(MarkerData(Q, names, rate, 1), st, np.zeros(st.shape, bool), (), (), {})


def test_long_gap_filled_by_pca_over_the_whole_trial() -> None:
    rate, T = 100.0, 3000  # 30 s
    P, names = _periodic_arm(T, rate, np.random.default_rng(5))
    st = np.full((T, len(names)), Status.MEASURED, dtype=np.uint8)
    k = names.index("ELBM")
    st[1200:1800, k] = Status.MISSING  # 6 s, far beyond the cleaning's 1 s
    st[2700:, names.index("WRIM")] = Status.MISSING  # runs to the end of the recording
    st[400:405, names.index("KNEL")] = Status.SPLINE  # a donor's flicker, filled by the cleaning
    cr = _clean_result(P, names, rate, st)
    out, rep = fill_long_gaps(cr, names, rng=np.random.default_rng(0))
    assert rep["gaps"] == 2 and rep["filled"] == 2, rep
    assert (out.status[1200:1800, k] == Status.PCA).all()
    e = np.linalg.norm(out.data.positions[1200:1800, k] - P[1200:1800, k], axis=1)
    assert np.sqrt(np.mean(e**2)) < 5.0, np.sqrt(np.mean(e**2))
    j = names.index("WRIM")
    e2 = np.linalg.norm(out.data.positions[2700:, j] - P[2700:, j], axis=1)
    assert np.sqrt(np.mean(e2**2)) < 5.0
    # the samples measured before stay untouched
    ok = st == Status.MEASURED
    assert np.array_equal(out.data.positions[ok], cr.data.positions[ok])


def test_long_fill_skips_short_trials_and_declines_a_failed_practice_check() -> None:
    rate = 100.0
    P, names = _periodic_arm(1500, rate, np.random.default_rng(6))  # 15 s
    st = np.full(P.shape[:2], Status.MEASURED, dtype=np.uint8)
    st[500:800, names.index("ELBM")] = Status.MISSING
    out, rep = fill_long_gaps(_clean_result(P, names, rate, st), names)
    assert rep["filled"] == 0 and "shorter than 20 s" in rep["skipped"] and out.status is not None
    # a marker that moves on its own (noise unrelated to the others): practice gaps fail -> left missing
    P2, _ = _periodic_arm(3000, rate, np.random.default_rng(7))
    P2[:, names.index("KNEM")] += np.cumsum(np.random.default_rng(8).normal(0, 3.0, (3000, 3)), axis=0)
    st2 = np.full(P2.shape[:2], Status.MEASURED, dtype=np.uint8)
    st2[1000:1500, names.index("KNEM")] = Status.MISSING
    out2, rep2 = fill_long_gaps(
        _clean_result(P2, names, rate, st2), names, LongFillParams(), rng=np.random.default_rng(0)
    )
    assert rep2["filled"] == 0 and any("practice" in r for r in rep2["declined"]), rep2
    assert (out2.status[1000:1500, names.index("KNEM")] == Status.MISSING).all()
