"""postproc's capture scan on a recorder file with the depth frames in chunks of their own: the same result as
the full pass, from the small topics' chunks and the chunks of the kept frames only; any stamp record that does
not describe its frame, and the full pass is used."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from capture import topics
from capture.records import SyncEvent
from capture.sessionreader import SessionReader
from capture.sessionwriter import SessionWriter
from postproc.capturescan import scan_split_capture
from postproc.groundtruth import Options, _scan_capture


def _write(path: Path, split: bool, n: int = 30, bad_stamp: int | None = None, drop_stamp: int | None = None) -> None:
    """Depth + colour + stamps + 200 Hz sync events as the recorder writes them (stamp record = image header)."""
    rng = np.random.default_rng(11)
    with SessionWriter(path, compression="zstd", chunk_size=400_000, fsync=False, split_images=split) as w:
        for i in range(n):
            t = 7_000_000_000 + i * 33_333_333 + int(rng.integers(0, 2_000_000))
            st = t - 12_000_000 + int(rng.integers(-500, 500))
            d = rng.integers(500, 4500, (120, 160), dtype=np.uint16)
            c = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
            w.write_image(topics.DEPTH, d, encoding="16UC1", stamp_ns=st, log_time_ns=t, sequence=1000 + i)
            if i != drop_stamp:
                w.write_frame_stamp(
                    stream="depth",
                    frame_index=1000 + i,
                    device_timestamp_us=i * 33_333,
                    stamp_ns=st + (1 if i == bad_stamp else 0),
                    host_receive_ns=t,
                )
            w.write_image(topics.COLOR, c, encoding="rgb8", stamp_ns=st, log_time_ns=t + 400_000, sequence=1000 + i)
            w.write_frame_stamp(
                stream="color", frame_index=1000 + i, device_timestamp_us=i * 33_333, stamp_ns=st, host_receive_ns=t + 1
            )
            for k in range(7):
                f = 7 * i + k
                w.write_sync_event(SyncEvent("frame", t + k * 4_900_000, f, 10 * f, f"F {f}"))


def _same(a, b) -> bool:
    ev_a, seen_a, kept_a, fs_a = a
    ev_b, seen_b, kept_b, fs_b = b
    return (
        ev_a == ev_b
        and seen_a == seen_b
        and fs_a == fs_b
        and len(kept_a) == len(kept_b)
        and all(sa == sb and np.array_equal(xa, xb) for (sa, xa), (sb, xb) in zip(kept_a, kept_b))
    )


@pytest.mark.parametrize("max_frames", [7, 400])
def test_split_file_scan_equals_the_full_pass(tmp_path, max_frames):
    full, split = tmp_path / "full.mcap", tmp_path / "split.mcap"
    _write(full, False)
    _write(split, True)
    opt = Options(calibration=Path("unused.yaml"), progress=False, refine_max_frames=max_frames)
    with SessionReader(full) as r:
        assert scan_split_capture(r, True, 5, 0, iter) is None  # depth shares chunks with the sync events
        ref = _scan_capture(r, opt, str(full))
    with SessionReader(split) as r:
        every = max(1, -(-30 // max_frames))
        fast = scan_split_capture(r, True, every, 2, iter)
        assert fast is not None
        assert _same(fast, ref) and _same(_scan_capture(r, opt, str(split)), ref)
        assert len(fast[1]) == 30 and len(fast[2]) == -(-30 // every) and len(fast[0]) == 210
        no_refine = scan_split_capture(r, False, every, 0, iter)
        assert no_refine is not None and no_refine[2] == [] and no_refine[1] == ref[1]


@pytest.mark.parametrize("case", ["bad_stamp", "drop_stamp"])
def test_a_stamp_record_that_does_not_describe_its_frame_means_the_full_pass(tmp_path, case):
    """A kept frame whose stamp record's header stamp differs, or a depth frame without a stamp record: the fast
    scan declines (None) and _scan_capture gives what the full pass over every depth frame gives."""
    full, split = tmp_path / "full.mcap", tmp_path / "split.mcap"
    kw = {"bad_stamp": 10} if case == "bad_stamp" else {"drop_stamp": 13}
    _write(full, False, **kw)
    _write(split, True, **kw)
    opt = Options(calibration=Path("unused.yaml"), progress=False, refine_max_frames=6)  # every 5th: 0, 5, 10, ...
    with SessionReader(full) as r:
        ref = _scan_capture(r, opt, str(full))
    with SessionReader(split) as r:
        assert scan_split_capture(r, True, 5, 0, iter) is None
        assert _same(_scan_capture(r, opt, str(split)), ref)
