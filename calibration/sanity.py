"""Residual gate of the Camera-to-World calibration: residuals far above what the board and the MOCAP
allow stop the run, with the likely cause named.

A good run leaves marker residuals of about the MOCAP's own noise plus the chessboard pose's depth
error: 0.2–0.7 mm RMS in the virtual lab (docs/calibration.md, "Residual limits", measured), a few
mm with real markers glued on a real board. Residuals of several centimetres mean the inputs do
not describe the board that was recorded — most often ``square_mm`` (the chessboard's scale sets
the board's distance from the camera: a 70 mm square entered for an 80 mm one moves every
placement 12.5 % closer), or the marker layout (``markers: x, y``, ``marker_height_mm``).

The square-size diagnosis is exact, not a guess: scaling the chessboard's object points by s
scales the PnP translation by s and leaves the rotation unchanged (pinhole projection is
scale-invariant), so the camera-frame markers at square size s·square_mm are R·L + s·t for each
placement, and the rigid fit can be re-run for any s without detecting again.
"""

from __future__ import annotations

import numpy as np

from calibration.errors import ResidualError

#: Defaults of ``--max-marker-rms`` (mm) and ``--max-reprojection`` (px): about 20x what good
#: virtual-lab runs give even with 2 mm MOCAP noise (docs/calibration.md, "Residual limits").
MAX_MARKER_RMS_MM = 15.0
MAX_REPROJECTION_PX = 4.0


def _rms_fit(pls: list, Pc_of, method_solve) -> float:
    Pw = np.vstack([p.P_world for p in pls])
    Pc = np.vstack([Pc_of(p) for p in pls])
    fit = method_solve(Pc, Pw)
    r = np.linalg.norm(Pc @ fit.R.T + fit.t - Pw, axis=1)
    return float(np.sqrt((r**2).mean()))


def square_scale_fit(pls: list, method_solve, lo: float = 0.5, hi: float = 2.0) -> tuple[float, float]:
    """The chessboard scale s (true square / file's square) that best explains the markers.

    pls : placements with ``R_cb`` (3, 3), ``t_cb`` (3,) mm (the board pose), ``P_cam``, ``P_world`` (Q, 3)
    mm; method_solve : callable (Pc (N, 3), Pw (N, 3)) -> Fit. Returns (s, marker RMS mm at s).
    """
    from scipy.optimize import minimize_scalar

    L = {id(p): (p.P_cam - p.t_cb) @ p.R_cb for p in pls}  # the matched markers in the board frame
    best = minimize_scalar(
        lambda s: _rms_fit(pls, lambda p: L[id(p)] @ p.R_cb.T + s * p.t_cb, method_solve),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-5},
    )
    return float(best.x), float(best.fun)


def marker_height_fit(pls: list, height_mm: float, method_solve, hi: float = 200.0) -> tuple[float, float]:
    """The marker height above the board (mm, in [0, hi]) that best explains the markers: (height, RMS mm).

    The board frame's z points into the board, so a marker centre at height h sits at z = -h.
    """
    from scipy.optimize import minimize_scalar

    L = {id(p): (p.P_cam - p.t_cb) @ p.R_cb for p in pls}

    def pc(p, h):  # noqa: ANN001, ANN202
        lay = L[id(p)].copy()
        lay[:, 2] = -h
        return lay @ p.R_cb.T + p.t_cb

    best = minimize_scalar(
        lambda h: _rms_fit(pls, lambda p: pc(p, h), method_solve),
        bounds=(0.0, hi),
        method="bounded",
        options={"xatol": 1e-3},
    )
    return float(best.x), float(best.fun)


def worst_markers(per_marker_mm: dict, n: int = 3) -> list[tuple[str, float]]:
    """Markers whose median residual over placements stands out (> 3x the median marker): [(name, mm)]."""
    by: dict[str, list[float]] = {}
    for key, r in per_marker_mm.items():
        by.setdefault(key.split(":", 1)[1], []).append(float(r))
    med = {k: float(np.median(v)) for k, v in by.items()}
    if not med:
        return []
    typical = float(np.median(list(med.values())))
    out = sorted(((k, v) for k, v in med.items() if v > 3 * max(typical, 0.5)), key=lambda kv: -kv[1])
    return out[:n]


def likely_cause(rep, pls: list, board, method_solve) -> str:
    """What in the inputs most likely makes the residuals of ``rep`` large (one sentence)."""
    where = board.source or board.board_id
    rms = rep.residual_rms_mm
    s, rms_s = square_scale_fit(pls, method_solve)
    h, rms_h = marker_height_fit(pls, board.marker_height_mm, method_solve)
    sq, hh = board.square_mm, board.marker_height_mm
    if abs(s - 1) > 0.005 and rms_s < 0.5 * rms and rms_s <= rms_h:
        return (
            f"square_mm in the board file {where} is {sq:g} mm, but the markers fit a {sq * s:.1f} mm square "
            f"(marker RMS would be {rms_s:.2f} mm) — measure the printed squares and fix square_mm"
        )
    if abs(h - hh) > 2.0 and rms_h < 0.5 * rms:
        return (
            f"marker_height_mm in the board file {where} is {hh:g} mm, but the markers fit {h:.1f} mm above the "
            f"board (marker RMS would be {rms_h:.2f} mm) — measure the marker centres' height and fix "
            "marker_height_mm"
        )
    bad = worst_markers(rep.per_marker_mm)
    if bad:
        names = ", ".join(f"{k} ({v:.0f} mm)" for k, v in bad)
        return (
            f"the marker layout in the board file {where}: the residuals are largest at {names} — check their "
            "x, y against the board"
        )
    return (
        f"the board file {where} does not describe this board (square_mm, the markers' x, y, "
        "marker_height_mm), the intrinsics are of another camera, or the board moved during its MOCAP recording"
    )


def check_residuals(
    rep, method: str, pls: list, board, max_marker_rms_mm: float, max_reprojection_px: float, method_solve
) -> list[str]:
    """Raise :class:`ResidualError` when ``rep`` (the written solver's SolverReport) exceeds a limit.

    Returns warnings: residuals above a third of a limit (still far above a good run) with their
    likely cause.
    """
    rms, px = rep.residual_rms_mm, rep.reprojection_rms_px
    over = []
    if not rms <= max_marker_rms_mm:
        over.append(f"marker RMS {rms:.1f} mm > {max_marker_rms_mm:g} mm (--max-marker-rms)")
    if not px <= max_reprojection_px:
        over.append(f"reprojection RMS {px:.2f} px > {max_reprojection_px:g} px (--max-reprojection)")
    if over:
        raise ResidualError(
            f"{method}: {' and '.join(over)} — far above what the board and the MOCAP allow (a good "
            f"run: about 1 mm and 0.5 px); nothing written. Likely cause: "
            f"{likely_cause(rep, pls, board, method_solve)}"
        )
    if rms > max_marker_rms_mm / 3 or px > max_reprojection_px / 3:
        return [
            f"{method}: marker RMS {rms:.1f} mm, reprojection {px:.2f} px — well above a good run (about 1 mm, "
            f"0.5 px), though within the limits (--max-marker-rms {max_marker_rms_mm:g}, --max-reprojection "
            f"{max_reprojection_px:g}). Likely cause: {likely_cause(rep, pls, board, method_solve)}"
        ]
    return []
