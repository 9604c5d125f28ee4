"""Match unlabelled MOCAP points to the board's marker layout (thesis §6.4.1: 32 + 1 asymmetric markers).

A MOCAP system reports a static object as unlabelled points; some markers may be
missing and phantoms (reflections) may be present. The board plane is fitted to
the points; the layout is laid into it at every in-plane angle (3° steps) and
both normal signs, the best-scoring distinct starts are refined by ICP with
one-to-one Hungarian assignment (scipy ``linear_sum_assignment``) and a
shrinking gate. The asymmetric marker makes exactly one alignment match one
more marker than its mirror images; if the best two tie, the correspondence is
ambiguous and we say so rather than guess.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from calibration.errors import CorrespondenceError
from calibration.kabsch import kabsch


@dataclass(frozen=True)
class Correspondence:
    """Layout ↔ MOCAP assignment of one placement.

    Attributes
    ----------
    layout_index : (Q,) int, matched layout markers.
    point_index : (Q,) int, the MOCAP point each is matched to.
    R, t : T_world_board fitted to the matches (mm).
    rms_mm : float, RMS distance of the matches after the fit.
    missing : tuple of layout marker names not seen.
    extra : (E,) int, MOCAP points left unmatched (phantoms).
    runner_up : int, matches of the best alignment of another symmetry class.
    """

    layout_index: np.ndarray
    point_index: np.ndarray
    R: np.ndarray
    t: np.ndarray
    rms_mm: float
    missing: tuple[str, ...]
    extra: np.ndarray
    runner_up: int


def _axes(X: np.ndarray) -> np.ndarray:
    """(3, 3) principal axes (columns, decreasing variance), right-handed."""
    _, _, Vt = np.linalg.svd(X - X.mean(axis=0), full_matrices=True)
    E = Vt.T.copy()
    if np.linalg.det(E) < 0:
        E[:, 2] *= -1
    return E


def _icp(L: np.ndarray, P: np.ndarray, R: np.ndarray, t: np.ndarray, gates: list[float]):
    for g in gates:
        for _ in range(3):
            Q = L @ R.T + t
            C = ((Q[:, None, :] - P[None, :, :]) ** 2).sum(axis=2)
            big = 1e12
            Cg = np.where(C <= g * g, C, big)
            li, pi = linear_sum_assignment(Cg)
            ok = Cg[li, pi] < big
            li, pi = li[ok], pi[ok]
            if len(li) < 3:
                return R, t, li, pi
            R, t = kabsch(L[li], P[pi])
    Q = L @ R.T + t
    C = ((Q[:, None, :] - P[None, :, :]) ** 2).sum(axis=2)
    Cg = np.where(C <= gates[-1] ** 2, C, 1e12)
    li, pi = linear_sum_assignment(Cg)
    ok = Cg[li, pi] < 1e12
    return R, t, li[ok], pi[ok]


def match_markers(
    layout: np.ndarray,
    names: tuple[str, ...],
    points: np.ndarray,
    *,
    asymmetric: str | None = None,
    square_mm: float = 80.0,
    max_missing: int = 3,
    max_extra: int = 6,
    gate_mm: float = 10.0,
    where: str = "placement",
) -> Correspondence:
    """Assign (P, 3) unlabelled world points to the (M, 3) board-frame layout.

    Raises CorrespondenceError (with ``where`` in the message) when too few or too
    many points, when no alignment fits, or when the alignment is ambiguous.
    """
    L = np.asarray(layout, float)
    P_all = np.asarray(points, float)
    fin = np.nonzero(np.isfinite(P_all).all(axis=1))[0]
    P = P_all[fin]
    M = len(L)
    if len(P) < M - max_missing:
        raise CorrespondenceError(
            f"{where}: only {len(P)} MOCAP points but the board has {M} markers (at most {max_missing} may be "
            f"missing); make sure the MOCAP cameras see the whole board, then record this placement again"
        )
    if len(P) > M + max_extra:
        raise CorrespondenceError(
            f"{where}: {len(P)} MOCAP points but the board has {M} markers (at most {max_extra} phantoms "
            f"tolerated); clear other reflective objects from the volume or mask them in the MOCAP software"
        )
    # drop points far from the bulk (stray reflections elsewhere in the volume)
    diag = float(np.linalg.norm(L.max(axis=0) - L.min(axis=0)))
    med = np.median(P, axis=0)
    near = np.linalg.norm(P - med, axis=1) <= 0.75 * diag + 100.0
    idx_near = np.nonzero(near)[0]
    Pn = P[near]
    # robust start: board plane from the points, then a search over the in-plane angle and
    # both normal signs (a phantom tilts principal axes by degrees, so they are not used in-plane)
    EP = _axes(Pn)
    c = Pn.mean(axis=0)
    u, v, nrm = EP[:, 0], EP[:, 1], EP[:, 2]
    starts = []
    for sgn in (1.0, -1.0):
        for th in np.radians(np.arange(0.0, 360.0, 3.0)):
            a = np.cos(th) * u + np.sin(th) * v
            z = sgn * nrm
            R0 = np.stack([a, np.cross(z, a), z], axis=1)
            t0 = c - R0 @ L.mean(axis=0)
            Q = L @ R0.T + t0
            d = np.sqrt(((Q[:, None, :] - Pn[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
            starts.append((int((d < 0.3 * square_mm).sum()), -float(d.mean()), R0, t0))
    starts.sort(key=lambda r: (r[0], r[1]), reverse=True)
    picked: list[tuple[int, float, np.ndarray, np.ndarray]] = []
    for st in starts:
        if all(np.degrees(np.arccos(np.clip((np.trace(st[2] @ p[2].T) - 1) / 2, -1, 1))) > 15 for p in picked):
            picked.append(st)
        if len(picked) == 8:
            break
    gates = [0.6 * square_mm, 0.3 * square_mm, 0.15 * square_mm, gate_mm]
    results = []
    for _, _, R0, t0 in picked:
        R, t, li, pi = _icp(L, Pn, R0, t0, gates)
        if len(li) >= 3:
            r = np.linalg.norm(L[li] @ R.T + t - Pn[pi], axis=1)
            rms = float(np.sqrt((r**2).mean()))
        else:
            rms = float("inf")
        results.append((len(li), -rms, R, t, li, pi))
    results.sort(key=lambda r: (r[0], r[1]), reverse=True)
    best = results[0]
    n, _, R, t, li, pi = best
    # the runner-up: best alignment that differs in rotation by more than 90°
    runner = 0
    for r in results[1:]:
        ang = np.degrees(np.arccos(np.clip((np.trace(r[2] @ R.T) - 1) / 2, -1, 1)))
        if ang > 90:
            runner = max(runner, r[0])
    if n < M - max_missing:
        raise CorrespondenceError(
            f"{where}: the MOCAP points do not fit the board layout (best alignment matches {n} of {M} markers "
            f"within {gate_mm:.0f} mm); check square_mm and the marker positions in the board file"
        )
    asym_i = names.index(asymmetric) if asymmetric in names else None
    if runner >= n:
        hint = ""
        if asym_i is not None and asym_i not in set(li.tolist()):
            hint = f" — the asymmetric marker '{asymmetric}' is not seen"
        raise CorrespondenceError(
            f"{where}: ambiguous marker correspondence: two mirror alignments of the board both match {n} of "
            f"{M} markers{hint}; make sure the asymmetric marker is visible to the MOCAP cameras"
        )
    r = np.linalg.norm(L[li] @ R.T + t - Pn[pi], axis=1)
    missing = tuple(names[i] for i in sorted(set(range(M)) - set(li.tolist())))
    point_index = fin[idx_near[pi]]
    extra = np.array(sorted(set(range(len(P_all))) - set(point_index.tolist())), dtype=int)
    order = np.argsort(li)
    return Correspondence(li[order], point_index[order], R, t, float(np.sqrt((r**2).mean())), missing, extra, runner)
