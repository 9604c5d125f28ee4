"""Colour-camera intrinsics from chessboard views (thesis §6.4.1: "calibrated using the functions in the OpenCV library").

Pipeline: detect every view (:mod:`calibration.detect`), reject blurred or moving
views, pick up to ``max_views`` views spread over the image and over board tilt
(farthest-point sampling on the imaged board outline), ``calibrateCamera`` with
plumb_bob and k3 fixed to 0, free k3 only when the data support it (|k3| > 3σ and
a lower RMS), drop per-view outliers with a stated reason and solve again.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from calibration.board import BoardSpec
from calibration.camera import CameraModel
from calibration.detect import Detection, PatternGuard, detect, probe_pattern_size
from calibration.errors import DetectionError, InputError


@dataclass(frozen=True)
class ViewResult:
    """What happened to one view: label, status ('used', 'dropped', 'rejected', 'unused', 'no board'), reason, RMS."""

    label: str
    status: str
    reason: str = ""
    rms_px: float = float("nan")
    edge_width_px: float = float("nan")
    tilt_deg: float = float("nan")


@dataclass(frozen=True)
class IntrinsicsResult:
    """Outcome of an intrinsics calibration.

    Attributes
    ----------
    camera : CameraModel
    rms_px : float, overall RMS reprojection error of the used views.
    std : dict name -> standard deviation (fx, fy, cx, cy, k1, k2, p1, p2, k3) from OpenCV.
    k3_free : bool, whether k3 was estimated.
    views : tuple of ViewResult (every input view).
    coverage : float, fraction of an 8 × 6 grid of image cells touched by corners of the used views.
    max_tilt_deg : float, largest board tilt among used views.
    warnings : tuple of str.
    """

    camera: CameraModel
    rms_px: float
    std: dict
    k3_free: bool
    views: tuple[ViewResult, ...]
    coverage: float
    max_tilt_deg: float
    warnings: tuple[str, ...] = field(default=())

    @property
    def n_used(self) -> int:
        return sum(v.status == "used" for v in self.views)


def _descriptor(c: np.ndarray, cols: int, rows: int, w: int, h: int) -> np.ndarray:
    g = c.reshape(rows, cols, 2)
    quad = np.array([g[0, 0], g[0, -1], g[-1, -1], g[-1, 0]]) / np.array([w, h])
    return quad.ravel()


def select_views(descs: np.ndarray, k: int) -> list[int]:
    """Farthest-point sampling of ``k`` rows of (V, D) ``descs``, starting at the row nearest their mean."""
    V = len(descs)
    if V <= k:
        return list(range(V))
    first = int(np.argmin(np.linalg.norm(descs - descs.mean(axis=0), axis=1)))
    chosen = [first]
    d = np.linalg.norm(descs - descs[first], axis=1)
    while len(chosen) < k:
        nxt = int(np.argmax(d))
        chosen.append(nxt)
        d = np.minimum(d, np.linalg.norm(descs - descs[nxt], axis=1))
    return sorted(chosen)


def _coverage(corners: list[np.ndarray], w: int, h: int) -> float:
    cells = np.zeros((6, 8), bool)
    for c in corners:
        i = np.clip((c[:, 1] / h * 6).astype(int), 0, 5)
        j = np.clip((c[:, 0] / w * 8).astype(int), 0, 7)
        cells[i, j] = True
    return float(cells.mean())


def _calibrate(obj: np.ndarray, imgs: list[np.ndarray], size: tuple[int, int], k3: bool):
    import cv2

    flags = 0 if k3 else cv2.CALIB_FIX_K3
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    O = [obj] * len(imgs)
    I = [c.astype(np.float32).reshape(-1, 1, 2) for c in imgs]
    rms, K, D, rv, tv, std_in, _, per_view = cv2.calibrateCameraExtended(  # type: ignore[call-overload]
        O, I, size, None, None, flags=flags, criteria=crit
    )  # cv2 stub: cameraMatrix/distCoeffs typed MatLike, but None (allocate the outputs) is what OpenCV accepts
    return rms, K, D.ravel(), rv, tv, std_in.ravel(), per_view.ravel()


def calibrate_intrinsics(
    views: Iterable[tuple[str, np.ndarray]],
    board: BoardSpec,
    *,
    max_views: int = 30,
    min_views: int = 6,
    max_edge_width_px: float = 4.0,
    max_motion_px: float = 1.0,
    sequence: bool = False,
    outlier_factor: float = 3.0,
    progress=None,
) -> IntrinsicsResult:
    """Calibrate the colour camera from chessboard views.

    Parameters
    ----------
    views : iterable of (label, image) with image (H, W, 3) RGB or (H, W) grey uint8; all the same size.
    board : the board (pattern size and square size are used).
    max_views : at most this many views enter ``calibrateCamera`` (picked for coverage and tilt).
    min_views : fewer usable views is an error.
    max_edge_width_px : views whose mean chessboard edge width exceeds this are rejected as blurred.
    max_motion_px : with ``sequence=True``, views whose corners moved more than this since the
        neighbouring frame are rejected as moving (motion blur, rolling shutter).
    outlier_factor : a view whose RMS exceeds ``outlier_factor ×`` the median view RMS (and 0.5 px) is dropped.
    progress : optional callable(advance: int) called once per view.
    """
    cols, rows = board.pattern_size
    results: list[ViewResult] = []
    dets: list[tuple[int, Detection]] = []
    guard = PatternGuard(cols, rows, board.source or board.board_id)
    size = None
    first_image = None
    for i, (label, img) in enumerate(views):
        img = np.asarray(img)
        if size is None:
            size = (img.shape[1], img.shape[0])
            first_image = img
        elif (img.shape[1], img.shape[0]) != size:
            raise InputError(
                f"view {label}: size {img.shape[1]}x{img.shape[0]} differs from the first view's {size[0]}x{size[1]}"
            )
        d = detect(img, cols, rows)
        guard.seen(f"view {label}", img, d)
        if d is None:
            results.append(ViewResult(label, "no board", f"no full {cols}x{rows} chessboard found"))
        elif not (d.edge_width_px <= max_edge_width_px):
            results.append(
                ViewResult(
                    label,
                    "rejected",
                    f"blurred: edge width {d.edge_width_px:.1f} px > {max_edge_width_px} px",
                    edge_width_px=d.edge_width_px,
                )
            )
        else:
            results.append(ViewResult(label, "candidate", edge_width_px=d.edge_width_px))
            dets.append((i, d))
        if progress is not None:
            progress(1)
    if size is None or first_image is None:  # both are set by the first view
        raise InputError("no views given")
    n_total = len(results)
    if sequence and dets:  # motion check against the neighbouring frames
        keep = []
        by_idx = dict(dets)
        for i, d in dets:
            motion = [
                float(np.max(np.linalg.norm(d.corners - by_idx[j].corners, axis=1)))
                for j in (i - 1, i + 1)
                if j in by_idx
            ]
            if motion and min(motion) > max_motion_px:
                results[i] = ViewResult(
                    results[i].label,
                    "rejected",
                    f"moving: corners moved {min(motion):.1f} px between frames",
                    edge_width_px=d.edge_width_px,
                )
            else:
                keep.append((i, d))
        dets = keep
    if not any(r.status in ("candidate", "rejected") for r in results):
        other = probe_pattern_size(first_image, cols, rows)
        if other is not None:
            raise DetectionError(
                f"board file {board.source or board.board_id} says {cols}x{rows} inner corners, but view "
                f"{results[0].label} shows a {other[0]}x{other[1]} chessboard; fix 'pattern' in the board file"
            )
        raise DetectionError(
            f"no {cols}x{rows} chessboard found in any of the {n_total} views; check that the board file "
            f"({board.source or board.board_id}) matches the printed board and that the board is in view"
        )
    if len(dets) < min_views:
        n_full = sum(r.status in ("candidate", "rejected") for r in results)
        raise DetectionError(
            f"only {len(dets)} of {n_total} views show the full board sharply ({n_full} show it at all, "
            f"need {min_views}); wave it through the image corners, tilt it, and hold it still for a moment"
        )
    w, h = size
    descs = np.array([_descriptor(d.corners, cols, rows, w, h) for _, d in dets])
    pick = select_views(descs, max_views)
    picked = {dets[j][0] for j in pick}
    for i, d in dets:
        if i not in picked:
            results[i] = ViewResult(
                results[i].label, "unused", "similar to a picked view", edge_width_px=d.edge_width_px
            )
    active = [dets[j] for j in pick]
    obj = board.object_points
    dropped: dict[int, str] = {}
    for _ in range(4):
        rms, K, D, rv, tv, std, per_view = _calibrate(obj, [d.corners for _, d in active], size, k3=False)
        med = float(np.median(per_view))
        thr = max(outlier_factor * med, 0.5)
        bad = [j for j, e in enumerate(per_view) if e > thr]
        if not bad or len(active) - len(bad) < min_views:
            break
        for j in bad:
            dropped[active[j][0]] = f"outlier: view RMS {per_view[j]:.2f} px > {thr:.2f} px (3x median {med:.2f} px)"
        active = [a for j, a in enumerate(active) if j not in bad]
    k3_free = False
    rms3, K3, D3, rv3, tv3, std3, pv3 = _calibrate(obj, [d.corners for _, d in active], size, k3=True)
    if std3[8] > 0 and abs(D3[4]) > 3 * std3[8] and rms3 < 0.98 * rms:
        k3_free = True
        rms, K, D, rv, _tv, std, per_view = rms3, K3, D3, rv3, tv3, std3, pv3
    import cv2

    tilts = []
    for r in rv:
        R, _ = cv2.Rodrigues(r)
        tilts.append(float(np.degrees(np.arccos(min(1.0, abs(R[2, 2]))))))
    for (i, d), e, t in zip(active, per_view, tilts):
        results[i] = ViewResult(results[i].label, "used", "", float(e), d.edge_width_px, t)
    for i, why in dropped.items():
        results[i] = ViewResult(results[i].label, "dropped", why, edge_width_px=results[i].edge_width_px)
    cov = _coverage([d.corners for _, d in active], w, h)
    warns = []
    if cov < 0.6:
        warns.append(
            f"the used views cover only {cov:.0%} of the image; distortion near the image edges is poorly "
            f"constrained — add views with the board in the image corners"
        )
    if max(tilts) < 20:
        warns.append(
            f"the board is never tilted more than {max(tilts):.0f}°; focal length is poorly constrained — "
            f"add views tilted 30–45°"
        )
    names = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]
    cam = CameraModel.from_arrays(K, D, w, h)
    return IntrinsicsResult(
        cam,
        float(rms),
        {n: float(s) for n, s in zip(names, std[:9])},
        k3_free,
        tuple(results),
        cov,
        float(max(tilts)),
        tuple(warns),
    )
