"""Per-trial MOCAP quality: availability per marker, gaps, what cleaning did; the best-of-trials score.

Thesis §6.4.3: "From the three trials for each motion, the best one is selected based
on MOCAP quality." kinlab's score (:func:`trial_score`) is the percentage of joint-marker
samples that are *measured* (not rejected, not filled) after cleaning, minus a penalty for
the longest gap left unfilled; higher is better.
"""

from __future__ import annotations

import numpy as np

from postproc.markers import MarkerData
from postproc.runs import longest_run, runs


def availability_summary(d: MarkerData) -> dict:
    """Per-marker availability of a raw recording: percent present, number of gaps, longest gap."""
    v = d.valid()
    per = []
    for k, name in enumerate(d.labels):
        gaps = runs(~v[:, k])
        per.append({"marker": name, "percent_present": round(100.0 * float(v[:, k].mean()) if v.shape[0] else 0.0, 2),
                    "gaps": len(gaps), "longest_gap_frames": max((b - a for a, b in gaps), default=0)})
    return {"percent_present": 100.0 * float(v.mean()) if v.size else 0.0, "per_marker": per,
            "longest_gap_frames": max((longest_run(~v[:, k]) for k in range(v.shape[1])), default=0)}
