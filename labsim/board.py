"""The physical calibration board of the virtual lab: a chessboard carrying reflective markers (thesis §6.4.1).

Board frame (ARCHITECTURE.md): origin at the top-left *inner* chessboard corner as
the board faces the camera (OpenCV's first object point), x right along a row,
y down, z = x × y into the board (away from the camera). Millimetres.

Layout of the thesis ("32 reflective markers are attached at the outside-most
corners, and an additional one at a place away from the board centre to make the
marker distribution asymmetric"): with ``cols × rows`` inner corners the pattern
has ``(cols+1) × (rows+1)`` squares whose outermost square corners form a ring of
``2 (cols + rows) + 4`` grid points — 32 for the default 8 × 6 inner corners
(9 × 7 squares). The extra marker ``A`` sits on a white square off the centre.
Marker *centres* are ``marker_height_mm`` in front of the board surface (z < 0),
as real spherical markers on bases are.

The board YAML written by :meth:`Board.write_yaml` is the interface to
``calibration`` (labsim may not import it); its fields are documented in
``docs/calibration.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from labsim.errors import LabsimError


def ring_markers(cols: int, rows: int, square_mm: float) -> tuple[list[str], np.ndarray]:
    """Marker names and (32, 2) board-plane positions on the outermost square corners.

    Order: clockwise from the top-left outer corner, seen from the camera.
    Returns names ``R01..`` and (M, 2) float array of (x, y) in mm.
    """
    s = float(square_mm)
    xs = np.arange(-1, cols + 1) * s  # cols + 2 grid columns of the outer squares
    ys = np.arange(-1, rows + 1) * s
    pts = [(x, ys[0]) for x in xs]
    pts += [(xs[-1], y) for y in ys[1:]]
    pts += [(x, ys[-1]) for x in xs[-2::-1]]
    pts += [(xs[0], y) for y in ys[-2:0:-1]]
    arr = np.asarray(pts, dtype=float)
    return [f"R{i + 1:02d}" for i in range(len(arr))], arr


@dataclass(frozen=True)
class Board:
    """A chessboard with reflective markers.

    Attributes
    ----------
    board_id : str
    cols, rows : int
        Inner corners per row and per column (OpenCV ``patternSize = (cols, rows)``).
    square_mm : float
    border_mm : float
        White margin around the outer squares.
    marker_height_mm : float
        Marker centre height in front of the board surface.
    marker_diameter_mm : float
    marker_names : tuple of str
    marker_xy : (M, 2) array, board-plane positions in mm.
    asymmetric_marker : str
        Name of the marker that breaks the layout's symmetry.
    """

    board_id: str = "kinlab-thesis-8x6-80mm"
    cols: int = 8
    rows: int = 6
    square_mm: float = 80.0
    border_mm: float = 40.0
    marker_height_mm: float = 7.0
    marker_diameter_mm: float = 14.0
    marker_names: tuple[str, ...] = field(default=())
    marker_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    asymmetric_marker: str = "A"

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2:
            raise LabsimError(f"board: need at least 2x2 inner corners, got {self.cols}x{self.rows}")
        if not self.square_mm > 0:
            raise LabsimError(f"board: square_mm must be positive, got {self.square_mm}")
        if not self.marker_names:  # thesis layout
            names, xy = ring_markers(self.cols, self.rows, self.square_mm)
            a = np.array([[2.5 * self.square_mm, 1.5 * self.square_mm]])
            object.__setattr__(self, "marker_names", tuple(names) + (self.asymmetric_marker,))
            object.__setattr__(self, "marker_xy", np.vstack([xy, a]))
        xy = np.asarray(self.marker_xy, dtype=float)
        if xy.shape != (len(self.marker_names), 2):
            raise LabsimError(f"board: marker_xy must be ({len(self.marker_names)}, 2), got {xy.shape}")
        object.__setattr__(self, "marker_xy", xy)

    @property
    def object_points(self) -> np.ndarray:
        """(cols*rows, 3) inner-corner positions in the board frame, OpenCV row-major order, mm."""
        g = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_mm
        return np.hstack([g, np.zeros((len(g), 1))])

    @property
    def marker_points(self) -> np.ndarray:
        """(M, 3) marker centres in the board frame (z = -marker_height_mm, toward the camera), mm."""
        return np.hstack([self.marker_xy, np.full((len(self.marker_xy), 1), -self.marker_height_mm)])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the physical board in the board frame, mm."""
        s, b = self.square_mm, self.border_mm
        return (-s - b, -s - b, self.cols * s + b, self.rows * s + b)

    def albedo(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Reflectance in [0, 1] of the printed board at board-plane points; NaN off the board.

        x, y : (...) arrays in mm. Returns (...) float array. The top-left square is black.
        """
        s = self.square_mm
        x0, y0, x1, y1 = self.extent
        i = np.floor(x / s)
        j = np.floor(y / s)
        in_pattern = (i >= -1) & (i <= self.cols - 1) & (j >= -1) & (j <= self.rows - 1)
        black = in_pattern & (((i + j) % 2) == 0)
        out = np.where(black, 0.06, 0.92)
        on_board = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        return np.where(on_board, out, np.nan)

    def albedo_filtered(
        self, x: np.ndarray, y: np.ndarray, hx: np.ndarray, hy: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Box-filtered (anti-aliased) reflectance of the board and board coverage.

        x, y : (...) board-plane sample points, mm; hx, hy : (...) half-widths of the pixel
        footprint along board x and y, mm. The chessboard is the product of two square
        waves, so its box-filtered value is the product of the filtered square waves, each
        a difference of the triangle-wave integral (exact for axis-aligned footprints,
        unbiased — symmetric — otherwise). The pattern's outer boundary uses a product of
        filtered windows, approximate within one footprint of that boundary (not near any
        inner corner). Returns (albedo, coverage), both (...) in [0, 1].
        """
        s = self.square_mm
        hx = np.maximum(hx, 1e-6)
        hy = np.maximum(hy, 1e-6)

        def tri(u):  # integral of the unit square wave (+1 on [0,1), -1 on [1,2)), period 2
            return 1.0 - np.abs(np.mod(u, 2.0) - 1.0)

        def fsq(v, h):
            return s * (tri((v + h) / s) - tri((v - h) / s)) / (2 * h)

        def window(v, h, a, b):  # filtered indicator of [a, b]
            return np.clip((v - a) / (2 * h) + 0.5, 0, 1) * np.clip((b - v) / (2 * h) + 0.5, 0, 1)

        black = 0.5 * (1 + fsq(x, hx) * fsq(y, hy))
        pat = window(x, hx, -s, self.cols * s) * window(y, hy, -s, self.rows * s)
        white, dark = 0.92, 0.06
        alb = white - (white - dark) * black * pat
        x0, y0, x1, y1 = self.extent
        cover = window(x, hx, x0, x1) * window(y, hy, y0, y1)
        return alb, cover

    def to_dict(self) -> dict:
        """The board YAML content (see docs/calibration.md, "Board file")."""
        return {
            "board_id": self.board_id,
            "pattern": {"cols": int(self.cols), "rows": int(self.rows)},
            "square_mm": float(self.square_mm),
            "border_mm": float(self.border_mm),
            "marker_height_mm": float(self.marker_height_mm),
            "marker_diameter_mm": float(self.marker_diameter_mm),
            "asymmetric_marker": self.asymmetric_marker,
            "frame": "origin top-left inner corner facing the camera; x right, y down, z into the board; mm",
            "markers": [
                {"name": n, "x": round(float(p[0]), 4), "y": round(float(p[1]), 4)}
                for n, p in zip(self.marker_names, self.marker_xy)
            ],
        }

    def write_yaml(self, path: str | Path) -> Path:
        """Write the board YAML that ``kinlab calibrate`` reads; returns the path."""
        import yaml

        path = Path(path)
        with open(path, "w") as fh:
            fh.write("# kinlab calibration board (written by labsim.board)\n")
            yaml.safe_dump(self.to_dict(), fh, sort_keys=False)
        return path
