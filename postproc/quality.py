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
        per.append(
            {
                "marker": name,
                "percent_present": round(100.0 * float(v[:, k].mean()) if v.shape[0] else 0.0, 2),
                "gaps": len(gaps),
                "longest_gap_frames": max((b - a for a, b in gaps), default=0),
            }
        )
    return {
        "percent_present": 100.0 * float(v.mean()) if v.size else 0.0,
        "per_marker": per,
        "longest_gap_frames": max((longest_run(~v[:, k]) for k in range(v.shape[1])), default=0),
    }


def quality_report(cr, ms=None) -> dict:
    """Quality summary of a cleaned trial (:class:`postproc.clean.CleanResult`): per marker percent
    measured / filled / missing, longest gap left, phantoms rejected, and the trial score."""
    from postproc.status import FILLED, MEASURED_LIKE, Status

    st = cr.status
    T, K = st.shape
    meas = np.isin(st, [int(s) for s in MEASURED_LIKE])
    fill = np.isin(st, [int(s) for s in FILLED])
    miss = (st == Status.MISSING) | (st == Status.REJECTED)
    per = []
    for k, name in enumerate(cr.data.labels):
        per.append(
            {
                "marker": name,
                "percent_measured": round(100.0 * float(meas[:, k].mean()), 2),
                "percent_filled": round(100.0 * float(fill[:, k].mean()), 2),
                "percent_missing": round(100.0 * float(miss[:, k].mean()), 2),
                "rejected": int(cr.rejected[:, k].sum()),
                "longest_gap_frames": longest_run(~meas[:, k]),
                "longest_unfilled_gap_frames": longest_run(miss[:, k]),
            }
        )
    return {
        "per_marker": per,
        "percent_measured": round(100.0 * float(meas.mean()), 3),
        "percent_filled": round(100.0 * float(fill.mean()), 3),
        "percent_missing": round(100.0 * float(miss.mean()), 3),
        "phantom_columns_rejected": len(cr.phantom_columns),
        "score": trial_score(cr, ms),
    }


def trial_score(cr, ms=None) -> float:
    """Best-of-trials score (higher is better): percent of joint-marker samples measured after
    cleaning, minus 10 points per second of the longest unfilled joint-marker gap."""
    from postproc.status import MEASURED_LIKE, Status

    labels = cr.data.labels
    cols = [labels.index(m) for m in ms.markers if m in labels] if ms is not None else list(range(len(labels)))
    if not cols:
        return 0.0
    st = cr.status[:, cols]
    meas = np.isin(st, [int(s) for s in MEASURED_LIKE])
    miss = (st == Status.MISSING) | (st == Status.REJECTED)
    longest = max(longest_run(miss[:, k]) for k in range(len(cols)))
    return round(100.0 * float(meas.mean()) - 10.0 * longest / cr.data.rate_hz, 3)


def plot_availability(status: np.ndarray, labels: tuple[str, ...], rate_hz: float, path, title: str = "") -> None:
    """PNG of per-marker sample status over time (measured / filled by method / rejected / missing)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from postproc.status import Status

    colors = {
        Status.MISSING: "#d62728",
        Status.MEASURED: "#2ca02c",
        Status.SPLINE: "#1f77b4",
        Status.RIGID: "#9467bd",
        Status.PATTERN: "#17becf",
        Status.REJECTED: "#000000",
        Status.SWAPPED: "#ff7f0e",
        Status.PCA: "#bcbd22",
    }
    cmap = ListedColormap([colors[s] for s in Status])
    T, K = status.shape
    fig, ax = plt.subplots(figsize=(12, max(3.0, 0.18 * K + 1.5)), dpi=100)
    ax.imshow(
        status.T,
        aspect="auto",
        interpolation="nearest",
        cmap=cmap,
        vmin=-0.5,
        vmax=len(Status) - 0.5,
        extent=(0, T / rate_hz, K - 0.5, -0.5),
    )
    ax.set_yticks(range(K))
    ax.set_yticklabels(labels, fontsize=7)
    ax.set_xlabel("time (s, MOCAP clock)")
    ax.set_title(title)
    ax.legend(
        handles=[Patch(color=colors[s], label=s.name.lower()) for s in Status],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.08 if K > 20 else -0.2),
        ncol=len(Status),
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
