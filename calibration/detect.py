"""Chessboard corner detection with sub-pixel refinement, orientation and sharpness (thesis §6.4.1).

OpenCV's ``findChessboardCorners`` (fast check, adaptive threshold) with
``findChessboardCornersSB`` as fall-back, then ``cornerSubPix`` with a window
that scales with the imaged square size (a window wider than a square pulls
corners toward the neighbouring ones and biases the focal length), then
``estimateChessboardSharpness`` (mean edge width in pixels) for blur rejection.

Orientation: for a pattern with ``cols + rows`` odd the printed board is not
180°-symmetric and the order is fixed by the colour of the top-left square
(black). For a symmetric pattern (the thesis 8 × 6 board) the order is made
"upright": the first corner is the one nearer the image's top-left; the
remaining 180° ambiguity is resolved later by the MOCAP markers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Detection:
    """Corners of one view.

    Attributes
    ----------
    corners : (N, 2) float64 pixel positions, OpenCV row-major order (N = cols*rows).
    edge_width_px : float
        Mean edge width from ``estimateChessboardSharpness`` (sharp ~2–3.5 px; blur raises it).
    spacing_px : float
        Smallest distance between adjacent corners (imaged square size).
    detector : str
        "classic" or "sb".
    """

    corners: np.ndarray
    edge_width_px: float
    spacing_px: float
    detector: str


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 grey from (H, W) or (H, W, 3) RGB uint8."""
    import cv2

    img = np.asarray(image)
    if img.ndim == 3:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    return img.astype(np.uint8, copy=False)


def _min_spacing(c: np.ndarray, cols: int, rows: int) -> float:
    g = c.reshape(rows, cols, 2)
    dx = np.linalg.norm(np.diff(g, axis=1), axis=2)
    dy = np.linalg.norm(np.diff(g, axis=0), axis=2)
    return float(min(dx.min(), dy.min()))


def _orient(gray: np.ndarray, c: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Reorder corners so that corner 0 is the board's top-left inner corner (see module doc)."""
    import cv2

    if (cols + rows) % 2 == 1:
        # colour test: board point (-0.5, -0.5) squares (top-left square, black) vs (0.5, -0.5) (white)
        obj = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32)
        H, _ = cv2.findHomography(obj, c.astype(np.float32))
        probe = cv2.perspectiveTransform(np.array([[[-0.5, -0.5], [0.5, -0.5]]], np.float32), H)[0]
        h, w = gray.shape
        vals = []
        for u, v in probe:
            ui, vi = int(round(u)), int(round(v))
            if not (0 <= ui < w and 0 <= vi < h):
                vals.append(np.nan)
                continue
            vals.append(float(gray[max(vi - 1, 0) : vi + 2, max(ui - 1, 0) : ui + 2].mean()))
        if np.all(np.isfinite(vals)):
            return c if vals[0] < vals[1] else c[::-1].copy()
    # symmetric pattern (or probe outside the image): upright rule
    return c if (c[0, 0] + c[0, 1]) <= (c[-1, 0] + c[-1, 1]) else c[::-1].copy()


def detect(image: np.ndarray, cols: int, rows: int, fast: bool = True, refine: bool = True) -> Detection | None:
    """Find the ``cols × rows`` inner corners in one image.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8.
    cols, rows : pattern size (inner corners).
    fast : use CALIB_CB_FAST_CHECK (quick rejection of frames without a board).
    refine : sub-pixel refinement.

    Returns
    -------
    Detection or None if the full pattern is not found.
    """
    import cv2

    gray = to_gray(image)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | (cv2.CALIB_CB_FAST_CHECK if fast else 0)
    ok, c = cv2.findChessboardCorners(gray, (cols, rows), flags=flags)
    detector = "classic"
    if not ok:
        # the SB detector is slow on frames without a board: only try it where the quick check sees one
        if not cv2.checkChessboard(gray, (cols, rows)):
            return None
        ok, c = cv2.findChessboardCornersSB(gray, (cols, rows), flags=cv2.CALIB_CB_ACCURACY)
        detector = "sb"
        if not ok:
            return None
    c = c.reshape(-1, 2).astype(np.float32)
    spacing = _min_spacing(c, cols, rows)
    if refine:
        half = int(np.clip(round(0.25 * spacing), 2, 10))
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 0.001)
        c = cv2.cornerSubPix(gray, c.reshape(-1, 1, 2), (half, half), (-1, -1), crit).reshape(-1, 2)
    c = _orient(gray, c.astype(np.float64), cols, rows)
    try:
        sharp = cv2.estimateChessboardSharpness(gray, (cols, rows), c.reshape(-1, 1, 2).astype(np.float32))
        width = float(sharp[0][0])  # type: ignore[index]  # cv2 stub types Scalar as float | Sequence; it is a 4-tuple
    except cv2.error:
        width = float("nan")
    return Detection(corners=c, edge_width_px=width, spacing_px=spacing, detector=detector)


def probe_pattern_size(image: np.ndarray, cols: int, rows: int) -> tuple[int, int] | None:
    """Look for a chessboard of a *different* size near ``cols × rows`` (to explain a wrong board file).

    Returns the (cols, rows) found, or None.
    """
    import cv2

    gray = to_gray(image)
    cands = []
    for dc in (-2, -1, 0, 1, 2):
        for dr in (-2, -1, 0, 1, 2):
            for a, b in ((cols + dc, rows + dr), (rows + dr, cols + dc)):
                if (a, b) != (cols, rows) and a >= 3 and b >= 3 and (a, b) not in cands:
                    cands.append((a, b))
    cands.sort(key=lambda ab: -(ab[0] * ab[1]))  # larger first: a sub-pattern also matches
    for a, b in cands:
        if not cv2.checkChessboard(gray, (a, b)):  # quick rejection before the slow detector
            continue
        ok, _ = cv2.findChessboardCornersSB(gray, (a, b), flags=0)
        if ok:
            return (b, a) if (a > b) != (cols > rows) else (a, b)  # in the board file's orientation
    return None


def larger_pattern(image: np.ndarray, cols: int, rows: int) -> tuple[int, int] | None:
    """If the image shows a chessboard *larger* than ``cols × rows`` (a detector may lock onto a sub-board),
    return the larger size found; else None."""
    import cv2

    gray = to_gray(image)
    for a, b in ((cols + 1, rows), (cols, rows + 1)):
        # the classic detector only: the SB detector can report a spurious extra row along a board's border
        ok, _ = cv2.findChessboardCorners(gray, (a, b), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_FAST_CHECK)
        if ok:
            return (a, b)
    return None


def check_pattern_size(images_labels: list, cols: int, rows: int, source: str) -> None:
    """Raise DetectionError if a (label, image) shows a larger chessboard than the board file says."""
    from calibration.errors import DetectionError

    for label, img in images_labels:
        big = larger_pattern(img, cols, rows)
        if big is not None:
            raise DetectionError(
                f"board file {source} says {cols}x{rows} inner corners, but view {label} shows a chessboard of at "
                f"least {big[0]}x{big[1]}; fix 'pattern' in the board file"
            )


class PatternGuard:
    """Stops early when frames plainly show a chessboard that never matches the board file's size.

    Call :meth:`seen` for every frame in order with its detection (or None). After
    ``patience`` frames in which OpenCV's quick check sees a chessboard but the full
    ``cols × rows`` pattern is not found (and before any success), the frame is probed
    for other sizes; a hit raises DetectionError naming both sizes.
    """

    def __init__(self, cols: int, rows: int, source: str, patience: int = 4) -> None:
        self.cols, self.rows, self.source, self.patience = cols, rows, source, patience
        self.found = 0
        self.misses = 0
        self.checked_larger = 0

    def seen(self, label: str, image: np.ndarray, det: Detection | None) -> None:
        import cv2

        if det is not None:
            self.found += 1
            if self.checked_larger < 2:  # a detector may lock onto a sub-board of a larger board
                self.checked_larger += 1
                check_pattern_size([(label, image)], self.cols, self.rows, self.source)
            return
        if self.found or self.misses > self.patience:
            return
        if cv2.checkChessboard(to_gray(image), (self.cols, self.rows)):
            self.misses += 1
            if self.misses == self.patience:
                other = probe_pattern_size(image, self.cols, self.rows)
                if other is not None:
                    from calibration.errors import DetectionError

                    raise DetectionError(
                        f"board file {self.source} says {self.cols}x{self.rows} inner corners, but {label} shows a "
                        f"{other[0]}x{other[1]} chessboard; fix 'pattern' in the board file"
                    )
