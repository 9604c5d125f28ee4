"""Quick QC of one recorded trial, in seconds, while the subject is still in the room.

One streaming pass over ``capture.mcap`` (no MOCAP post-processing):

- frames: depth frames written vs the device index range (first..last), drop records by reason;
- MOCAP link: frame reports received vs expected (``rate × (stop − trigger)`` on the host
  clock the reports were received on; missing report numbers), a ``lost`` link;
- the person: the tracker's own foreground (:func:`tracker.detect.foreground`, background
  subtraction against the session's background clip, §5.2.4) on every ``step``-th trial
  frame (default ≈ 10 Hz): the share of checked frames where the body touches the border of the
  sensor's field of view (:func:`field_of_view`; which edge: top = hands or head above the image, left/right = hands out to the
  side, bottom = feet) and the longest stretch without a person;
- MOCAP coverage when the vendor file (``mocap.trc`` / ``mocap.c3d``) is already beside the
  capture: the share of marker samples present.

The verdict is one line: ``OK`` or ``REDO suggested: <reasons>`` (thresholds in
:class:`QCLimits`). The report is written to ``SESSION/qc.json`` beside the capture.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from capture.jsonsafe import json_safe
from station.errors import StationError

QC_FILE = "qc.json"
BAD_STOPS = ("device_stopped", "device_stalled", "disk_full", "write_error", "grab_error")


@dataclass(frozen=True)
class QCLimits:
    """When a trial should be recorded again."""

    max_dropped_share: float = 0.01  # of the depth frames the device index range says there were
    max_border_share: float = 0.05  # of the checked frames, the body touching the image border
    max_absent_s: float = 1.0  # longest stretch without a person in view
    max_sync_missing_share: float = 0.02  # MOCAP frame reports missing
    # reports still on their way over the serial link when the trial stopped (no gap in their frame
    # numbers, just not yet received): a short take on a busy host ended 2 of ~66 short
    sync_in_flight: int = 3
    min_mocap_coverage: float = 0.90  # share of marker samples present in the vendor file
    border_px: int = 3  # a body pixel this close to an edge touches the border
    qc_rate_hz: float = 10.0  # frames checked per second of trial


@dataclass(frozen=True)
class QCReport:
    """Quick QC of one session (see module docstring); times in seconds."""

    session: str
    complete: bool
    stop_reason: str
    duration_s: float
    depth_written: int
    depth_expected: int
    dropped: int
    late: int
    mocap_configured: bool
    sync_frames: int
    sync_expected: int
    sync_missing: int
    mocap_lost: str
    frames_checked: int
    border_share: float | None
    border_edges: dict[str, int]
    person_share: float | None
    absent_max_s: float | None
    mocap_coverage: float | None
    verdict: str  # 'ok' | 'redo'
    reasons: tuple[str, ...]
    notes: tuple[str, ...] = ()
    qc_seconds: float = 0.0

    @property
    def line(self) -> str:
        return "OK" if self.verdict == "ok" else "REDO suggested: " + "; ".join(self.reasons)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["line"] = self.line
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> QCReport:
        d = {k: v for k, v in d.items() if k != "line"}
        d["reasons"], d["notes"] = tuple(d["reasons"]), tuple(d.get("notes", ()))
        return cls(**d)


def field_of_view(bg_frames: np.ndarray) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1) inclusive: the rows and columns where the sensor measures depth.

    bg_frames : (T, H, W) uint16 mm of the background clip. Registered Kinect depth has an
    invalid band along the top and left (the depth camera sees less than the colour camera),
    so "the image border" is the border of the rows/columns valid in most background pixels.
    """
    valid = (np.asarray(bg_frames) > 0).mean(axis=0)
    rows = np.flatnonzero(valid.mean(axis=1) > 0.5)
    cols = np.flatnonzero(valid.mean(axis=0) > 0.5)
    H, W = valid.shape
    if rows.size == 0 or cols.size == 0:
        return 0, H - 1, 0, W - 1
    return int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])


def _edges(mask: np.ndarray, fov: tuple[int, int, int, int], px: int) -> list[str]:
    """Edges of the field of view (within ``px``) that the body mask (H, W) bool reaches."""
    r0, r1, c0, c1 = fov
    out = []
    if mask[: r0 + px].any():
        out.append("top")
    if mask[r1 - px + 1 :].any():
        out.append("bottom")
    if mask[:, : c0 + px].any():
        out.append("left")
    if mask[:, c1 - px + 1 :].any():
        out.append("right")
    return out


def quick_qc(session: str | Path, limits: QCLimits = QCLimits(), mocap_rate_hz: float | None = None) -> QCReport:
    """QC of the session folder (or capture.mcap) ``session``; see module docstring."""
    from capture import topics
    from capture.errors import CaptureError
    from capture.images import image_array
    from capture.records import DropRecord, SyncEvent
    from capture.sessionreader import SessionReader
    from tracker.detect import DetectConfig, background_model, foreground

    t0 = time.monotonic()
    try:
        reader = SessionReader(session)
    except CaptureError as exc:
        raise StationError(f"quick QC: {exc}") from None
    cfg = DetectConfig()
    with reader as r:
        meta = r.metadata
        rec = meta.get("recording", {})
        mocap_meta = meta.get("mocap", {})
        rate = mocap_rate_hz or float(mocap_meta.get("mocap_rate_hz") or 0) or None
        fps = float(meta.get("device", {}).get("fps") or 30.0)
        step = max(1, int(round(fps / limits.qc_rate_hz)))
        bg_frames: list[np.ndarray] = []
        bg = None
        seqs: list[int] = []
        times: list[int] = []
        present: list[bool] = []
        border = 0
        edges: dict[str, int] = {}
        sync: list[SyncEvent] = []
        late = 0
        checked = 0
        want = [topics.BG_DEPTH, topics.DEPTH, topics.SYNC, topics.DROPS]
        try:
            for m in r.iter_messages(want):
                if m.topic == topics.BG_DEPTH:
                    if len(bg_frames) < 30:
                        bg_frames.append(image_array(m.msg))
                elif m.topic == topics.DEPTH:
                    seqs.append(m.sequence)
                    if (len(seqs) - 1) % step:
                        continue
                    if bg is None and bg_frames:
                        bg = background_model(np.stack(bg_frames))
                        fov = field_of_view(np.stack(bg_frames))
                    if bg is None:
                        continue
                    mask, _ = foreground(image_array(m.msg), bg, cfg)
                    checked += 1
                    times.append(m.log_time_ns)
                    has = bool(mask.any())
                    present.append(has)
                    if has:
                        e = _edges(mask & (bg > 0), fov, limits.border_px)  # not the flicker where bg never measured
                        if e:
                            border += 1
                            for k in e:
                                edges[k] = edges.get(k, 0) + 1
                elif m.topic == topics.SYNC:
                    sync.append(SyncEvent.from_msg(m.msg))
                elif m.topic == topics.DROPS:
                    d = DropRecord.from_msg(m.msg)
                    if d.reason == "late" and not d.stream.startswith("background"):
                        late += d.count
        except CaptureError as exc:
            raise StationError(f"quick QC of {r.path}: {exc}") from None
        complete = not r.recovered
        path = r.path
    reasons: list[str] = []
    notes: list[str] = []
    stop = rec.get("stop_reason", "") if complete else "crashed (no summary)"
    if not complete:
        reasons.append("the recording did not close (crash): its end is missing")
    elif stop in BAD_STOPS:
        reasons.append(f"recording stopped early ({stop}: {rec.get('stop_text', '')})")
    written = len(seqs)
    expected = (max(seqs) - min(seqs) + 1) if seqs else 0
    dropped = expected - written
    if written == 0:
        reasons.append("no depth frame recorded")
    elif dropped > limits.max_dropped_share * expected:
        reasons.append(f"{dropped} of {expected} depth frames dropped ({100 * dropped / expected:.1f} %)")
    duration = float(rec.get("duration_s") or 0.0)
    # MOCAP link
    configured = mocap_meta.get("spec", "none") not in ("", "none")
    frames = [e for e in sync if e.kind == "frame"]
    trig = next((e for e in sync if e.kind == "trigger"), None)
    lost = next((e for e in sync if e.kind == "lost"), None)
    end = next((e for e in sync if e.kind == "stop"), None)
    sync_expected = missing = 0
    if configured:
        if not rate and len(frames) > 10 and frames[-1].host_time_ns > frames[0].host_time_ns:
            # not given: the reports' own frame numbers over their receive times
            rate = (frames[-1].mocap_frame - frames[0].mocap_frame) / (
                (frames[-1].host_time_ns - frames[0].host_time_ns) / 1e9
            )
            notes.append(f"MOCAP rate not given: {rate:.0f} Hz from the frame reports (kinlab qc --mocap-rate)")
        if rate and frames:
            # from the first report (the MOCAP clock starts a little after the trigger) to the stop
            t_end = (
                end.host_time_ns
                if end is not None and end.host_time_ns > frames[0].host_time_ns
                else frames[-1].host_time_ns
            )
            sync_expected = 1 + int(rate * (t_end - frames[0].host_time_ns) / 1e9)
        if frames:
            nums = sorted({e.mocap_frame for e in frames})
            missing = (nums[-1] - nums[0] + 1) - len(nums)
        if trig is None:
            reasons.append("MOCAP: the trigger was never acknowledged")
        if lost is not None:
            reasons.append(f"MOCAP link lost during the trial ({lost.text})")
        elif not frames:
            reasons.append("MOCAP: the sync box sent no frame reports (is the MOCAP system running and armed?)")
        elif sync_expected and (sync_expected - len(frames)) > max(
            limits.max_sync_missing_share * sync_expected, limits.sync_in_flight
        ):
            reasons.append(f"MOCAP: {len(frames)} of ≈{sync_expected} frame reports received")
        elif missing > limits.max_sync_missing_share * (len(frames) + missing):
            reasons.append(f"MOCAP: {missing} frame reports missing")
    # the person
    border_share = person_share = absent = None
    if checked:
        border_share = border / checked
        person_share = float(np.mean(present))
        period = step / fps
        longest = run = 0
        for has in present:
            run = 0 if has else run + 1
            longest = max(longest, run)
        absent = longest * period
        if border_share > limits.max_border_share:
            what = {
                "top": "head or hands above the image",
                "bottom": "feet below the image",
                "left": "a hand or the body out at the left",
                "right": "a hand or the body out at the right",
            }
            order = sorted(edges.items(), key=lambda kv: -kv[1])
            reasons.append(
                f"the person touches the image border in {100 * border_share:.0f} % of frames ("
                + ", ".join(f"{what[k]}: {v}" for k, v in order)
                + ")"
            )
        if absent > limits.max_absent_s:
            reasons.append(f"no person in view for {absent:.1f} s")
    elif written:
        notes.append("no background clip: person and border not checked (record with background_s > 0)")
    # vendor file
    coverage = None
    folder = path.parent
    vendor = next((folder / n for n in ("mocap.trc", "mocap.c3d") if (folder / n).is_file()), None)
    if vendor is not None:
        from capture.mocapfile import read_mocap

        try:
            md = read_mocap(vendor)
            coverage = float(np.isfinite(md.positions[..., 0]).mean()) if md.positions.size else 0.0
            if coverage < limits.min_mocap_coverage:
                reasons.append(f"MOCAP file {vendor.name}: only {100 * coverage:.0f} % of marker samples present")
        except CaptureError as exc:
            notes.append(f"MOCAP file {vendor.name} not readable: {exc}")
    return QCReport(
        session=str(folder),
        complete=complete,
        stop_reason=stop,
        duration_s=duration,
        depth_written=written,
        depth_expected=expected,
        dropped=dropped,
        late=late,
        mocap_configured=configured,
        sync_frames=len(frames),
        sync_expected=sync_expected,
        sync_missing=missing,
        mocap_lost=lost.text if lost is not None else "",
        frames_checked=checked,
        border_share=border_share,
        border_edges=edges,
        person_share=person_share,
        absent_max_s=absent,
        mocap_coverage=coverage,
        verdict="redo" if reasons else "ok",
        reasons=tuple(reasons),
        notes=tuple(notes),
        qc_seconds=time.monotonic() - t0,
    )


def write_report(rep: QCReport, folder: str | Path) -> Path:
    p = Path(folder) / QC_FILE
    tmp = p.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(json_safe(rep.to_dict()), indent=1))
    tmp.replace(p)
    return p


def read_report(folder: str | Path) -> QCReport | None:
    p = Path(folder) / QC_FILE
    if not p.is_file():
        return None
    try:
        return QCReport.from_dict(json.loads(p.read_text()))
    except (ValueError, TypeError, KeyError):
        return None


def format_report(rep: QCReport) -> str:
    lines = [
        f"{rep.session}: {rep.line}",
        f"  frames: {rep.depth_written} depth of {rep.depth_expected} expected, {rep.dropped} dropped,"
        f" {rep.late} late; {rep.duration_s:.1f} s; stop: {rep.stop_reason}",
    ]
    if rep.mocap_configured:
        lines.append(
            f"  MOCAP: {rep.sync_frames} frame reports (expected ≈{rep.sync_expected}),"
            f" {rep.sync_missing} missing" + (f"; link lost: {rep.mocap_lost}" if rep.mocap_lost else "")
        )
    if rep.border_share is not None and rep.person_share is not None:
        lines.append(
            f"  person: in view in {100 * rep.person_share:.0f} % of {rep.frames_checked} checked frames,"
            f" touching the border in {100 * rep.border_share:.0f} %"
            + (f" ({', '.join(f'{k} {v}' for k, v in rep.border_edges.items())})" if rep.border_edges else "")
            + f"; longest stretch without a person {rep.absent_max_s:.1f} s"
        )
    if rep.mocap_coverage is not None:
        lines.append(f"  MOCAP file: {100 * rep.mocap_coverage:.1f} % of marker samples present")
    for n in rep.notes:
        lines.append(f"  note: {n}")
    lines.append(f"  (quick QC took {rep.qc_seconds:.1f} s)")
    return "\n".join(lines)
