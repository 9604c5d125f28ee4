"""Camera-to-World calibration from a static-board run (thesis §6.4.1), with validation.

Steps: detect the chessboard in every colour frame; group static frames into
placements (:mod:`calibration.segments`); find the static placements in the MOCAP
export and pair them in time order; per placement, match the unlabelled MOCAP points
to the board's markers (:mod:`calibration.correspond`) and list the board-pose
candidates (:mod:`calibration.pose`); choose each placement's candidate by
consistency with the markers of the other placements; solve T_world_camera with
every solver of the registry (:mod:`calibration.solvers`), jointly over placements; score each by
per-marker residuals, reprojection of the MOCAP markers into the colour image and
leave-one-placement-out residuals.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calibration.board import BoardSpec, require_markers
from calibration.camera import CameraModel
from calibration.correspond import Correspondence, match_markers
from calibration.detect import PatternGuard, detect, probe_pattern_size
from calibration.errors import CorrespondenceError, DegenerateError, DetectionError
from calibration.placement import Placement
from calibration.pose import PoseCandidate, pose_candidates, pose_covariance
from calibration.segments import image_placements, mocap_placements
from calibration.solvers import METHODS, SOLVERS
from calibration.world import Fit, rotation_angle_deg, solve_rigid
from capture.mocapfile.markers import MarkerData


@dataclass(frozen=True)
class SolverReport:
    """One solver's result and its validation figures (mm, px)."""

    fit: Fit
    residual_rms_mm: float
    residual_max_mm: float
    reprojection_rms_px: float
    per_placement_rms_mm: tuple[float, ...]
    per_marker_mm: dict  # "placement:marker" -> residual norm
    loo_rms_mm: tuple[float, ...] | None  # per held-out placement, None with one placement
    loo_reprojection_px: tuple[float, ...] | None
    note: str = ""


@dataclass(frozen=True)
class ExtrinsicsResult:
    camera: CameraModel
    board: BoardSpec
    placements: tuple[Placement, ...]
    solvers: dict  # method -> SolverReport
    method: str
    offset_mm: float
    n_frames: int
    warnings: tuple[str, ...] = field(default=())

    @property
    def fit(self) -> Fit:
        return self.solvers[self.method].fit


def _to_world(R_wc, t_wc, R_cb, t_cb):
    return R_wc @ R_cb, R_wc @ t_cb + t_wc


def _transform_distance(Ra, ta, Rb, tb) -> float:
    return rotation_angle_deg(Ra @ Rb.T) + float(np.linalg.norm(ta - tb)) / 50.0


def _choose_candidates(cands: list[list[PoseCandidate]], corrs: list[Correspondence]) -> tuple[list[int], list[str]]:
    """Per placement, the candidate whose implied T_world_camera agrees best with the other placements."""
    K = len(cands)
    warns = []
    Twc = []
    for C, corr in zip(cands, corrs):
        lst = []
        for c in C:  # T_wc = T_wb ∘ inv(T_cb)
            Rbc = c.R.T
            tbc = -c.R.T @ c.t
            lst.append(_to_world(corr.R, corr.t, Rbc, tbc))
        Twc.append(lst)
    choice = []
    if K == 1:
        best = min(range(len(cands[0])), key=lambda i: (cands[0][i].flipped, cands[0][i].rms_px))
        choice.append(best)
        warns.append(
            "one placement only: the board pose ambiguity cannot be cross-checked and no "
            "leave-one-out error exists; record 3 or more placements"
        )
        return choice, warns
    for k in range(K):
        scores = []
        for i, (R, t) in enumerate(Twc[k]):
            d = [min(_transform_distance(R, t, R2, t2) for R2, t2 in Twc[j]) for j in range(K) if j != k]
            scores.append(float(np.median(d)) + 1e-3 * cands[k][i].rms_px)
        choice.append(int(np.argmin(scores)))
    return choice, warns


def _residuals(fit: Fit, pls: list[Placement]) -> tuple[np.ndarray, list[np.ndarray]]:
    per = [np.linalg.norm(p.P_cam @ fit.R.T + fit.t - p.P_world, axis=1) for p in pls]
    return np.concatenate(per), per


def _reprojection(fit: Fit, pls: list[Placement], cam: CameraModel) -> np.ndarray:
    """Pixel distances between MOCAP markers projected with T_world_camera and the chessboard-implied markers."""
    out = []
    for p in pls:
        Pc_from_world = (p.P_world - fit.t) @ fit.R  # R^T (p - t)
        out.append(np.linalg.norm(cam.project(Pc_from_world) - cam.project(p.P_cam), axis=1))
    return np.concatenate(out)


def solve_all(pls: list[Placement], cam: CameraModel, offset_mm: float) -> dict:
    """Every solver with residuals, reprojection and leave-one-placement-out figures."""
    out = {}
    for method, solve in SOLVERS.items():
        fit = solve(pls, cam, offset_mm)
        allr, per = _residuals(fit, pls)
        rep = _reprojection(fit, pls, cam)
        per_marker = {f"{p.index}:{n}": float(r) for p, rr in zip(pls, per) for n, r in zip(p.names, rr)}
        loo = loo_px = None
        if len(pls) >= 2:
            loo, loo_px = [], []
            for k in range(len(pls)):
                rest = [p for j, p in enumerate(pls) if j != k]
                f2 = solve(rest, cam, offset_mm)
                r2, _ = _residuals(f2, [pls[k]])
                loo.append(float(np.sqrt((r2**2).mean())))
                loo_px.append(float(np.sqrt((_reprojection(f2, [pls[k]], cam) ** 2).mean())))
        note = ""
        if method == "plain_lstsq" and fit.degenerate:
            note = (
                f"degenerate: rank {fit.rank} of 3 (cond {fit.cond:.3g}); coplanar markers leave the matrix "
                f"undetermined along the board normal — not a valid transformation"
            )
        out[method] = SolverReport(
            fit,
            float(np.sqrt((allr**2).mean())),
            float(allr.max()),
            float(np.sqrt((rep**2).mean())),
            tuple(float(np.sqrt((r**2).mean())) for r in per),
            per_marker,
            None if loo is None else tuple(loo),
            None if loo_px is None else tuple(loo_px),
            note,
        )
    return out


def detect_all(
    frames, board: BoardSpec, cam: CameraModel | None, progress=None
) -> tuple[list, list[str], tuple[int, int] | None, object]:
    """Detect the chessboard in every frame: (corners list with None, labels, image size, first image)."""
    corners, labels = [], []
    size = None
    first = None
    guard = None
    for label, img in frames:
        if size is None:
            size = (img.shape[1], img.shape[0])
            first = img
            if cam is not None:
                cam.check_size(size[0], size[1], f"frame {label}")
        if guard is None:
            guard = PatternGuard(board.cols, board.rows, board.source or board.board_id)
        d = detect(img, board.cols, board.rows)
        guard.seen(f"frame {label}", img, d)
        corners.append(None if d is None else d.corners)
        labels.append(label)
        if progress is not None:
            progress(1)
    return corners, labels, size, first


def calibrate_extrinsics(
    corners: list,
    labels: list[str],
    mocap: MarkerData,
    board: BoardSpec,
    cam: CameraModel,
    *,
    method: str = "rigid",
    offset_mm: float = 200.0,
    first_image: np.ndarray | None = None,
    max_missing: int = 3,
    max_extra: int = 6,
    min_frames: int = 3,
    min_spread_deg: float = 5.0,
    min_spread_mm: float = 100.0,
    max_marker_rms_mm: float | None = None,
    max_reprojection_px: float | None = None,
) -> ExtrinsicsResult:
    """Solve T_world_camera from per-frame corners and a MOCAP export (see module docstring).

    corners : per colour frame (N, 2) corners or None; labels : per frame label.
    max_marker_rms_mm, max_reprojection_px : residual limits of the ``method`` solver (defaults
    :data:`calibration.sanity.MAX_MARKER_RMS_MM`, ``MAX_REPROJECTION_PX``); above either,
    :class:`~calibration.errors.ResidualError` names the likely cause (:mod:`calibration.sanity`).
    """
    require_markers(board)
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}")
    n = len(corners)
    if not any(c is not None for c in corners):
        if first_image is not None:
            other = probe_pattern_size(first_image, board.cols, board.rows)
            if other is not None:
                raise DetectionError(
                    f"board file {board.source or board.board_id} says {board.cols}x{board.rows} inner corners, but "
                    f"{labels[0]} shows a {other[0]}x{other[1]} chessboard; fix 'pattern' in the board file"
                )
        raise DetectionError(
            f"no {board.cols}x{board.rows} chessboard found in any of the {n} colour frames; is the board in view "
            f"and does the board file ({board.source or board.board_id}) match it?"
        )
    ipl = image_placements(corners, min_frames=min_frames)
    if not ipl:
        raise DetectionError(
            f"the board is seen in {sum(c is not None for c in corners)} of {n} frames but never held still for "
            f"{min_frames} frames; hold the board still for about a second at each placement"
        )
    mpl = mocap_placements(mocap.positions, mocap.labels, mocap.rate_hz)
    if len(mpl) != len(ipl):
        raise CorrespondenceError(
            f"the colour frames show {len(ipl)} static board placement(s) but the MOCAP file {mocap.source} shows "
            f"{len(mpl)}; both must record the same placements (start MOCAP before the first placement, keep the "
            f"board in the camera's view while it is still)"
        )
    cands, corrs = [], []
    obj = board.object_points.astype(float)
    layout = board.marker_points
    for k, (ip, mp) in enumerate(zip(ipl, mpl)):
        where = (
            f"placement {k + 1} (frames {labels[ip.frames[0]]}…{labels[ip.frames[-1]]}, "
            f"MOCAP samples {mp.samples[0] + 1}–{mp.samples[1]})"
        )
        corr = match_markers(
            layout,
            board.marker_names,
            mp.points,
            asymmetric=board.asymmetric_marker,
            square_mm=board.square_mm,
            max_missing=max_missing,
            max_extra=max_extra,
            where=where,
        )
        corrs.append(corr)
        cands.append(pose_candidates(obj, ip.corners, cam, board.symmetric_pattern))
    choice, warns = _choose_candidates(cands, corrs)
    pls: list[Placement] = []
    for k, (ip, mp, C, corr, ci) in enumerate(zip(ipl, mpl, cands, corrs, choice)):
        c = C[ci]
        c_corners = ip.corners[::-1] if c.flipped else ip.corners
        ratio = c.ippe_ratio if c.ippe_rank == 0 else 1.0 / c.ippe_ratio
        s_rot, s_t = pose_covariance(obj, c_corners, cam, c.R, c.t)
        L = layout[corr.layout_index]
        Pc = L @ c.R.T + c.t
        Pw = mp.points[corr.point_index]
        pls.append(
            Placement(
                k,
                (ip.frames[0], ip.frames[-1] + 1),
                mp.samples,
                c.R,
                c.t,
                c.rms_px,
                s_rot,
                s_t,
                ratio,
                c.flipped,
                tuple(board.marker_names[i] for i in corr.layout_index),
                Pc,
                Pw,
                c.R[:, 2].copy(),
                corr.R[:, 2].copy(),
                corr.missing,
                len(corr.extra),
                corr.rms_mm,
                c_corners,
                labels[ip.frames[len(ip.frames) // 2]],
                obj @ corr.R.T + corr.t,
            )
        )
        if ratio < 1.2:
            warns.append(
                f"placement {k + 1}: the two planar pose solutions fit the image almost equally well "
                f"(ratio {ratio:.2f}); chosen by the MOCAP markers — tilt the board more"
            )
    if len(pls) >= 2:
        angs = [rotation_angle_deg(a.R_cb @ b.R_cb.T) for i, a in enumerate(pls) for b in pls[i + 1 :]]
        dists = [float(np.linalg.norm(a.t_cb - b.t_cb)) for i, a in enumerate(pls) for b in pls[i + 1 :]]
        spread = (max(angs), max(dists))
        if spread[0] < min_spread_deg and spread[1] < min_spread_mm:
            raise DegenerateError(
                f"the {len(pls)} placements are nearly the same (at most {spread[0]:.1f}° and {spread[1]:.0f} mm "
                f"apart); move the board to different positions and tilts in the MOCAP volume (≥ {min_spread_mm:.0f} mm "
                f"or ≥ {min_spread_deg:.0f}° apart), or record a single placement"
            )
    solvers = solve_all(pls, cam, offset_mm)
    for m in METHODS:
        rep = solvers[m]
        if rep.loo_rms_mm is not None:
            worst = int(np.argmax(rep.loo_rms_mm))
            if rep.loo_rms_mm[worst] > 5 * max(np.median(rep.loo_rms_mm), 1.0):
                warns.append(
                    f"{m}: placement {worst + 1} disagrees with the others (leave-one-out "
                    f"{rep.loo_rms_mm[worst]:.1f} mm); was the board moved during its MOCAP recording?"
                )
    from calibration import sanity

    warns += sanity.check_residuals(
        solvers[method],
        method,
        pls,
        board,
        sanity.MAX_MARKER_RMS_MM if max_marker_rms_mm is None else max_marker_rms_mm,
        sanity.MAX_REPROJECTION_PX if max_reprojection_px is None else max_reprojection_px,
        solve_rigid,
    )
    return ExtrinsicsResult(cam, board, tuple(pls), solvers, method, offset_mm, n, tuple(warns))
