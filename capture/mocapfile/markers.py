"""The one in-memory form of a labelled MOCAP recording, whatever file it came from.

Conventions (docs/postproc.md): positions in millimetres, float64, NaN for a
missing sample; coordinates stay in the MOCAP world frame exactly as exported
(the L-frame of thesis §6.4.1, which is also kinlab's world frame, so the
calibration's ``T_world_camera`` applies unchanged); the vertical axis is
recorded (from the file when it says, else inferred from the data), never
silently rotated away.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

#: Factors from a file's declared length unit to millimetres (lower-case keys).
UNIT_TO_MM = {
    "mm": 1.0,
    "millimeters": 1.0,
    "millimetres": 1.0,
    "cm": 10.0,
    "m": 1000.0,
    "meters": 1000.0,
    "metres": 1000.0,
    "in": 25.4,
    "inch": 25.4,
    "inches": 25.4,
}


def unit_factor(unit: str) -> float | None:
    """Factor that turns ``unit`` into millimetres, or None when unknown."""
    return UNIT_TO_MM.get(unit.strip().lower())


#: Frame rates a MOCAP file may declare (Hz): motion-capture cameras run at 1 Hz .. 10 kHz; a
#: rate outside [MIN_RATE_HZ, MAX_RATE_HZ] (or inf, NaN) is a damaged header, not a recording.
MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 100_000.0
#: No MOCAP volume is 100 m across: a coordinate beyond ±MAX_COORD_MM (after unit conversion) is a
#: damaged value, or — when most samples are beyond it — a wrong length unit in the header.
MAX_COORD_MM = 100_000.0


def check_rate(rate: float, path: object, where: str) -> str | None:
    """None when ``rate`` (Hz) is a plausible MOCAP frame rate, else the complaint (names ``where``)."""
    if not (MIN_RATE_HZ <= rate <= MAX_RATE_HZ):  # also false for NaN
        return (
            f"{path}: {where} is {rate:g} Hz; a MOCAP frame rate lies between {MIN_RATE_HZ:g} and "
            f"{MAX_RATE_HZ:g} Hz — the header is damaged, re-export the file from the MOCAP software"
        )
    return None


def check_coordinates(
    pos_mm: np.ndarray, path: object, units: str, unit_field: str, locate: Callable[[int, int, int], str]
) -> tuple[str, bool] | None:
    """None when every present sample of ``pos_mm`` is a finite coordinate inside ±MAX_COORD_MM.

    pos_mm : (T, K, 3) mm after unit conversion, NaN for missing samples (NaN stays missing).
    locate : callable (t, k, axis) -> str naming the sample (file line, or frame), used in the message.
    Returns (complaint, is_unit): a wrong unit in ``unit_field`` (is_unit True) when most present
    samples are out of range, else the first damaged sample (inf, or beyond ±100 m).
    """
    p = np.asarray(pos_mm, dtype=np.float64)
    present = ~np.isnan(p)
    with np.errstate(invalid="ignore", over="ignore"):
        bad = present & ~(np.abs(p) <= MAX_COORD_MM)
    if not bad.any():
        return None
    n_bad, n_present = int(bad.any(axis=2).sum()), int(present.all(axis=2).sum())
    finite_big = bad & np.isfinite(p)
    if n_present and n_bad > 0.5 * n_present and finite_big.sum() > 0.5 * bad.sum():
        med = float(np.median(np.abs(p[present & np.isfinite(p)])))
        guess = next(
            (
                u
                for u, f in (("mm", 1.0), ("cm", 10.0), ("m", 1000.0))
                if med / (unit_factor(units) or 1.0) * f <= MAX_COORD_MM / 10
            ),
            "mm",
        )
        return (
            f"{path}: {unit_field} says '{units}', but then most coordinates lie beyond ±{MAX_COORD_MM / 1e3:g} m "
            f"(median |coordinate| {med / 1e3:.4g} m) — no MOCAP volume is that large; the numbers are "
            f"probably in {guess}: fix {unit_field} or re-export the file"
        ), True
    t, k, a = (int(v[0]) for v in np.nonzero(bad))
    return (
        f"{path}: {locate(t, k, a)} is {p[t, k, a]:g} mm, not a coordinate inside a MOCAP volume "
        f"(±{MAX_COORD_MM / 1e3:g} m): the value is damaged — re-export the file, or leave the sample empty "
        f"(a missing sample)"
    ), False


@dataclass(frozen=True)
class MarkerData:
    """A labelled MOCAP recording.

    Attributes
    ----------
    positions : (T, K, 3) float64 array
        Marker positions in mm in the MOCAP world frame; NaN where missing.
    labels : tuple of K str
        Marker names as in the file (whitespace stripped).
    rate_hz : float
        MOCAP frame rate.
    first_frame : int
        Frame number of ``positions[0]`` in the MOCAP clock (the file's own numbering).
    source : str
        File it was read from ('' when built in memory).
    source_format : str
        'trc', 'c3d' or 'memory'.
    source_units : str
        Length unit the file declared (before conversion to mm).
    up_axis : str
        Vertical axis of the world frame, e.g. '+Z' or '+Y'.
    up_axis_source : str
        'file' when the file declared it, 'data' when inferred, 'unknown'.
    """

    positions: np.ndarray
    labels: tuple[str, ...]
    rate_hz: float
    first_frame: int = 0
    source: str = ""
    source_format: str = "memory"
    source_units: str = "mm"
    up_axis: str = "+Z"
    up_axis_source: str = "unknown"
    notes: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        p = np.asarray(self.positions, dtype=np.float64)
        if p.ndim != 3 or p.shape[2] != 3:
            raise ValueError(f"positions must be (T, K, 3), got {p.shape}")
        if p.shape[1] != len(self.labels):
            raise ValueError(f"{len(self.labels)} labels for {p.shape[1]} markers")
        if not (self.rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "labels", tuple(str(s) for s in self.labels))
        object.__setattr__(self, "notes", tuple(self.notes))

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_markers(self) -> int:
        return int(self.positions.shape[1])

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.rate_hz

    def frame_times(self) -> np.ndarray:
        """(T,) MOCAP-clock time of each frame in s: ``frame_number / rate`` (frame 0 at t = 0)."""
        return (self.first_frame + np.arange(self.n_frames)) / self.rate_hz

    def valid(self) -> np.ndarray:
        """(T, K) bool: True where the sample is present."""
        return np.isfinite(self.positions).all(axis=2)

    def index(self, label: str) -> int:
        try:
            return self.labels.index(label)
        except ValueError:
            raise KeyError(label) from None

    def with_positions(self, positions: np.ndarray, **kw: Any) -> MarkerData:
        return replace(self, positions=positions, **kw)

    def subset(self, labels: list[str] | tuple[str, ...]) -> MarkerData:
        idx = [self.index(s) for s in labels]
        return replace(self, positions=self.positions[:, idx], labels=tuple(labels))

    def equals(self, other: MarkerData, atol: float = 0.0) -> bool:
        """Field-wise equality (NaN == NaN) — for round-trip tests."""
        if self.labels != other.labels or self.positions.shape != other.positions.shape:
            return False
        a, b = self.positions, other.positions
        if not np.array_equal(np.isnan(a), np.isnan(b)):
            return False
        m = ~np.isnan(a)
        return (
            bool(np.allclose(a[m], b[m], atol=atol, rtol=0))
            and abs(self.rate_hz - other.rate_hz) < 1e-9
            and self.first_frame == other.first_frame
        )


def infer_up_axis(positions: np.ndarray) -> str:
    """Guess the world's vertical axis from a body recording.

    The vertical axis is the one along which the body's markers spread most in a
    typical frame (a standing person is taller than wide or deep); its sign is the
    one that puts the mean marker above the floor (positive coordinates).

    positions : (T, K, 3) mm.  Returns e.g. '+Z'.
    """
    p = np.asarray(positions, dtype=np.float64)
    ok = np.all(np.isfinite(p), axis=2)
    frames = np.flatnonzero(ok.sum(axis=1) >= 2)
    if frames.size == 0:
        return "+Z"
    spreads = []
    for t in frames[:: max(1, frames.size // 50)]:
        q = p[t][ok[t]]
        spreads.append(q.max(axis=0) - q.min(axis=0))
    ax = int(np.argmax(np.median(np.array(spreads), axis=0)))
    sign = "+" if np.median(p[:, :, ax][ok]) >= 0 else "-"
    return sign + "XYZ"[ax]
