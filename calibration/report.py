"""Validation outputs: overlay PNG per placement, JSON and Markdown reports (thesis §6.4.3: "validated by
inspecting the projection result of the MOCAP markers onto the colour images")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from calibration.camera import CameraModel


def draw_overlay(image: np.ndarray, placement, res, legend: bool = True) -> np.ndarray:
    """BGR overlay of one placement: detected corners, board axes, chessboard-implied markers (white
    circles), MOCAP markers projected with each solver's T_world_camera (rigid: green +, thesis: magenta x)."""
    import cv2

    cam: CameraModel = res.camera
    img = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR)
    b = res.board
    cv2.drawChessboardCorners(img, (b.cols, b.rows), placement.corners.astype(np.float32).reshape(-1, 1, 2), True)
    rv, _ = cv2.Rodrigues(placement.R_cb)
    cv2.drawFrameAxes(img, cam.K, cam.D, rv, placement.t_cb, 2 * b.square_mm, 2)
    for uv in cam.project(placement.P_cam):
        cv2.circle(img, (int(round(uv[0])), int(round(uv[1]))), 6, (255, 255, 255), 1, cv2.LINE_AA)
    styles = {"rigid": ((0, 220, 0), cv2.MARKER_CROSS), "virtual_lstsq": ((255, 0, 255), cv2.MARKER_TILTED_CROSS)}
    for m, (col, mk) in styles.items():
        fit = res.solvers[m].fit
        Pc = (placement.P_world - fit.t) @ fit.R
        for uv in cam.project(Pc):
            if np.all(np.isfinite(uv)):
                cv2.drawMarker(img, (int(round(uv[0])), int(round(uv[1]))), col, mk, 9, 1, cv2.LINE_AA)
    if legend:
        rep = res.solvers[res.method]
        lines = [
            f"placement {placement.index + 1}: {len(placement.names)} markers, missing: {', '.join(placement.missing) or 'none'}",
            "o board markers (chessboard pose)  + MOCAP, rigid  x MOCAP, thesis",
            f"residual {rep.per_placement_rms_mm[placement.index]:.2f} mm, pose fit {placement.pose_rms_px:.2f} px",
        ]
        cv2.rectangle(img, (0, 0), (img.shape[1], 8 + 16 * len(lines)), (0, 0, 0), -1)
        for i, s in enumerate(lines):
            cv2.putText(img, s, (6, 16 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    # zoomed panel of the board region beside the full frame
    uv = placement.corners
    x0, y0 = np.floor(uv.min(axis=0) - 2.5 * placement_square_px(placement)).astype(int)
    x1, y1 = np.ceil(uv.max(axis=0) + 2.5 * placement_square_px(placement)).astype(int)
    H, W = img.shape[:2]
    x0, y0, x1, y1 = max(0, x0), max(8 + 16 * 3, y0), min(W, x1), min(H, y1)
    if x1 - x0 > 10 and y1 - y0 > 10:
        crop = img[y0:y1, x0:x1]
        f = H / crop.shape[0]
        zoom = cv2.resize(crop, (int(crop.shape[1] * f), H), interpolation=cv2.INTER_NEAREST)
        img = np.hstack([img, np.zeros((H, 4, 3), np.uint8), zoom])
    return img


def placement_square_px(placement) -> float:
    """Approximate imaged square size of a placement, px."""
    c = placement.corners
    return float(np.median(np.linalg.norm(np.diff(c, axis=0), axis=1)))


def write_overlays(res, images: dict, out_dir: Path) -> list[Path]:
    """images : placement index -> RGB image. Writes out_dir/placement_XX.png."""
    import cv2

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for p in res.placements:
        if p.index in images:
            path = out_dir / f"placement_{p.index + 1:02d}.png"
            cv2.imwrite(str(path), draw_overlay(images[p.index], p, res))
            paths.append(path)
    return paths


def summary(res) -> dict:
    """Side-by-side solver figures, JSON-ready."""
    out = {"method": res.method, "placements": len(res.placements), "solvers": {}, "warnings": list(res.warnings)}
    for m, r in res.solvers.items():
        out["solvers"][m] = {
            "marker_rms_mm": r.residual_rms_mm,
            "marker_max_mm": r.residual_max_mm,
            "reprojection_rms_px": r.reprojection_rms_px,
            "loo_rms_mm": None if r.loo_rms_mm is None else list(r.loo_rms_mm),
            "loo_reprojection_px": None if r.loo_reprojection_px is None else list(r.loo_reprojection_px),
            "degenerate": bool(r.fit.degenerate),
            "rank": r.fit.rank,
            "note": r.note,
            "t_world_camera_mm": [float(v) for v in r.fit.t],
        }
    return out


def _fmt(v, nd=2):
    if v is None:
        return "n/a"
    if isinstance(v, (list, tuple)):
        return "n/a" if not v else f"{np.median(v):.{nd}f} (max {np.max(v):.{nd}f})"
    return f"{v:.{nd}f}" if np.isfinite(v) else "n/a"


def markdown(res, calib_path: str, depth: dict | None = None) -> str:
    s = summary(res)
    lines = [
        "# Camera-to-World calibration",
        "",
        f"- output: `{calib_path}`",
        f"- board: {res.board.board_id}",
        f"- placements: {len(res.placements)}, colour frames: {res.n_frames}",
        f"- method written: **{res.method}**",
        "",
        "| solver | marker RMS mm | max mm | reprojection px | leave-one-out mm (median, max) | note |",
        "|---|---|---|---|---|---|",
    ]
    for m, r in s["solvers"].items():
        lines.append(
            f"| {m} | {_fmt(r['marker_rms_mm'])} | {_fmt(r['marker_max_mm'])} | {_fmt(r['reprojection_rms_px'], 3)} "
            f"| {_fmt(r['loo_rms_mm'])} | {r['note']} |"
        )
    lines += [
        "",
        "| placement | markers | missing | phantoms | pose px | σ rot ° | σ t mm | IPPE ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in res.placements:
        lines.append(
            f"| {p.index + 1} | {len(p.names)} | {', '.join(p.missing) or '-'} | {p.phantoms} | {p.pose_rms_px:.3f} "
            f"| {p.sigma_rot_deg:.3f} | {p.sigma_t_mm:.2f} | {p.ippe_ratio:.1f} |"
        )
    if depth:
        lines += [
            "",
            "Depth check (registered depth vs the calibrated board plane):",
            "",
            "| placement | median mm | robust σ mm | pixels |",
            "|---|---|---|---|",
        ]
        for k, dd in sorted(depth.items()):
            lines.append(f"| {k + 1} | {dd['median_mm']:+.1f} | {dd['robust_sigma_mm']:.1f} | {dd['pixels']} |")
    if res.warnings:
        lines += ["", "## Warnings", ""] + [f"- {w}" for w in res.warnings]
    return "\n".join(lines) + "\n"


def write_reports(res, out_dir: Path, calib_path: str, depth: dict | None = None) -> tuple[Path, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    j = out_dir / "calibration_report.json"
    s = summary(res)
    if depth:
        s["depth_check"] = {str(k + 1): v for k, v in depth.items()}
    j.write_text(json.dumps(s, indent=1))
    m = out_dir / "calibration_report.md"
    m.write_text(markdown(res, calib_path, depth))
    return j, m
