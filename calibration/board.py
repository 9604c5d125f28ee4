"""Board definition: chessboard pattern + reflective markers, read from the board YAML (thesis §6.4.1).

Board frame: origin at the top-left inner chessboard corner facing the camera
(OpenCV's first object point), x right, y down, z into the board; mm. Marker
centres sit ``marker_height_mm`` in front of the surface, i.e. at z = -height.
The YAML layout is documented in docs/calibration.md ("Board file"); labsim's
``Board.write_yaml`` writes the same layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.errors import BoardFileError


@dataclass(frozen=True)
class BoardSpec:
    """A calibration board.

    Attributes
    ----------
    board_id : str
    cols, rows : int
        Inner corners per row / per column (OpenCV ``patternSize = (cols, rows)``).
    square_mm : float
    border_mm : float
        White margin around the outer squares (printing only).
    marker_height_mm : float
    marker_diameter_mm : float
    marker_names : tuple of str, M names.
    marker_xy : tuple of (x, y) tuples, M board-plane positions, mm.
    asymmetric_marker : str or None
    source : str
        The file it was read from ("" if built in code).
    """

    board_id: str
    cols: int
    rows: int
    square_mm: float
    marker_names: tuple[str, ...]
    marker_xy: tuple[tuple[float, float], ...]
    marker_height_mm: float = 0.0
    marker_diameter_mm: float = 14.0
    border_mm: float = 40.0
    asymmetric_marker: str | None = None
    source: str = ""

    @property
    def pattern_size(self) -> tuple[int, int]:
        return (self.cols, self.rows)

    @property
    def object_points(self) -> np.ndarray:
        """(cols*rows, 3) float32 inner corners, OpenCV row-major order, mm."""
        g = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_mm
        return np.hstack([g, np.zeros((len(g), 1))]).astype(np.float32)

    @property
    def marker_points(self) -> np.ndarray:
        """(M, 3) marker centres in the board frame, mm (z = -marker_height_mm)."""
        xy = np.asarray(self.marker_xy, dtype=float).reshape(-1, 2)
        return np.hstack([xy, np.full((len(xy), 1), -float(self.marker_height_mm))])

    @property
    def symmetric_pattern(self) -> bool:
        """True if the printed chessboard looks the same after a 180° turn (cols + rows even)."""
        return (self.cols + self.rows) % 2 == 0

    @property
    def extent(self) -> tuple[float, float, float, float]:
        s, b = self.square_mm, self.border_mm
        return (-s - b, -s - b, self.cols * s + b, self.rows * s + b)

    def to_dict(self) -> dict:
        return {
            "board_id": self.board_id,
            "pattern": {"cols": self.cols, "rows": self.rows},
            "square_mm": self.square_mm,
            "border_mm": self.border_mm,
            "marker_height_mm": self.marker_height_mm,
            "marker_diameter_mm": self.marker_diameter_mm,
            "asymmetric_marker": self.asymmetric_marker,
            "markers": [
                {"name": n, "x": float(x), "y": float(y)} for n, (x, y) in zip(self.marker_names, self.marker_xy)
            ],
        }


#: No calibration board is larger than this (mm): a bigger number is a damaged file, not a board.
MAX_BOARD_MM = 10_000.0


def _num(d: dict, key: str, where: str, default=None, positive: bool = False, nonneg: bool = False) -> float:
    if key not in d:
        if default is None:
            raise BoardFileError(f"{where}: missing field '{key}'")
        return float(default)
    try:
        v = float(d[key])
    except (TypeError, ValueError):
        raise BoardFileError(f"{where}: field '{key}' must be a number, got {d[key]!r}") from None
    if not np.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
        raise BoardFileError(f"{where}: field '{key}' must be {'positive' if positive else 'non-negative'}, got {v}")
    if abs(v) > MAX_BOARD_MM:
        raise BoardFileError(
            f"{where}: field '{key}' is {v:g} mm; no calibration board is {MAX_BOARD_MM / 1000:g} m "
            "across — fix the board file (lengths in mm)"
        )
    return v


def board_from_dict(d: object, source: str = "<dict>") -> BoardSpec:
    """Validate a parsed board YAML mapping and build a :class:`BoardSpec`."""
    if not isinstance(d, dict):
        raise BoardFileError(f"{source}: a board file must be a YAML mapping (see docs/calibration.md)")
    pat = d.get("pattern")
    if not isinstance(pat, dict) or "cols" not in pat or "rows" not in pat:
        raise BoardFileError(f"{source}: missing 'pattern: {{cols: N, rows: M}}' (inner corners of the chessboard)")
    try:
        cols, rows = int(pat["cols"]), int(pat["rows"])
        if (float(pat["cols"]), float(pat["rows"])) != (cols, rows):  # 8.5 is no count of corners (not 8)
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise BoardFileError(f"{source}: pattern cols/rows must be integers, got {pat}") from None
    if cols < 3 or rows < 3:
        raise BoardFileError(f"{source}: pattern must have at least 3x3 inner corners, got {cols}x{rows}")
    if cols == rows:
        raise BoardFileError(
            f"{source}: square pattern {cols}x{rows} is ambiguous under 90° turns; use a board with cols != rows"
        )
    square = _num(d, "square_mm", source, positive=True)
    height = _num(d, "marker_height_mm", source, default=0.0, nonneg=True)
    diam = _num(d, "marker_diameter_mm", source, default=14.0, positive=True)
    border = _num(d, "border_mm", source, default=square / 2, nonneg=True)
    markers = d.get("markers") or []
    if not isinstance(markers, list):
        raise BoardFileError(f"{source}: 'markers' must be a list of {{name, x, y}}")
    names, xy = [], []
    for i, m in enumerate(markers):
        if not isinstance(m, dict) or "x" not in m or "y" not in m:
            raise BoardFileError(f"{source}: marker #{i + 1} must be a mapping with name, x, y (mm), got {m!r}")
        name = str(m.get("name", f"M{i + 1:02d}"))
        if name in names:
            raise BoardFileError(f"{source}: marker name '{name}' appears twice")
        names.append(name)
        xy.append((_num(m, "x", f"{source} marker {name}"), _num(m, "y", f"{source} marker {name}")))
    asym = d.get("asymmetric_marker")
    if asym is not None and str(asym) not in names:
        raise BoardFileError(f"{source}: asymmetric_marker '{asym}' is not one of the markers {names}")
    if len(xy) >= 3:
        P = np.asarray(xy) - np.mean(xy, axis=0)
        sv = np.linalg.svd(P, compute_uv=False)
        if sv[1] < 1e-6 * max(sv[0], 1.0):
            raise BoardFileError(f"{source}: the {len(xy)} markers are collinear; a board needs markers spread in 2-D")
    return BoardSpec(
        board_id=str(d.get("board_id", Path(source).stem)),
        cols=cols,
        rows=rows,
        square_mm=square,
        marker_names=tuple(names),
        marker_xy=tuple(xy),
        marker_height_mm=height,
        marker_diameter_mm=diam,
        border_mm=border,
        asymmetric_marker=None if asym is None else str(asym),
        source=source,
    )


def load_board(path: str | Path) -> BoardSpec:
    """Read a board YAML file (docs/calibration.md, "Board file")."""
    from calibration.yamlio import read_yaml

    p = Path(path)
    if not p.is_file():
        raise BoardFileError(
            f"board file {p} not found; write one (docs/calibration.md) or use `kinlab sim` to get one"
        )
    return board_from_dict(read_yaml(p, BoardFileError), str(p))


def require_markers(board: BoardSpec, need: int = 4) -> None:
    """Raise if the board has too few markers for Camera-to-World calibration."""
    if len(board.marker_names) < need:
        raise BoardFileError(
            f"{board.source or board.board_id}: the board has {len(board.marker_names)} markers; "
            f"Camera-to-World calibration needs at least {need} (thesis layout: 32 + 1)"
        )
