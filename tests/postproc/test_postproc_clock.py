"""Clock fit (lower envelope vs first-frame), resampling, subject model — synthetic oracles."""

from __future__ import annotations

import numpy as np
import pytest
from postproc_synth import MARKER_R, RADIUS, body_motion

from capture.records import SyncEvent
from postproc.clock import ClockFit, first_frame_fit, fit_clock
from postproc.errors import ClockFitError, SyncError
from postproc.markerset import JOINTS, THESIS26, THESIS28, joint_centres
from postproc.resample import FLAG_FILLED, FLAG_MEASURED, FLAG_MISSING, interpolate
from postproc.subject import bone_lengths, depth_suppression


def _events(
    rng: np.random.Generator,
    n: int = 6000,
    rate: float = 200.0,
    drift_ppm: float = 35.0,
    start_ns: float = 5e9,
    lat_min_ns: float = 1.2e6,
    lat_mean_ns: float = 1.5e6,
    first: int = 1,
) -> tuple[list[SyncEvent], np.ndarray]:
    frames = np.arange(first, first + n)
    true = start_ns + (frames - first) / rate * 1e9 / (1 + drift_ppm * 1e-6)
    host = true + lat_min_ns + rng.exponential(lat_mean_ns, size=n)
    ev = [SyncEvent("trigger", int(start_ns - 4e7), -1, -1, "START sent")]
    ev += [SyncEvent("frame", int(h), int(f), -1, "") for f, h in zip(frames, host)]
    return ev, true


def test_lower_envelope_recovers_drift_and_offset_up_to_min_latency(rng: np.random.Generator) -> None:
    ev, true = _events(rng)
    fit = fit_clock(ev, 200.0, 1)
    assert abs(fit.drift_ppm - 35.0) < 0.5
    err = fit.host_ns(np.arange(1, 6001)) - true
    # the link's minimum latency (1.2 ms) is invisible to the events: it stays in the offset
    assert abs(err.mean() - 1.2e6) < 0.05e6 and np.ptp(err) < 0.05e6
    ff = first_frame_fit(ev, 200.0, 1)
    assert ff.drift_ppm == 0.0
    # first-frame method: one latency sample + drift over the trial (35 ppm * 30 s ≈ 1 ms)
    assert np.abs(ff.host_ns(np.arange(1, 6001)) - true).max() > 0.8e6
    d = ClockFit.from_dict(fit.to_dict())
    assert d == fit
    f = np.array([1.0, 2500.5, 6000.0])
    assert np.allclose(fit.mocap_frame(fit.host_ns(f)), f)


def test_robust_to_corrupted_events(rng: np.random.Generator) -> None:
    ev, true = _events(rng)
    bad = [
        SyncEvent("frame", e.host_time_ns - int(4e8), e.mocap_frame, -1, "") if i % 97 == 5 else e
        for i, e in enumerate(ev)
    ]
    fit = fit_clock(bad, 200.0, 1)
    assert fit.n_outliers > 0
    err = fit.host_ns(np.arange(1, 6001)) - true
    assert abs(err.mean() - 1.2e6) < 0.1e6 and abs(fit.drift_ppm - 35.0) < 1.0


def test_no_sync_events_and_absurd_fits() -> None:
    with pytest.raises(SyncError, match="no MOCAP frame sync events"):
        fit_clock([SyncEvent("trigger", 5, -1, -1, "START sent")], 200.0, 1, "S1/capture.mcap")
    rng = np.random.default_rng(2)
    ev, _ = _events(rng, rate=100.0)  # frames come at 100 Hz, file says 200 Hz: drift -500000 ppm
    with pytest.raises(ClockFitError, match="ppm"):
        fit_clock(ev, 200.0, 1, "S1/capture.mcap")


def test_interpolate_cubic_exact_and_flags() -> None:
    T = 50
    t = np.arange(T, dtype=float)
    traj = np.stack([t**3 * 1e-2, 2 * t**2, -t], axis=1)[:, None, :].repeat(2, axis=1)
    measured = np.ones((T, 2), dtype=bool)
    traj[20, 1] = np.nan
    measured[30, 1] = False  # a filled sample
    f = np.array([0.0, 5.25, 19.5, 29.7, 48.9, 49.5, -0.1])
    v, fl = interpolate(traj, measured, f)
    tt = f[1]
    assert np.allclose(v[1, 0], [tt**3 * 1e-2, 2 * tt**2, -tt], atol=1e-9)  # cubic exact inside
    assert fl[2, 1] == FLAG_MISSING and np.isnan(v[2, 1]).all()  # bracket hits the missing sample
    assert fl[3, 1] == FLAG_FILLED and fl[3, 0] == FLAG_MEASURED
    assert np.isfinite(v[4, 0]).all()  # near the end: linear
    assert fl[5, 0] == FLAG_MISSING and fl[6, 0] == FLAG_MISSING  # outside the recording


def test_interpolate_matches_slow_path(rng: np.random.Generator) -> None:
    """Independent path: scipy's cubic Lagrange (BarycentricInterpolator) on the 4 neighbours."""
    from scipy.interpolate import BarycentricInterpolator

    traj = rng.normal(size=(40, 3, 3)).cumsum(axis=0)
    f = rng.uniform(1, 37, size=25)
    v, _ = interpolate(traj, np.ones((40, 3), bool), f)
    for n, x in enumerate(f):
        i = int(np.floor(x))
        bi = BarycentricInterpolator(np.arange(i - 1, i + 3), traj[i - 1 : i + 3].reshape(4, -1))
        assert np.allclose(v[n].ravel(), bi(x), atol=1e-9)


def test_joint_centres_neck_and_subject_model(rng: np.random.Generator) -> None:
    J13, M = body_motion(400, 200.0, rng)
    J = joint_centres(M, THESIS26.markers, THESIS26)
    names = [j for j in JOINTS if j != "N"]
    for i, j in enumerate(names):
        assert np.allclose(J[:, JOINTS.index(j)], J13[:, i])
    assert np.allclose(J[:, 1], 0.5 * (J13[:, names.index("RS")] + J13[:, names.index("LS")]))
    meas = np.ones(M.shape[:2], dtype=bool)
    sup = depth_suppression(M, meas, THESIS26.markers, THESIS26)
    for j in names:
        assert abs(sup[j]["value"] - RADIUS[j]) < 1e-6  # half the pair distance minus the marker radius
    assert sup["N"]["value"] is not None and "derived" in sup["N"]["note"]
    bl = bone_lengths(J, np.ones(J.shape[:2], dtype=bool))
    L = np.linalg.norm(J[:, JOINTS.index("RE")] - J[:, JOINTS.index("RW")], axis=1)
    assert abs(bl["RE-RW"]["length"] - np.median(L)) < 0.01 and bl["RE-RW"]["n"] == 400
    # thesis28: neck from STRN / C7
    M28 = np.concatenate([M, M[:, :2] + 5.0], axis=1)
    labels = THESIS26.markers + ("STRN", "C7")
    J28 = joint_centres(M28, labels, THESIS28)
    assert np.allclose(J28[:, 1], 0.5 * (M28[:, -1] + M28[:, -2]))
    assert MARKER_R == 7.0


def test_box_anchored_clock_removes_the_link_latency(rng: np.random.Generator) -> None:
    """With the sync box's own timestamps (trigger edge + frame pulses) the offset has no latency bias."""
    from postproc.clock import box_fit

    rate, drift, box_drift = 200.0, 35.0, -12.0
    t_sent = 5e9
    start = t_sent + 6.1e7
    n = 4000
    frames = np.arange(1, n + 1)
    true = start + (frames - 1) / rate * 1e9 / (1 + drift * 1e-6)

    def box_us(h: np.ndarray) -> np.ndarray:
        return np.floor(7_000_000 + h * 1e-3 * (1 + box_drift * 1e-6))

    host = true + 1.3e6 + rng.exponential(1.5e6, size=n)
    ev = [
        SyncEvent("trigger", int(t_sent), -1, -1, "START sent"),
        SyncEvent("trigger", int(t_sent + 2e6), -1, int(box_us(np.array([t_sent]))[0]), "ack"),
    ]
    ev += [SyncEvent("frame", int(h), int(f), int(b), "") for f, h, b in zip(frames, host, box_us(true))]
    fit = box_fit(ev, rate, 1)
    assert fit is not None and fit.method == "box-anchored"
    err = fit.host_ns(frames) - true
    assert np.abs(err).max() < 0.05e6  # < 50 µs (µs quantisation of the box counter)
    assert abs(fit.drift_ppm - drift) < 1.0
    env = fit_clock(ev, rate, 1)
    assert abs((env.host_ns(frames) - true).mean() - 1.3e6) < 0.05e6
    # without box times there is no box fit
    assert box_fit([e for e in ev if e.box_time_us < 0 or e.kind == "trigger"], rate, 1) is None


def test_refinement_uses_pixels_without_depth(rng: np.random.Generator) -> None:
    """A marker on IR-dark hair sits on a pixel without depth in every frame at the right offset
    and on varying depth elsewhere: that is timing signal. Before ``NO_DEPTH`` such samples were
    dropped and this trial had no minimum. Kinect stamps lag the exposures by 15 ms here."""
    from postproc.calib_io import Calibration
    from postproc.refine import refine_offset

    rate, lag_ns = 200.0, 15e6
    t = np.arange(1000) / rate  # MOCAP frames 1.., clock offset 0
    M = np.zeros((t.size, 1, 3))
    M[:, 0, 0] = 1000.0 * np.sin(2 * np.pi * 0.5 * t)
    M[:, 0, 2] = 2000.0
    cal = Calibration(
        np.array([[200.0, 0, 200], [0, 200.0, 150], [0, 0, 1]]), np.zeros(5), 400, 300, np.eye(3), np.zeros(3)
    )
    clock = ClockFit("box-anchored", 0.0, 0.0, rate, 1, 1)
    frames = []
    for k in range(120):
        te = 0.5 + k / 30.0
        depth = rng.integers(2500, 3500, (300, 400)).astype(np.uint16)  # a background that changes every frame
        u = cal.project(np.array([[1000.0 * np.sin(np.pi * te), 0.0, 2000.0]]))[0]
        depth[int(round(u[1])), int(round(u[0]))] = 0
        frames.append((int(te * 1e9 + lag_ns), depth))
    ref = refine_offset(M, 1, clock, cal, iter(frames), rng, n_boot=40)
    assert abs(ref.offset_ns - lag_ns) < 2e6, ref.offset_ns
    assert ref.sigma_ns < 2e6 and not ref.at_edge
