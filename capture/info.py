"""``kinlab info``: what a session file holds, computed from the file itself.

Everything is derived from the messages (frame stamps, ledger, events, sync
events), so a crashed file (no summary) is described as well as a complete one;
the ``recording`` metadata the recorder writes at the end is shown as written.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from capture import topics
from capture.pairing import pair_stats
from capture.records import DropRecord, FrameStamp, SessionEvent, SyncEvent

IMAGE_STREAMS = ("depth", "color", "background_depth", "background_color")


def _stream_summary(stamps: list, with_frames: bool) -> dict[str, Any]:
    idx = np.array([s.frame_index for s in stamps], dtype=np.int64)
    dev = np.array([s.device_timestamp_us for s in stamps], dtype=np.int64)
    host = np.array([s.host_receive_ns for s in stamps], dtype=np.int64)
    stamp = np.array([s.stamp_ns for s in stamps], dtype=np.int64)
    n = int(idx.size)
    out: dict[str, Any] = {"count": n}
    if n == 0:
        return out
    order = np.argsort(idx, kind="stable")
    idx_s = idx[order]
    expected = int(idx_s[-1] - idx_s[0] + 1)
    dur = (stamp.max() - stamp.min()) / 1e9
    out.update(
        first_index=int(idx_s[0]),
        last_index=int(idx_s[-1]),
        expected=expected,
        missing=expected - int(np.unique(idx_s).size),
        duplicates=int(n - np.unique(idx_s).size),
        first_device_timestamp_us=int(dev.min()),
        last_device_timestamp_us=int(dev.max()),
        duration_s=float(dur),
        fps=float((n - 1) / dur) if dur > 0 else float("nan"),
        device_fps=float((n - 1) / ((dev.max() - dev.min()) / 1e6)) if dev.max() > dev.min() else float("nan"),
        receive_latency_ms_median=float(np.median(host - stamp) / 1e6),
    )
    if with_frames:
        out["frames"] = [
            {"index": int(i), "device_timestamp_us": int(d), "stamp_ns": int(s), "log_time_ns": int(h)}
            for i, d, s, h in zip(idx, dev, stamp, host)
        ]
    return out


def summarise(path: str | Path, *, with_frames: bool = False) -> dict[str, Any]:
    """A JSON-able description of the session file at ``path`` (a session dir or .mcap)."""
    from capture.integrity import integrity_of
    from capture.sessionreader import SessionReader

    with SessionReader(path, tolerant=True) as r:
        tr = r.time_range
        # one pass over the small records (they share chunks with the images, so each pass
        # decompresses the whole file)
        stamps: list[FrameStamp] = []
        drops: list[DropRecord] = []
        events: list[SessionEvent] = []
        sync: list[SyncEvent] = []
        kinds: dict[str, tuple[Any, list[Any]]] = {
            topics.FRAME_STAMPS: (FrameStamp, stamps),
            topics.DROPS: (DropRecord, drops),
            topics.EVENTS: (SessionEvent, events),
            topics.SYNC: (SyncEvent, sync),
        }
        for m in r.iter_messages(list(kinds)):
            cls, dst = kinds[m.topic]
            dst.append(cls.from_msg(m.msg))
        by_stream: dict[str, list] = {}
        for s in stamps:
            by_stream.setdefault(s.stream, []).append(s)
        streams = {
            name: _stream_summary(by_stream.get(name, []), with_frames) for name in IMAGE_STREAMS if name in by_stream
        }
        per: dict[str, Counter] = {}
        for d in drops:
            per.setdefault(d.stream, Counter())[d.reason] += d.count
        sync_kinds = Counter(e.kind for e in sync)
        frames = [e for e in sync if e.kind == "frame"]
        fps_vals = [v["device_fps"] for v in streams.values() if v.get("count", 0) > 1]  # set when count > 1
        period = 1e9 / (np.nanmedian(fps_vals) if fps_vals and np.isfinite(np.nanmedian(fps_vals)) else 30.0)
        pairing = pair_stats(
            [s.device_timestamp_us * 1000 for s in by_stream.get("depth", [])],
            [s.device_timestamp_us * 1000 for s in by_stream.get("color", [])],
            period,
        )
        integ = integrity_of(r)
        if r.recovered and not r.topics and not r.metadata:
            from capture.errors import SessionCorruptError

            raise SessionCorruptError(
                f"{r.path}: nothing in it can be read (no complete record after the MCAP "
                "header); it is not a usable session file"
            )
        damaged = [d.describe(r._topic_of()) for d in r.damages if not d.tail]
        if damaged:
            note = (
                f"DAMAGED: {len(damaged)} unreadable byte ranges, skipped ({'; '.join(damaged[:3])});"
                f" run `kinlab repair {r.path} -o NEW.mcap` to copy every readable chunk"
            )
        elif r.recovered:
            note = (
                "file has no summary (writer killed or disk full)"
                if not r.summary_damaged
                else "the file's summary is damaged"
            ) + ": read up to its last complete chunk; run `kinlab repair` for an indexed copy"
        else:
            note = integ.problem or ""
        out = {
            "file": str(r.path),
            "size_bytes": r.path.stat().st_size,
            "complete": (not r.recovered) and not damaged and integ.complete,
            "damaged": damaged,
            "integrity": integ.to_dict(),
            "note": note,
            "duration_s": 0.0 if tr is None else (tr[1] - tr[0]) / 1e9,
            "topics": {t: {"type": i.typename, "count": i.count} for t, i in sorted(r.topics.items())},
            "streams": streams,
            "drops": {s: dict(c) for s, c in sorted(per.items())},
            "drop_records": len(drops),
            "pairing": pairing,
            "sync": {
                "events": len(sync),
                "kinds": dict(sync_kinds),
                "first_mocap_frame": frames[0].mocap_frame if frames else None,
                "last_mocap_frame": frames[-1].mocap_frame if frames else None,
                "trigger_host_time_ns": next((e.host_time_ns for e in sync if e.kind == "trigger"), None),
            },
            "events": [
                {"host_time_ns": e.host_time_ns, "level": e.level, "code": e.code, "text": e.text} for e in events
            ],
            "metadata": r.metadata,
        }
    return out


def format_text(s: dict[str, Any]) -> str:
    """Human-readable form of :func:`summarise`'s result."""
    lines = [
        f"{s['file']}  ({s['size_bytes'] / 1e6:.1f} MB, "
        f"{'complete' if s['complete'] else ('DAMAGED' if s.get('damaged') else 'NOT complete')})",
    ]
    if s["note"]:
        lines.append(f"  note: {s['note']}")
    meta = s["metadata"]
    sess = meta.get("session", {})
    if sess:
        lines.append("  session: " + ", ".join(f"{k}={v}" for k, v in sess.items()))
    dev = meta.get("device", {})
    if dev:
        lines.append(
            f"  device: {dev.get('spec', '')} ({dev.get('name', '')}, serial {dev.get('serial', '') or '-'})"
            + (f"; depth registration: {dev['depth_registration']}" if "depth_registration" in dev else "")
        )
    prov = meta.get("provenance", {})
    if prov:  # an imported recording (kinlab import): whose data, from which files, under which terms
        lines.append(
            f"  provenance: {prov.get('dataset', '')} ({prov.get('source_files', '')});"
            f" licence: {prov.get('licence', '') or '-'}"
        )
    lines.append(f"  duration: {s['duration_s']:.3f} s")
    lines.append("  streams:")
    for name, v in s["streams"].items():
        if not v.get("count"):
            continue
        lines.append(
            f"    {name:<17} {v['count']:6d} frames  index {v['first_index']}..{v['last_index']}"
            f" (missing {v['missing']})  {v['fps']:.2f} fps (device clock {v['device_fps']:.2f})  device ts {v['first_device_timestamp_us']}"
            f"..{v['last_device_timestamp_us']} us"
        )
    p = s["pairing"]
    lines.append(
        f"  pairing: {p['pairs']} depth/colour pairs, unpaired depth {p['unpaired_depth']},"
        f" colour {p['unpaired_color']}, |dt| median {p['dt_median_ms']:.2f} ms max {p['dt_max_ms']:.2f} ms"
    )
    if s["drops"]:
        lines.append(
            "  drops: "
            + "; ".join(f"{st}: " + ", ".join(f"{k} {n}" for k, n in c.items()) for st, c in s["drops"].items())
        )
    else:
        lines.append("  drops: none")
    sy = s["sync"]
    lines.append(
        f"  MOCAP sync: {sy['events']} events {sy['kinds'] or ''}"
        + (
            f", MOCAP frames {sy['first_mocap_frame']}..{sy['last_mocap_frame']}"
            if sy["first_mocap_frame"] is not None
            else ""
        )
    )
    lines.append("  topics:")
    for t, v in s["topics"].items():
        lines.append(f"    {t:<40} {v['count']:7d}  {v['type']}")
    if s["events"]:
        lines.append("  events:")
        for e in s["events"]:
            lines.append(f"    [{e['level']}] {e['code']}: {e['text']}")
    rec = meta.get("recording")
    if rec:
        lines.append(f"  stopped: {rec.get('stop_reason', '')} ({rec.get('stop_text', '')})")
    return "\n".join(lines)
