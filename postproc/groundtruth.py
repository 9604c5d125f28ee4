"""``kinlab postproc SESSION``: from the vendor's marker file to per-Kinect-frame joint ground truth.

Pipeline (thesis §6.4.1, §6.4.3): read the MOCAP file → pick the marker set → clean
(phantoms, swaps, spikes, distance checks, gap filling) → fit the MOCAP clock to the host
clock from the sync events (lower envelope; first-frame method beside it) → refine the
residual offset by depth consistency → joints at each Kinect frame's aligned capture time
(interpolated, flagged) in the camera frame → subject model → write ``groundtruth.mcap``,
``subject.yaml``, ``report/quality.json`` and ``report/marker_availability.png``.

Nothing here reads ``truth/``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from capture import sessionfiles, topics
from capture.errors import MocapFileError
from capture.jsonsafe import json_safe  # noqa: F401  (re-exported: postproc.cli and tests use it here)
from postproc.errors import CoverageError, PostprocError, SyncError

GT_FILE = sessionfiles.GROUNDTRUTH
TOPIC_MARKERS = topics.GT_MARKERS
TOPIC_JOINTS = topics.GT_JOINTS
TOPIC_VIZ = topics.GT_JOINTS_VIZ
TOPIC_MARKERS_VIZ = topics.GT_MARKERS_VIZ


@dataclass(frozen=True)
class Options:
    mocap: Path | None = None
    calibration: Path | None = None
    markerset: Path | None = None
    #: a sync gesture's latency.yaml (``kinlab calibrate latency``); else the calibration's kinect_latency
    latency: Path | None = None
    refine: bool = True
    #: fill gaps longer than the cleaning's limit on long trials by PCA over the whole trial (postproc/longfill.py)
    long_fill: bool = True
    refine_max_frames: int = 400  #: the refinement uses every Kinect frame up to this many, else every n-th
    #: apply the refinement only when its σ is below this: the unrefined alignment is off by the Kinect
    #: stamps' USB latency (≈ 10–20 ms), so an estimate whose 2σ stays below 10 ms is still far better
    #: than none; above ``refine_warn_sigma_ms`` it is applied with a warning giving its uncertainty
    refine_max_sigma_ms: float = 5.0
    refine_warn_sigma_ms: float = 2.0
    search_s: float = 0.2
    force: bool = False
    seed: int = 0
    progress: bool = True


def _warn(warnings: list[str], msg: str) -> None:
    warnings.append(msg)
    print(f"kinlab: warning: {msg}", file=sys.stderr)


def find_mocap(session_dir: Path) -> Path:
    """The session's MOCAP export (capture's one rule: its only mocap.trc/mocap.c3d, else --mocap)."""
    from capture.mocapfile.lookup import find_session_mocap

    try:
        return find_session_mocap(session_dir)
    except MocapFileError as exc:
        raise PostprocError(str(exc)) from None


def _status_measured(status: np.ndarray) -> np.ndarray:
    from postproc.status import MEASURED_LIKE

    return np.isin(status, [int(s) for s in MEASURED_LIKE])


def run(session: Path, opt: Options) -> dict:
    """Run the pipeline on ``session`` (a folder with capture.mcap, or the capture.mcap itself)."""
    from capture.sessionreader import SessionReader

    session = Path(session)
    sdir = session.parent if session.is_file() else session
    if (sdir / GT_FILE).exists() and not opt.force:
        raise PostprocError(
            f"{sdir / GT_FILE} already exists; pass --force to replace it (the capture is never touched)"
        )
    if opt.calibration is None:
        raise PostprocError("no calibration: pass --calibration calibration.yaml (from `kinlab calibrate`)")
    from capture.atomic import atomic_output
    from capture.integrity import check_inputs

    with SessionReader(session) as reader:
        incomplete = check_inputs([reader.path], "postproc")
        # groundtruth.mcap is the stage's commit: written under a temporary name, renamed last (after
        # subject.yaml and quality.json), so a killed or failed run never leaves one a later stage accepts
        with atomic_output(sdir / GT_FILE, force=opt.force) as gt_tmp:
            return _run(reader, sdir, opt, gt_tmp, incomplete)


def _run(
    reader,
    sdir: Path,
    opt: Options,
    gt_tmp: Path | None = None,
    incomplete: dict | None = None,
) -> dict:
    """The pipeline's steps on an open capture ``reader`` (module docstring); returns the report."""
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    incomplete = incomplete or {}
    for _d in incomplete.values():
        warnings.append(f"incomplete input: {_d['problem']}")
    out_path = sdir / GT_FILE
    cap_path = reader.path
    mocap_path = Path(opt.mocap) if opt.mocap else find_mocap(sdir)

    # 1-2. MOCAP file + cleaning, beside the one pass over the capture
    t_scan = time.perf_counter()
    raw, ms, cr, long_fill_report, scanned = _read_clean_and_scan(reader, mocap_path, opt, timings)
    events, seen, kept, fstamps = scanned
    timings["scan_s"] = time.perf_counter() - t_scan
    d = cr.data
    measured = _status_measured(cr.status)
    t = time.perf_counter()
    try:
        clocks = _fit_clocks(events, d, str(cap_path), mocap_path, warnings)
    except SyncError as e:
        if not incomplete:
            raise
        # a capture cut short (crash, full disk, damaged end) lost sync events with its end: "recorded without
        # the MOCAP link" / "the MOCAP file belongs to another capture" would be the wrong cause (bench/fuzz_text.py
        # capture.postproc, seed 3106: 100 of 1000 truncated captures were told so)
        finding = str(e).removeprefix(f"{cap_path}: ").split(";")[0]  # what was found, without its cause
        raise SyncError(
            f"{cap_path} is incomplete (see the warning above) and the MOCAP clock cannot be fitted from the "
            f"{len(events)} sync events still readable in it ({finding}); the events were most likely lost with "
            "the damaged part of the file, not missing from the recording — restore capture.mcap from a copy "
            "or re-record the trial"
        ) from None
    timings["clock_s"] = time.perf_counter() - t

    # 3. calibration
    calib, sess_meta = _load_checked_calibration(opt, reader.metadata, warnings)

    # 4. Kinect frames, refinement, latency
    t = time.perf_counter()
    if not seen:
        raise PostprocError(f"{cap_path}: no depth frames (topic {topics.DEPTH}); nothing to align to")
    k_index = np.array([s[0] for s in seen], dtype=np.int64)
    k_stamp_rec = np.array([s[1] for s in seen], dtype=np.int64)
    al = _align(
        d,
        measured,
        ms,
        clocks["final"],
        calib,
        k_index,
        k_stamp_rec,
        kept,
        fstamps,
        sess_meta,
        opt,
        str(cap_path),
        warnings,
    )
    del kept
    fit, k_stamp = al["fit"], al["k_stamp"]
    timings["refine_s"] = time.perf_counter() - t

    # 5. coverage
    inside = _check_coverage(fit, d, k_index, k_stamp, mocap_path, str(cap_path), reader.metadata, incomplete, warnings)

    # 6. joints at Kinect times, camera frame
    t = time.perf_counter()
    fidx, Jw, Jmeas, Jc, flags = _joints_at_kinect(d, measured, ms, fit, calib, k_stamp)
    timings["resample_s"] = time.perf_counter() - t

    # 7. subject model
    _write_subject_file(sdir, sess_meta, d, measured, ms, Jw, Jmeas, mocap_path, cap_path)

    # 8. groundtruth.mcap
    t = time.perf_counter()
    meta = {
        "mocap_file": str(mocap_path),
        "capture": str(cap_path),
        "calibration": str(opt.calibration),
        "markerset": ms.name,
        "clock": json.dumps(fit.to_dict()),
        "first_frame_clock": json.dumps(clocks["first_frame"].to_dict()),
        "frames": str(int(k_index.size)),
        "incomplete_inputs": json.dumps(incomplete, sort_keys=True),
    }
    # JointSet.stamp_ns stays the capture's own frame stamp (what the tracker matches frames by)
    _write_groundtruth(gt_tmp or out_path, meta, d, cr.status, fit, Jc, flags, k_index, k_stamp_rec, fidx)
    timings["write_s"] = time.perf_counter() - t

    # 9. report
    t = time.perf_counter()
    rep_dir = sdir / "report"
    report = _report(
        sdir,
        out_path,
        rep_dir,
        opt,
        mocap_path,
        raw,
        ms,
        cr,
        clocks,
        fit,
        al,
        fidx,
        flags,
        inside,
        long_fill_report,
        k_index,
        warnings,
        incomplete,
    )
    timings["report_s"] = time.perf_counter() - t
    timings["total_s"] = time.perf_counter() - t_start
    report["timings"] = {k: round(v, 3) for k, v in timings.items()}
    # strict JSON: a non-finite number (an undetermined σ, a check without a V) is written as null
    from capture.atomic import write_text

    write_text(
        rep_dir / "quality.json", json.dumps(json_safe(report), indent=2, allow_nan=False, default=_json_default)
    )
    return report


def _read_clean_and_scan(reader, mocap_path: Path, opt: Options, timings: dict):
    """Steps 1-2: the MOCAP file read, its marker set chosen and cleaned (plus the long fill), while the capture
    is read in one pass in a thread (MOCAP sync events, depth stamps, depth frames for the refinement — the
    recorder interleaves them in the same chunks, so a second pass would decompress the whole file again;
    chunk decompression releases the GIL). Returns (raw, marker set, CleanResult, long-fill report,
    :func:`_scan_capture`'s result)."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from postproc.clean import clean, is_unlabelled
    from postproc.markerset import choose_markerset, load_markerset
    from postproc.mocapfile import read_mocap

    stop = threading.Event()
    with ThreadPoolExecutor(max_workers=1) as pool:
        scan = pool.submit(_scan_capture, reader, opt, str(reader.path), stop)
        try:
            t = time.perf_counter()
            raw = read_mocap(mocap_path)
            ms_user = load_markerset(opt.markerset) if opt.markerset else None
            ms = choose_markerset(tuple(n for n in raw.labels if not is_unlabelled(n)), str(mocap_path), ms_user)
            cr = clean(raw, ms)
            long_fill_report = None
            if opt.long_fill:  # long gaps of long trials: PCA over the whole trial, where checked
                from postproc.longfill import fill_long_gaps

                cr, long_fill_report = fill_long_gaps(cr, tuple(ms.markers), rng=np.random.default_rng(opt.seed))
            timings["read_clean_s"] = time.perf_counter() - t
        except BaseException:
            stop.set()
            raise
        return raw, ms, cr, long_fill_report, scan.result()


def _fit_clocks(events, d, cap: str, mocap_path: Path, warnings: list[str]) -> dict:
    """The MOCAP clock on the host clock from the sync events: lower envelope, sync-box anchored (used when it is
    consistent with the link's receive times), first-frame fit beside them; warnings where they disagree or the
    link reported frames the file does not hold. Returns {'final', 'envelope', 'box', 'first_frame'}."""
    from postproc.clock import box_fit, first_frame_fit, fit_clock

    T = d.n_frames
    env = fit_clock(events, d.rate_hz, d.first_frame, cap)
    ff = first_frame_fit(events, d.rate_hz, d.first_frame, cap)
    box = box_fit(events, d.rate_hz, d.first_frame, cap)
    fit = env
    if box is not None:
        gap_ms = (box.offset_ns - env.offset_ns) / 1e6
        if -20.0 < gap_ms <= 0.5:  # the envelope sits above the true clock by the link's minimum latency
            fit = box
        else:
            _warn(
                warnings,
                f"{cap}: the sync box's clock ({gap_ms:+.2f} ms from the lower envelope) is not "
                "consistent with the link's receive times; using the lower envelope",
            )
    if abs(fit.offset_ns - ff.offset_ns) > 0.5e9:
        _warn(
            warnings,
            f"{cap}: the first-frame and lower-envelope clock fits differ by "
            f"{(ff.offset_ns - fit.offset_ns) / 1e6:.1f} ms; check the MOCAP link log",
        )
    ev_frames = np.array([e.mocap_frame for e in events if e.kind == "frame" and e.mocap_frame >= 0])
    last_file_frame = d.first_frame + T - 1
    if ev_frames.size and (
        ev_frames.max() > last_file_frame + 2 * d.rate_hz or ev_frames.min() < d.first_frame - 2 * d.rate_hz
    ):
        _warn(
            warnings,
            f"{mocap_path}: the link reported MOCAP frames {ev_frames.min()}..{ev_frames.max()}, "
            f"the file holds {d.first_frame}..{last_file_frame}; is it the file of this trial?",
        )
    return {"final": fit, "envelope": env, "box": box, "first_frame": ff}


def _load_checked_calibration(opt: Options, meta, warnings: list[str]):
    """Step 3: calibration.yaml, with warnings where its board or date disagrees with the session's.
    Returns (calibration, the session's metadata dict)."""
    from postproc.calib_io import load_calibration

    if opt.calibration is None:  # run() refused that before any step
        raise PostprocError("no calibration: pass --calibration calibration.yaml (from `kinlab calibrate`)")
    calib = load_calibration(opt.calibration)
    sess_meta = meta.get("session", {}) if isinstance(meta, dict) else {}
    if calib.board_id and sess_meta.get("board_id") and calib.board_id != sess_meta.get("board_id"):
        _warn(
            warnings,
            f"{opt.calibration}: calibration board '{calib.board_id}' differs from the session's "
            f"board '{sess_meta.get('board_id')}'; is this the calibration of this set-up?",
        )
    started = str(sess_meta.get("started_at", ""))[:10]
    virtual_clock = str(sess_meta.get("clock", "")).startswith("virtual")  # the virtual lab's epoch is arbitrary
    if calib.date and started and not virtual_clock and calib.date[:10] != started:
        _warn(
            warnings,
            f"{opt.calibration}: calibration from {calib.date[:10]}, the session was recorded on "
            f"{started}; recalibrate if the Kinect or MOCAP cameras moved",
        )
    return calib, sess_meta


def _align(
    d, measured, ms, fit, calib, k_index, k_stamp_rec, kept, fstamps, sess_meta, opt: Options, cap: str, warnings
) -> dict:
    """Step 4: the Kinect frames re-stamped by the whole recording's device clock (postproc/latency.py), the
    depth-consistency refinement on the kept depth frames, and the Kinect stamp latency (the calibration's or a
    sync gesture's, checked by the refinement). Returns {'fit' (the clock with the latency applied), 'k_stamp'
    (re-stamped), 'ref' (the refinement or None), 'latency' (report)}."""
    from postproc.latency import choose, reconcile, restamp
    from postproc.refine import refine_offset

    T = d.n_frames
    joint_mk = [d.index(m) for m in ms.markers]
    M_meas = d.positions[:, joint_mk].copy()
    M_meas[~measured[:, joint_mk]] = np.nan
    ref = None
    k_stamp, stamp_info = restamp(k_index, k_stamp_rec, fstamps, cap)
    _restamped = dict(zip(k_stamp_rec.tolist(), k_stamp.tolist()))
    kept = [(_restamped.get(int(s), int(s)), img) for s, img in kept]
    if opt.refine:
        use = []
        for st_ns, img in kept:
            fi = fit.mocap_frame(np.array([st_ns]))[0] - d.first_frame
            if 0 <= fi <= T - 1:
                use.append((st_ns, img))
        ref = refine_offset(
            M_meas,
            d.first_frame,
            fit,
            calib,
            _progress(iter(use), len(use), "refining clock", opt),
            np.random.default_rng(opt.seed),
            search_s=opt.search_s,
            subsample=SUBSAMPLE,
        )
        del use, kept
        apply, notes = refinement_verdict(ref, opt, cap)
    else:
        apply, notes = False, []
    lat_notes: list[str] = []

    def _note(m: str) -> None:
        lat_notes.append(m)
        print(f"kinlab: note: {m}", file=sys.stderr)

    lat, lat_chosen = choose(
        getattr(calib, "kinect_latency", None),
        opt.latency,
        sess_meta,
        str(opt.calibration),
        lambda m: _warn(warnings, m),
    )
    dec = reconcile(lat, ref, apply, notes, opt, cap, fit.method, lambda m: _warn(warnings, m), _note)
    if dec.source != "none":
        fit = dataclasses.replace(fit, refinement_ns=float(dec.offset_ns), refinement_sigma_ns=float(dec.sigma_ns))
    latency_report = {
        "applied_ms": dec.offset_ns / 1e6,
        "sigma_ms": dec.sigma_ns / 1e6,
        "source": dec.source,
        **dec.report,
        "chosen": lat_chosen,
        "stamps": stamp_info,
        "notes": lat_notes,
    }
    return {"fit": fit, "k_stamp": k_stamp, "ref": ref, "latency": latency_report}


def _check_coverage(
    fit, d, k_index, k_stamp, mocap_path: Path, cap: str, meta, incomplete: dict, warnings: list[str]
) -> np.ndarray:
    """Step 5: (N,) bool, the Kinect frames inside the MOCAP recording; CoverageError when none is, warnings for
    frames outside it and for how much of the trial an incomplete capture lost."""
    T = d.n_frames
    last_file_frame = d.first_frame + T - 1
    fidx = fit.mocap_frame(k_stamp) - d.first_frame
    inside = (fidx >= 0) & (fidx <= T - 1)
    if not inside.any():
        raise CoverageError(
            f"{mocap_path}: the MOCAP recording (frames {d.first_frame}..{last_file_frame}) does not "
            f"overlap the Kinect trial in {cap} at all; is it the file of this trial?"
        )
    if not inside.all():
        out_k = k_index[~inside]
        _warn(
            warnings,
            f"{mocap_path}: MOCAP recording ({d.duration_s:.2f} s) is shorter than the Kinect trial: "
            f"{out_k.size} Kinect frames (index {out_k.min()}..{out_k.max()}) lie outside it and get no "
            "ground truth (flagged missing)",
        )
    if incomplete:  # how much of the trial the capture lost, measured against the MOCAP recording
        past_s = (float(fit.host_ns(np.array([last_file_frame]))[0]) - float(k_stamp.max())) / 1e9
        try:
            fps = float(meta.get("device", {}).get("fps") or 30.0)
        except ValueError:
            fps = 30.0
        if past_s > 2.0 / fps:
            _warn(
                warnings,
                f"{cap} is incomplete and the MOCAP recording {mocap_path.name} runs {past_s:.2f} s past "
                f"its last readable depth frame: about {int(round(past_s * fps))} Kinect frames of the trial "
                f"are missing ({k_index.size} readable); the ground truth covers only the readable part",
            )
    return inside


def _joints_at_kinect(d, measured, ms, fit, calib, k_stamp):
    """Step 6: joint centres (T, J, 3) world mm, their measured mask (T, J), and at each Kinect frame's aligned
    time: MOCAP frame index (N,) float, joints (N, J, 3) camera mm, flags (N, J) (postproc/resample.py)."""
    from postproc.markerset import JOINTS, joint_centres, joint_markers
    from postproc.resample import interpolate

    Jw = joint_centres(d.positions, d.labels, ms)
    jm = joint_markers(ms)
    Jmeas = np.stack([measured[:, [d.index(m) for m in jm[j]]].all(axis=1) for j in JOINTS], axis=1)
    fidx = fit.mocap_frame(k_stamp) - d.first_frame
    Jk, flags = interpolate(Jw, Jmeas, fidx)
    return fidx, Jw, Jmeas, calib.world_to_camera(Jk), flags


def _write_subject_file(sdir: Path, sess_meta, d, measured, ms, Jw, Jmeas, mocap_path, cap_path) -> None:
    """Step 7: SESSION/subject.yaml (bone lengths, depth suppression) for the tracker."""
    from postproc.subject import bone_lengths, depth_suppression, subject_doc, write_subject

    subj = sess_meta.get("subject", "") or "unknown"
    doc = subject_doc(
        subj,
        bone_lengths(Jw, Jmeas),
        depth_suppression(d.positions, measured, d.labels, ms),
        {"mocap": str(mocap_path), "capture": str(cap_path), "markerset": ms.name},
    )
    write_subject(sdir / sessionfiles.SUBJECT, doc)


def _write_groundtruth(path: Path, meta: dict, d, status, fit, Jc, flags, k_index, k_stamp, fidx) -> None:
    """Step 8: groundtruth.mcap at ``path``: metadata, cleaned markers at their host times, joints per Kinect frame."""
    from capture.session import SessionWriter
    from postproc.gtwriter import write_joints, write_markers

    host_mocap = fit.host_ns(d.first_frame + np.arange(d.n_frames)).astype(np.int64)
    with SessionWriter(path, compression="zstd", fsync=False) as w:
        w.add_metadata("postproc", meta)
        write_markers(w, d, status, host_mocap)
        write_joints(w, Jc, flags, k_index, k_stamp, fidx + d.first_frame)


def _report(
    sdir,
    out_path,
    rep_dir,
    opt,
    mocap_path,
    raw,
    ms,
    cr,
    clocks,
    fit,
    al,
    fidx,
    flags,
    inside,
    long_fill_report,
    k_index,
    warnings,
    incomplete,
) -> dict:
    """Step 9: report/marker_availability.png and the quality report (returned; written by the caller)."""
    from capture.atomic import oserror_names
    from postproc.availability import joint_availability, summary_line
    from postproc.markerset import joint_markers
    from postproc.quality import plot_availability, quality_report
    from postproc.resample import FLAG_MISSING

    d = cr.data
    T = d.n_frames
    env, box, ff, ref, latency_report = (
        clocks["envelope"],
        clocks["box"],
        clocks["first_frame"],
        al["ref"],
        al["latency"],
    )
    with oserror_names(rep_dir):
        rep_dir.mkdir(exist_ok=True)
    png = rep_dir / "marker_availability.png"
    with oserror_names(png):
        plot_availability(cr.status, d.labels, d.rate_hz, png, title=f"{mocap_path.name}: marker status over time")
    q = quality_report(cr, ms)
    jf = flags
    ja = joint_availability(cr.status, d.labels, joint_markers(ms), fidx, flags, d.rate_hz, 1.0)
    if opt.progress:
        print(f"kinlab: {summary_line(ja)}", file=sys.stderr)
    return {
        "session": str(sdir),
        "mocap_file": str(mocap_path),
        "calibration": str(opt.calibration),
        "markerset": ms.name,
        "mocap": {
            "frames": T,
            "rate_hz": d.rate_hz,
            "first_frame": d.first_frame,
            "markers": d.n_markers,
            "notes": list(raw.notes),
        },
        "cleaning": cr.report,
        "quality": q,
        "latency": latency_report,
        "joint_availability": ja,
        "long_fill": long_fill_report,
        "swaps": [list(s) for s in cr.swaps],
        "phantom_columns": list(cr.phantom_columns),
        "clock": {
            "base": fit.method,
            "final": fit.to_dict(),
            "lower_envelope": env.to_dict(),
            "box_anchored": None if box is None else box.to_dict(),
            "first_frame": ff.to_dict(),
            "first_frame_minus_final_ms": (ff.offset_ns - fit.offset_ns - fit.refinement_ns) / 1e6,
            # host time of the file's first MOCAP frame by each method (refined = as aligned to the
            # Kinect frame stamps, which is what the ground truth uses)
            "first_frame_host_ns": fit.offset_ns,
            "first_frame_host_ns_envelope": env.offset_ns,
            "first_frame_host_ns_box": None if box is None else box.offset_ns,
            "first_frame_host_ns_firstframe": ff.offset_ns,
            "first_frame_host_ns_refined": fit.offset_ns + fit.refinement_ns,
            "drift_ppm": fit.drift_ppm,
            "kinect_stamp_offset_ms": (fit.refinement_ns / 1e6)
            if (box is not None and fit is not env and fit.refinement_ns)
            else None,
        },
        "refinement": None
        if ref is None
        else {
            "offset_ms": ref.offset_ns / 1e6,
            "sigma_ms": ref.sigma_ns / 1e6,
            "frames": ref.n_frames,
            "samples": ref.n_samples,
            "cost_at_zero_mm2": ref.cost_at_zero,
            "cost_at_best_mm2": ref.cost_at_best,
            "at_edge": ref.at_edge,
            "applied": fit.refinement_ns != 0.0,
            "sigma_boot_ms": ref.sigma_boot_ns / 1e6,
            "halves_ms": [h / 1e6 for h in ref.halves_offset_ns],
            "depth_only_ms": ref.depth_only_offset_ns / 1e6,
            "markers": ref.n_markers,
        },
        "kinect": {
            "frames": int(k_index.size),
            "outside_mocap": int((~inside).sum()),
            "joint_flags": {
                "measured": int((jf == 0).sum()),
                "spans_filled_gap": int((jf == 1).sum()),
                "missing": int((jf == FLAG_MISSING).sum()),
            },
        },
        "subject_file": str(sdir / sessionfiles.SUBJECT),
        "groundtruth": str(out_path),
        "availability_png": str(png),
        "warnings": warnings,
        "incomplete_inputs": incomplete,
    }


_UNREFINED = (
    "the clock is the sync-event fit alone, which leaves the Kinect stamps' USB latency (typically "
    "10–20 ms) in the alignment"
)


def refinement_verdict(ref, opt: Options, where: str) -> tuple[bool, list[str]]:
    """Whether the refinement ``ref`` (:class:`postproc.refine.Refinement`) is applied under ``opt``'s gate
    (σ ≤ ``refine_max_sigma_ms``, a warning above ``refine_warn_sigma_ms``), and the warnings to give
    (each naming ``where``, the capture file)."""
    from postproc.refine import MIN_HALF_FRAMES

    if ref.n_frames == 0 or not np.isfinite(ref.offset_ns):
        return False, [
            f"{where}: no depth frame overlaps the MOCAP recording with usable markers; the clock is left unrefined"
        ]
    if ref.n_frames < 2 * MIN_HALF_FRAMES:
        return False, [
            f"{where}: only {ref.n_frames} Kinect frames overlap the MOCAP recording (the depth-consistency "
            f"refinement needs ≥ 2×{MIN_HALF_FRAMES} = {2 * MIN_HALF_FRAMES} to check the two halves of the "
            f"trial against each other); not applied — {_UNREFINED}; record a longer trial, or make sure the "
            "MOCAP recording covers the Kinect trial"
        ]
    if ref.at_edge:
        return False, [
            f"{where}: depth-consistency refinement found no minimum inside ±{opt.search_s:g} s "
            f"(best {ref.offset_ns / 1e6:.1f} ms); the clock is left unrefined"
        ]
    if ref.n_samples < 100:
        return False, [f"{where}: only {ref.n_samples} marker samples with depth; refinement not applied"]
    if not (ref.sigma_ns <= opt.refine_max_sigma_ms * 1e6):
        return False, [
            f"{where}: depth-consistency refinement is not determined ({_sigma_parts(ref)} "
            f"> {opt.refine_max_sigma_ms:g} ms: the subject hardly moves, or the two halves of the "
            f"trial disagree); not applied — {_UNREFINED}"
        ]
    out = []
    if ref.sigma_ns > opt.refine_warn_sigma_ms * 1e6:
        out.append(
            f"{where}: depth-consistency refinement {ref.offset_ns / 1e6:+.1f} ms applied, but "
            f"uncertain ({_sigma_parts(ref)}); the alignment is good to about ±{ref.sigma_ns / 1e6:.0f} ms"
        )
    if not np.isfinite(ref.depth_only_offset_ns):
        out.append(
            f"{where}: depth-consistency refinement {ref.offset_ns / 1e6:+.1f} ms applied, but the depth-only "
            "check (the search on depth values alone, holes left out) found no minimum; σ lacks that check"
        )
    return True, out


def _sigma_parts(ref) -> str:
    """The refinement's σ and what it is made of, for a warning."""
    h = ", ".join(f"{x / 1e6:+.1f}" for x in ref.halves_offset_ns)
    return (
        f"σ {ref.sigma_ns / 1e6:.1f} ms: bootstrap {ref.sigma_boot_ns / 1e6:.1f} ms, halves {h} ms, "
        f"depth-only {ref.depth_only_offset_ns / 1e6:+.1f} ms"
    )


#: threads that decompress the capture's chunks during the scan: the scan is decompression (~60 %) and CRC (~25 %),
#: which release the GIL, so on 2 cores the scan and the cleaning share both instead of the scan keeping one
SCAN_THREADS = max(1, min(2, os.cpu_count() or 1))
SUBSAMPLE = 1  #: depth frames kept for the refinement at this subsampling (2 halves memory but costs accuracy)


def _scan_capture(reader, opt: Options, where: str, stop=None):
    """One pass over /mocap/sync and the depth topic.

    Returns (sync events, [(device frame index, stamp_ns)] of every depth frame, [(stamp_ns,
    depth (H, W) uint16)] of at most ``opt.refine_max_frames`` evenly spread depth frames).
    """
    from capture import msgs, topics
    from capture.images import image_array
    from capture.records import SyncEvent

    info = reader.topics.get(topics.DEPTH)
    n_depth = int(info.count) if info is not None and info.count else 0
    every = max(1, -(-n_depth // max(1, opt.refine_max_frames))) if n_depth else 2
    from postproc.capturescan import scan_split_capture

    # a recorder file with the depth frames in chunks of their own: only the chunks of the kept frames are read
    fast = scan_split_capture(
        reader, opt.refine, every, SCAN_THREADS, lambda i: _progress(i, None, "reading capture", opt), stop, SUBSAMPLE
    )
    if fast is not None:
        return fast
    events, seen, kept, fstamps = [], [], [], []
    # borrow: the depth images are views into their chunks' buffers; only the kept ones are copied (image_array).
    # SCAN_THREADS decompress and CRC-check the next chunks meanwhile (beside the cleaning in the main thread)
    it = reader.iter_messages([topics.SYNC, topics.DEPTH, topics.FRAME_STAMPS], borrow=True, threads=SCAN_THREADS)
    for m in _progress(it, None, "reading capture", opt):
        if stop is not None and stop.is_set():
            break
        if m.topic == topics.SYNC:
            events.append(SyncEvent.from_msg(m.msg))
            continue
        if m.topic == topics.FRAME_STAMPS:  # device timestamps, for the whole-recording clock fit
            s = m.msg
            fstamps.append((s.stream, int(s.frame_index), int(s.device_timestamp_us), int(s.host_receive_ns)))
            continue
        stamp = msgs.time_ns(m.msg.header.stamp)
        seen.append((int(m.sequence), stamp))
        if opt.refine and (len(seen) - 1) % every == 0:
            kept.append((stamp, np.ascontiguousarray(image_array(m.msg)[::SUBSAMPLE, ::SUBSAMPLE])))
    return events, seen, kept, fstamps


def _json_default(o: object) -> object:
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


class _FpsColumn:
    """Rich column: frames per second of a task."""

    def __init__(self) -> None:
        from rich.progress import ProgressColumn

        class _C(ProgressColumn):
            def render(self, task):
                from rich.text import Text

                return Text(f"{task.speed:5.0f} fps" if task.speed else "    - fps")

        self.col = _C()


def _progress(it, total: int | None, what: str, opt: Options):
    """Yield from ``it`` with a rich progress bar on stderr (frames, fps, ETA)."""
    if not opt.progress:
        yield from it
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(
        TextColumn(what),
        BarColumn(),
        MofNCompleteColumn(),
        _FpsColumn().col,
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as p:
        task = p.add_task(what, total=total)
        for x in it:
            yield x
            p.advance(task)
