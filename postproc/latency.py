"""The Kinect stamp latency in post-processing: applied from the calibration, checked per trial (issue 15).

The MOCAP clock comes from the sync events (postproc/clock.py); the Kinect frames' host stamps lag their
exposure by the device's transfer latency on its host, a constant of the device and host that the
calibration measures on a moving board (calibration/latency.py) or a sync gesture (``latency.yaml``).

1. **Stamps** (:func:`restamp`): the Kinect frames are re-stamped by the whole recording's lower envelope of
   (device timestamp, host receive time) (``capture.clockmap.fit_device_clock``), which follows the
   device's drift; the recorder's causal running minimum falls behind by drift × time on long trials
   (30 ppm: 2.7 ms after 90 s). The latency is defined against these stamps in both rooms.
2. **Which latency** (:func:`choose`): ``--latency latency.yaml`` (a sync gesture) before the calibration's
   ``kinect_latency``. None (an older calibration.yaml), "not determined", or measured on another device
   serial or host → a warning naming both, and the per-trial estimate as before.
3. **Check** (:func:`reconcile`): the per-trial depth-consistency refinement (postproc/refine.py) is a
   consistency check. Disagreement beyond twice the combined σ (√(σ_trial² + σ_cal²), a 95 % band) →
   warning that says which to trust (the calibration's: a moving board does not alias; the trial's
   estimate on a periodic motion can lock onto a repeat). A trial that agrees and is well determined
   (σ ≤ ``Options.refine_warn_sigma_ms``) refines the value (inverse-variance mean); otherwise the
   calibration's value stands and the check is reported, never dropped silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

AGREE_K = 2.0  #: disagreement beyond AGREE_K × combined σ is reported


@dataclass(frozen=True)
class Decision:
    """What the alignment uses: ``offset_ns`` added to the MOCAP clock (the stamp latency), its σ (ns), where it
    came from (``source``: calibration | latency-file | trial | calibration+trial | none) and the report."""

    offset_ns: float
    sigma_ns: float
    source: str
    report: dict


def restamp(k_index: np.ndarray, k_stamp: np.ndarray, fstamps: list, where: str) -> tuple[np.ndarray, dict]:
    """Stamps of the depth frames ``k_index`` (F,) by the recording's lower-envelope device clock.

    fstamps: [(stream, frame_index, device_timestamp_us, host_receive_ns)] of the capture's frame stamps.
    Returns ((F,) int64 stamps, info). Without frame stamps for every frame (a session written without them)
    the recorder's stamps ``k_stamp`` are kept and ``info['method']`` says so."""
    from capture.clockmap import fit_device_clock
    from capture.errors import CaptureError

    dep = [s for s in fstamps if str(s[0]).endswith("depth")]
    trial = {int(s[1]) & 0xFFFFFFFF: int(s[2]) for s in dep if s[0] == "depth"}
    if len(dep) < 2 or any((int(i) & 0xFFFFFFFF) not in trial for i in k_index):
        return np.asarray(k_stamp, np.int64), {"method": "recorder (running minimum; no frame stamps for every frame)"}
    try:
        fit = fit_device_clock([s[2] for s in dep], [s[3] for s in dep], where)
    except CaptureError as exc:
        return np.asarray(k_stamp, np.int64), {"method": f"recorder (running minimum; device clock fit refused: {exc})"}
    new = fit.stamp_ns([trial[int(i) & 0xFFFFFFFF] for i in k_index])
    d = (new - np.asarray(k_stamp, np.int64)) / 1e6
    return new, {
        "method": "device clock, lower envelope of the whole recording",
        "drift_ppm": fit.drift_ppm,
        "frames": fit.n,
        "minus_recorder_ms": {"min": float(d.min()), "median": float(np.median(d)), "max": float(d.max())},
    }


def choose(
    calib_latency: dict | None,
    latency_file,
    sess_meta: dict,
    calib_source: str,
    warn,
) -> tuple[object | None, dict]:
    """The latency to apply (calibration.latency.KinectLatency) or None, and a report. ``warn(msg)`` is
    called for each problem (no latency, not determined, another device or host)."""
    from calibration.latency import KinectLatency, load_latency

    if latency_file is not None:
        lat, src = load_latency(latency_file), str(latency_file)
    elif calib_latency is not None:
        lat, src = KinectLatency.from_dict(calib_latency, calib_source), calib_source
    else:
        warn(
            f"{calib_source} has no Kinect latency (an older calibration.yaml): the per-trial estimate is used "
            "(it can alias on periodic motions) — re-run `kinlab calibrate extrinsics` on a board run recorded "
            "with the MOCAP link, or measure a sync gesture (`kinlab calibrate latency`) and pass --latency"
        )
        return None, {"source": None, "reason": "no kinect_latency in the calibration"}
    rep = {"file": src, **lat.to_dict()}
    if not lat.determined:
        warn(
            f"{src}: the Kinect latency was not determined at calibration ({lat.reason}); the per-trial "
            "estimate is used"
        )
        return None, rep
    dev, host = str(sess_meta.get("device_serial", "")), str(sess_meta.get("host", ""))
    if lat.device_serial and dev and lat.device_serial != dev:
        warn(
            f"{src}: the Kinect latency was measured on device {lat.device_serial}, this trial was recorded with "
            f"device {dev}; a latency belongs to its device, so the per-trial estimate is used — measure this "
            "device's latency (`kinlab calibrate latency` on a sync gesture)"
        )
        return None, {**rep, "rejected": f"device {lat.device_serial} != {dev}"}
    if lat.host and host and lat.host != host:
        warn(
            f"{src}: the Kinect latency was measured on host {lat.host}, this trial was recorded on host {host}; "
            "the USB/driver latency belongs to the host too, so the per-trial estimate is used — measure it on "
            "this host (`kinlab calibrate latency`)"
        )
        return None, {**rep, "rejected": f"host {lat.host} != {host}"}
    return lat, rep


def reconcile(
    lat,
    ref,
    trial_ok: bool,
    trial_notes: list[str],
    opt,
    where: str,
    base: str,
    warn,
    note,
) -> Decision:
    """Combine the chosen latency ``lat`` (None: none applicable) with the trial's refinement ``ref``
    (postproc.refine.Refinement or None when not run) whose gate verdict is ``trial_ok`` / ``trial_notes``."""
    trial = None
    if ref is not None:
        trial = {"offset_ms": ref.offset_ns / 1e6, "sigma_ms": ref.sigma_ns / 1e6, "determined": bool(trial_ok)}
    if lat is None:  # the former behaviour: the trial's own estimate behind its gate
        for m in trial_notes:
            warn(m)
        if ref is not None and trial_ok:
            return Decision(
                float(ref.offset_ns), float(ref.sigma_ns), "trial", {"trial": trial, "verdict": "trial only"}
            )
        return Decision(0.0, float("nan"), "none", {"trial": trial, "verdict": "none applied"})
    L, sL = lat.value_ms * 1e6, lat.sigma_ms * 1e6
    rep: dict = {"calibration_ms": lat.value_ms, "calibration_sigma_ms": lat.sigma_ms, "trial": trial}
    if base != "box-anchored" and lat.clock == "box-anchored":
        warn(
            f"{where}: the MOCAP clock of this trial is the lower envelope (no sync-box times), the latency was "
            "measured against the sync box's clock: the link's minimum latency (≈ 0.5–2 ms) stays in the alignment"
        )
    if ref is None:
        return Decision(L, sL, "calibration", {**rep, "verdict": "calibration (per-trial check not run)"})
    if not trial_ok:
        h = ", ".join(f"{x / 1e6:+.1f}" for x in ref.halves_offset_ns)
        note(
            f"{where}: per-trial latency check not determined ({ref.offset_ns / 1e6:+.1f} ms, σ "
            f"{ref.sigma_ns / 1e6:.1f} ms, halves {h} ms — periodic or slow motion); the calibration's "
            f"{lat.value_ms:.2f} ± {lat.sigma_ms:.2f} ms is applied"
        )
        return Decision(L, sL, "calibration", {**rep, "verdict": "check not determined; calibration applied"})
    dt, st = float(ref.offset_ns), float(ref.sigma_ns)
    comb = math.hypot(st, sL)
    rep.update({"difference_ms": (dt - L) / 1e6, "combined_sigma_ms": comb / 1e6})
    if abs(dt - L) > AGREE_K * comb:
        warn(
            f"{where}: this trial's own latency estimate {dt / 1e6:+.2f} ± {st / 1e6:.2f} ms disagrees with the "
            f"calibration's {lat.value_ms:.2f} ± {lat.sigma_ms:.2f} ms by {(dt - L) / 1e6:+.2f} ms (more than "
            f"{AGREE_K:g}× the combined σ {comb / 1e6:.2f} ms); the calibration's is applied — trust it (a moving "
            "board does not alias; a trial's estimate can lock onto a repeat of a periodic motion) unless the "
            "Kinect, its USB port or the host changed since the calibration: then re-measure (`kinlab calibrate "
            "latency`)"
        )
        return Decision(L, sL, "calibration", {**rep, "verdict": "disagrees; calibration applied"})
    if st <= opt.refine_warn_sigma_ms * 1e6:
        w1, w2 = 1 / sL**2, 1 / st**2
        v = (w1 * L + w2 * dt) / (w1 + w2)
        return Decision(v, (w1 + w2) ** -0.5, "calibration+trial", {**rep, "verdict": "agrees; refined by the trial"})
    return Decision(L, sL, "calibration", {**rep, "verdict": "agrees (trial less certain); calibration applied"})
