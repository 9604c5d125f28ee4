"""Depth/colour pairing statistics.

Each depth frame is paired with the colour frame nearest in (mapped) capture
time (the device timestamps: depth and colour share the device clock), if it
is within half a frame period and that colour frame is not nearer
to another depth frame (mutual nearest neighbours). With frame sync on, a
Kinect delivers matched pairs a few ms apart.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def pair_stats(depth_ns: npt.ArrayLike, color_ns: npt.ArrayLike, period_ns: float) -> dict[str, float]:
    """Pair depth and colour stamps.

    depth_ns : (Nd,) int64 capture stamps of depth frames, colour_ns : (Nc,) likewise.
    period_ns : nominal frame period; pairs must lie within period_ns / 2.
    Returns pairs, unpaired_depth, unpaired_color, dt_median_ms, dt_max_ms
    (|colour - depth| over pairs; NaN when no pairs).
    """
    d = np.sort(np.asarray(depth_ns, dtype=np.int64))
    c = np.sort(np.asarray(color_ns, dtype=np.int64))
    if d.size == 0 or c.size == 0:
        return {
            "pairs": 0,
            "unpaired_depth": int(d.size),
            "unpaired_color": int(c.size),
            "dt_median_ms": float("nan"),
            "dt_max_ms": float("nan"),
        }

    def nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(b, a), 1, b.size - 1) if b.size > 1 else np.zeros(a.size, int)
        if b.size == 1:
            return j
        left = np.abs(a - b[j - 1]) <= np.abs(b[j] - a)
        return np.where(left, j - 1, j)

    jd = nearest(d, c)  # for each depth, nearest colour
    jc = nearest(c, d)  # for each colour, nearest depth
    mutual = jc[jd] == np.arange(d.size)
    dt = np.abs(c[jd] - d)
    ok = mutual & (dt <= period_ns / 2)
    n = int(ok.sum())
    return {
        "pairs": n,
        "unpaired_depth": int(d.size - n),
        "unpaired_color": int(c.size - n),
        "dt_median_ms": float(np.median(dt[ok]) / 1e6) if n else float("nan"),
        "dt_max_ms": float(dt[ok].max() / 1e6) if n else float("nan"),
    }
