"""Where the subject's head is in each colour frame of a trial: ground truth first, else the tracker.

Both sources are JointSet topics (``groundtruth.mcap`` ``/groundtruth/joints``, ``tracking.mcap``
``/tracker/joints``: 14 joints, camera frame, metres, one set per depth frame). A colour frame takes
the set whose stamp is nearest to its own, within :data:`MAX_DT_NS`; its head is ``H`` if finite.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from capture import topics
from capture.sessionfiles import GROUNDTRUTH, TRACKING

MAX_DT_NS = 20_000_000  # 20 ms: well within one 30 fps frame period either way


@dataclass(frozen=True)
class JointTrack:
    """One source's joints: stamps (T,) int64 ns, H and N (T, 3) metres (NaN where missing)."""

    source: str  # "groundtruth" | "tracking"
    stamps: np.ndarray
    H: np.ndarray
    N: np.ndarray

    def head_at(self, stamp_ns: int) -> np.ndarray | None:
        """H (3,) at the set nearest ``stamp_ns`` (within MAX_DT_NS), None if none or not finite."""
        if self.stamps.size == 0:
            return None
        i = int(np.searchsorted(self.stamps, stamp_ns))
        best = None
        for j in (i - 1, i):
            if 0 <= j < self.stamps.size and abs(int(self.stamps[j]) - stamp_ns) <= MAX_DT_NS:
                if best is None or abs(int(self.stamps[j]) - stamp_ns) < abs(int(self.stamps[best]) - stamp_ns):
                    best = j
        if best is None or not np.all(np.isfinite(self.H[best])):
            return None
        return self.H[best]


def read_track(path: Path, source: str) -> JointTrack | None:
    """The joint track of one file (None if the file is absent)."""
    from capture.sessionreader import SessionReader

    if not Path(path).is_file():
        return None
    topic = topics.GT_JOINTS if source == "groundtruth" else topics.TRACK_JOINTS
    st, H, N = [], [], []
    with SessionReader(path) as r:
        for m in r.iter_messages([topic]):
            names = list(m.msg.names)
            xyz = np.stack([np.asarray(m.msg.x, float), np.asarray(m.msg.y, float), np.asarray(m.msg.z, float)], -1)
            st.append(int(m.msg.stamp_ns))
            H.append(xyz[names.index("H")] if "H" in names else np.full(3, np.nan))
            N.append(xyz[names.index("N")] if "N" in names else np.full(3, np.nan))
    o = np.argsort(np.asarray(st, np.int64), kind="stable")
    return JointTrack(
        source,
        np.asarray(st, np.int64)[o],
        np.asarray(H, float).reshape(-1, 3)[o],
        np.asarray(N, float).reshape(-1, 3)[o],
    )


def trial_tracks(sdir: Path) -> list[JointTrack]:
    """The trial's head sources in order of preference (ground truth, tracking), those present."""
    out = []
    for name, src in ((GROUNDTRUTH, "groundtruth"), (TRACKING, "tracking")):
        t = read_track(Path(sdir) / name, src)
        if t is not None:
            out.append(t)
    return out


def head_for(tracks: list[JointTrack], stamp_ns: int) -> tuple[np.ndarray, JointTrack] | None:
    """(H, its track) of the first source that has a head at ``stamp_ns``; None where none has."""
    for t in tracks:
        h = t.head_at(stamp_ns)
        if h is not None:
            return h, t
    return None
