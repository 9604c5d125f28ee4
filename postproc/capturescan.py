"""The capture scan of a recorder file whose image topics have chunks of their own (issue 15 item 5).

Post-processing needs from capture.mcap: the MOCAP sync events (``/mocap/sync``), the frame stamps
(``/kinect/frame_stamps``), the device frame index and header stamp of *every* depth frame, and the pixels of
at most ``refine_max_frames`` evenly spread depth frames (the depth-consistency refinement / latency check);
nothing of the colour frames. The recorder (``capture/recorder.py``, ``_write_item``) writes each frame's
FrameStamp from the same values as the image: ``frame_index`` = the image's MCAP ``sequence``, ``stamp_ns`` =
its header stamp, ``host_receive_ns`` = its MCAP ``log_time``. When the depth frames sit in chunks of their own
(``SessionWriter(split_images=True)``, the recorder's layout since issue 15), the depth frames' indices and
stamps are therefore taken from the frame stamps, matched one to one by log time against the depth channel's
MessageIndex records (every depth message's log time, read without decompressing a chunk), and only the chunks
that hold a frame the refinement keeps are decompressed (each of them CRC-checked in full). Every kept frame is
checked against its stamp record (index, header stamp); any disagreement, or a file in another layout, and the
scan returns None: the caller then reads every depth frame itself (:func:`postproc.groundtruth._scan_capture`),
so the result is always what that full pass gives.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

_MASK = 0xFFFFFFFF  #: an MCAP sequence is 32 bits (SessionWriter masks the device frame index)


def scan_split_capture(
    reader: Any,
    refine: bool,
    every: int,
    threads: int,
    wrap: Callable[[Iterable], Iterator],
    stop: Any = None,
    subsample: int = 1,
) -> tuple[list, list, list, list] | None:
    """(sync events, [(frame index, stamp_ns)] of every depth frame, [(stamp_ns, depth (H, W) uint16)] of every
    ``every``-th depth frame when ``refine``, frame stamps) as :func:`postproc.groundtruth._scan_capture` returns
    them, reading only the small topics' chunks and the depth chunks that hold a kept frame; None where the file
    does not allow it (not read through an index, depth sharing chunks with the small topics, stamps that do not
    match the depth frames one to one): then scan the whole file."""
    from capture import msgs, topics
    from capture.images import image_array
    from capture.records import SyncEvent

    chunks = reader.chunk_topics()
    if not chunks:
        return None
    small = {topics.SYNC, topics.FRAME_STAMPS}
    if any(topics.DEPTH in t and (t & small) for t in chunks):
        return None  # the old layout: one pass over the shared chunks reads everything once
    depth_lt = reader.index_log_times(topics.DEPTH)
    if depth_lt is None:
        return None
    events: list = []
    fstamps: list = []
    depth_st: list[tuple[int, int, int]] = []  # (frame index, stamp_ns, host_receive_ns) of the depth stream
    for m in wrap(reader.iter_messages([topics.SYNC, topics.FRAME_STAMPS], threads=threads)):
        if stop is not None and stop.is_set():
            return events, [], [], fstamps
        if m.topic == topics.SYNC:
            events.append(SyncEvent.from_msg(m.msg))
            continue
        s = m.msg
        fstamps.append((s.stream, int(s.frame_index), int(s.device_timestamp_us), int(s.host_receive_ns)))
        if s.stream == "depth":
            depth_st.append((int(s.frame_index), int(s.stamp_ns), int(s.host_receive_ns)))
    # one stamp record per depth frame, by log time (both in log-time order; equal log times would be ambiguous)
    host = [h for _i, _s, h in depth_st]
    if sorted(depth_lt) != host or len(set(host)) != len(host):
        return None
    seen = [(i & _MASK, st) for i, st, _h in depth_st]
    kept: list = []
    if refine and seen:
        pos = {depth_st[p][2]: p for p in range(0, len(seen), every)}
        got = {}
        it = reader.iter_messages([topics.DEPTH], borrow=True, threads=threads, log_times=pos)
        for m in wrap(it):
            if stop is not None and stop.is_set():
                return events, seen, [], fstamps
            p = pos.get(m.log_time_ns)
            stamp = msgs.time_ns(m.msg.header.stamp)
            if p is None or p in got or (int(m.sequence), stamp) != seen[p]:
                return None  # the stamp record does not describe this frame: read every depth frame instead
            got[p] = (stamp, np.ascontiguousarray(image_array(m.msg)[::subsample, ::subsample]))
        if len(got) != len(pos):
            return None
        kept = [got[p] for p in sorted(got)]
    return events, seen, kept, fstamps
