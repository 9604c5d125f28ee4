"""The drop ledger: every frame lost or late, per stream, with its reason.

Fed with each frame a device delivers and each frame the recorder had to treat
specially, it emits :class:`capture.records.DropRecord` runs (consecutive
indices of one stream and one reason merged), so the session holds, per stream,
"device frame indices expected vs written, each gap with its reason".

Reasons:
  ``device_gap``      the device's frame index jumped (the device or its driver
                      skipped frames before they reached the recorder)
  ``buffer_full``     policy drop-oldest: a frame was discarded from the full buffer
  ``late``            policy block: the buffer was full and the grab thread waited
                      before queuing the frame (the frame is written, but late, and
                      the device may have dropped frames meanwhile — see device_gap)
  ``write_failed``    the frame was in the buffer when writing stopped (disk full)
"""

from __future__ import annotations

from dataclasses import dataclass, field

from capture.records import DropRecord


@dataclass
class StreamTally:
    """Counts of one stream."""

    first_index: int | None = None
    last_index: int | None = None
    delivered: int = 0
    written: int = 0
    by_reason: dict[str, int] = field(default_factory=dict)

    @property
    def expected(self) -> int:
        """Frames the device index range says there were (first..last inclusive)."""
        if self.first_index is None or self.last_index is None:
            return 0
        return self.last_index - self.first_index + 1


class DropLedger:
    """Builds DropRecord runs; not thread-safe (each caller holds its own lock)."""

    def __init__(self) -> None:
        self.tally: dict[str, StreamTally] = {}
        self._open: dict[tuple[str, str], list[int]] = {}  # (stream, reason) -> [first, last, t]

    def _t(self, stream: str) -> StreamTally:
        return self.tally.setdefault(stream, StreamTally())

    def delivered(self, stream: str, index: int, host_time_ns: int, prev_index: int | None = None) -> list[DropRecord]:
        """A frame arrived from the device; returns a device_gap record if its index jumped.

        ``prev_index``: the device's previous index of this stream when it was
        counted under another name (background clip -> trial); default: this
        stream's last index.
        """
        t = self._t(stream)
        out = []
        prev = t.last_index if prev_index is None else prev_index
        if prev is not None and index > prev + 1:
            out.append(self._record(stream, prev + 1, index - 1, "device_gap", host_time_ns))
        if t.first_index is None:
            t.first_index = index
        t.last_index = index if t.last_index is None else max(t.last_index, index)
        t.delivered += 1
        return out

    def written(self, stream: str) -> None:
        self._t(stream).written += 1

    def _record(self, stream: str, first: int, last: int, reason: str, host_time_ns: int) -> DropRecord:
        n = last - first + 1
        by = self._t(stream).by_reason
        by[reason] = by.get(reason, 0) + n
        return DropRecord(stream, first, last, n, reason, host_time_ns)

    def mark(self, stream: str, index: int, reason: str, host_time_ns: int) -> list[DropRecord]:
        """One frame was dropped/late for ``reason``; consecutive ones merge. Returns closed runs."""
        key = (stream, reason)
        run = self._open.get(key)
        self._t(stream).by_reason[reason] = self._t(stream).by_reason.get(reason, 0) + 1
        if run is not None and index == run[1] + 1:
            run[1] = index
            return []
        out = self._close(key) if run is not None else []
        self._open[key] = [index, index, host_time_ns]
        return out

    def _close(self, key: tuple[str, str]) -> list[DropRecord]:
        run = self._open.pop(key)
        return [DropRecord(key[0], run[0], run[1], run[1] - run[0] + 1, key[1], run[2])]

    def flush(self) -> list[DropRecord]:
        """Close all open runs (call at the end of a recording)."""
        out: list[DropRecord] = []
        for key in list(self._open):
            out += self._close(key)
        return out

    def summary(self) -> dict[str, dict[str, int]]:
        """Per stream: first/last index, expected, delivered, written, per-reason counts."""
        out = {}
        for s, t in sorted(self.tally.items()):
            row = {
                "first_index": -1 if t.first_index is None else t.first_index,
                "last_index": -1 if t.last_index is None else t.last_index,
                "expected": t.expected,
                "delivered": t.delivered,
                "written": t.written,
                "missing": t.expected - t.written,
            }
            row.update({f"n_{k}": v for k, v in sorted(t.by_reason.items())})
            out[s] = row
        return out
