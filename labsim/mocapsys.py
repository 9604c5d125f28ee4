"""What a marker MOCAP system reports, given the true marker trajectories (thesis §6.4.1, §6.4.3).

The true trajectories come from the body (labsim.body) or a board (labsim.calibscene);
which samples a real system would lose comes from the scene (labsim.mocapcams:
a marker needs ``min_cameras`` MOCAP cameras with a free line of sight). This module
adds what the MOCAP software does to them:

- sub-millimetre Gaussian noise per sample (``noise_mm``, isotropic);
- dropouts: every sample without a free line of sight is missing, plus short random
  flickers (``flicker_rate_hz`` per marker, ``flicker_mean_frames`` long);
- phantom (ghost) markers: extra unlabelled trajectories (``phantom_rate_hz`` per
  trial-second, each ``phantom_mean_frames`` long) near the subject or in the
  volume, written as extra columns ``Unlabeled01…`` (as a labelling software leaves them);
- label swaps: the trajectories of two markers of one joint pair (or of the left/right
  counterpart) exchange labels for a stretch of frames (``swap_rate_per_min``).

API
---
``MocapNoiseModel`` (frozen dataclass of the rates above) and
``observe(true_xyz, visible, names, model, rng) -> MocapObservation`` with
``true_xyz`` (T, K, 3) mm, ``visible`` (T, K) bool. The observation holds the
exported arrays (T, K + P, 3) with NaN for missing, the column names, and the log of
every injected fault (``injections``: list of dicts, JSON-ready) for ``truth/``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from labsim.errors import LabsimError


@dataclass(frozen=True)
class MocapNoiseModel:
    """Fault and noise rates of the MOCAP system (see module docstring)."""

    noise_mm: float = 0.35
    flicker_rate_hz: float = 0.05
    flicker_mean_frames: float = 6.0
    phantom_rate_hz: float = 0.15
    phantom_mean_frames: float = 40.0
    swap_rate_per_min: float = 0.6
    swap_mean_frames: float = 30.0
    min_cameras: int = 2

    def __post_init__(self) -> None:
        for k in (
            "noise_mm",
            "flicker_rate_hz",
            "flicker_mean_frames",
            "phantom_rate_hz",
            "phantom_mean_frames",
            "swap_rate_per_min",
            "swap_mean_frames",
        ):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise LabsimError(f"mocap model: {k} must be a finite number >= 0, got {v}")
        if self.min_cameras < 1:
            raise LabsimError(f"mocap model: min_cameras must be >= 1, got {self.min_cameras}")

    @classmethod
    def clean(cls) -> MocapNoiseModel:
        """No faults at all, noise only (for calibration boards and tests)."""
        return cls(flicker_rate_hz=0.0, phantom_rate_hz=0.0, swap_rate_per_min=0.0)


@dataclass(frozen=True)
class MocapObservation:
    """Exported MOCAP data.

    Attributes
    ----------
    names : K + P column names (K labelled markers, then P phantoms).
    xyz : (T, K + P, 3) mm, NaN = missing.
    injections : list of dicts describing each injected fault:
        {'kind': 'phantom', 'column', 'frames': [i0, i1)} (sample indices),
        {'kind': 'swap', 'a', 'b', 'frames'}, {'kind': 'flicker', 'marker', 'frames'}.
    n_labelled : K.
    """

    names: tuple[str, ...]
    xyz: np.ndarray
    injections: list = field(default_factory=list)
    n_labelled: int = 0


def _swap_partner(names: list[str], k: int) -> int | None:
    """Partner for a label swap: the other marker of the same joint pair (name differs in
    the last letter), else the left/right counterpart."""
    n = names[k]
    for j, m in enumerate(names):
        if j != k and m[:-1] == n[:-1] and len(m) == len(n):
            return j
    mirror = {"R": "L", "L": "R"}
    if n and n[0] in mirror:
        m = mirror[n[0]] + n[1:]
        if m in names:
            return names.index(m)
    return None


def observe(
    true_xyz: np.ndarray,
    visible: np.ndarray,
    names: list[str],
    model: MocapNoiseModel,
    rng: np.random.Generator,
    rate_hz: float = 200.0,
) -> MocapObservation:
    """Apply the MOCAP system's noise and faults to true trajectories.

    Parameters
    ----------
    true_xyz : (T, K, 3) mm, true marker centres.
    visible : (T, K) bool, True where enough MOCAP cameras see the marker.
    names : K labels.
    model : MocapNoiseModel.
    rng : random generator (all randomness comes from it, in a fixed order).
    rate_hz : MOCAP frame rate (converts per-second rates to per-frame).
    """
    X = np.asarray(true_xyz, dtype=np.float64)
    T, K, _ = X.shape
    vis = np.asarray(visible, dtype=bool).copy()
    if vis.shape != (T, K):
        raise LabsimError(f"mocap observe: visible must be (T, K)={T, K}, got {vis.shape}")
    if not (rate_hz > 0):
        raise LabsimError(f"mocap observe: rate_hz must be > 0, got {rate_hz}")
    dur_s = T / rate_hz
    inj: list[dict] = []
    out = X + rng.normal(0.0, model.noise_mm, size=X.shape)

    # flickers
    nfl = rng.poisson(model.flicker_rate_hz * dur_s * K) if T > 1 else 0
    for _ in range(nfl):
        k = int(rng.integers(K))
        i0 = int(rng.integers(T))
        n = 1 + int(rng.geometric(1.0 / max(model.flicker_mean_frames, 1.0)))
        vis[i0 : i0 + n, k] = False
        inj.append({"kind": "flicker", "marker": names[k], "frames": [i0, min(T, i0 + n)]})

    # swaps
    nsw = rng.poisson(model.swap_rate_per_min * dur_s / 60.0) if T > 1 else 0
    for _ in range(nsw):
        k = int(rng.integers(K))
        j = _swap_partner(list(names), k)
        if j is None:
            continue
        i0 = int(rng.integers(T))
        n = 1 + int(rng.geometric(1.0 / max(model.swap_mean_frames, 1.0)))
        i1 = min(T, i0 + n)
        a, b = out[i0:i1, k].copy(), out[i0:i1, j].copy()
        va, vb = vis[i0:i1, k].copy(), vis[i0:i1, j].copy()
        out[i0:i1, k], out[i0:i1, j] = b, a
        vis[i0:i1, k], vis[i0:i1, j] = vb, va
        inj.append({"kind": "swap", "a": names[k], "b": names[j], "frames": [i0, i1]})

    out[~vis] = np.nan

    # phantoms
    nph = rng.poisson(model.phantom_rate_hz * dur_s) if T > 1 else 0
    cols = []
    centre = np.nanmean(X.reshape(-1, 3), axis=0) if np.isfinite(X).any() else np.zeros(3)
    for p in range(nph):
        i0 = int(rng.integers(T))
        n = 1 + int(rng.geometric(1.0 / max(model.phantom_mean_frames, 1.0)))
        i1 = min(T, i0 + n)
        col = np.full((T, 3), np.nan)
        if rng.random() < 0.6:
            # ghost near a real marker (a reflection / merged blob): offset 15–60 mm
            k = int(rng.integers(K))
            d = rng.normal(size=3)
            d *= rng.uniform(15.0, 60.0) / np.linalg.norm(d)
            col[i0:i1] = X[i0:i1, k] + d
            where: dict[str, str | None] = {"near": names[k]}
        else:
            # stray reflection somewhere in the volume, static with jitter
            pos = centre + rng.uniform([-1500, -1500, -800], [1500, 1500, 1200])
            col[i0:i1] = pos
            where = {"near": None}
        col[i0:i1] += rng.normal(0.0, model.noise_mm * 2, size=(i1 - i0, 3))
        name = f"Unlabeled{p + 1:02d}"
        cols.append(col)
        inj.append({"kind": "phantom", "column": name, "frames": [i0, i1], **where})
    names_out = tuple(names) + tuple(f"Unlabeled{p + 1:02d}" for p in range(nph))
    if cols:
        out = np.concatenate([out, np.stack(cols, axis=1)], axis=1)
    return MocapObservation(names_out, out, inj, K)
