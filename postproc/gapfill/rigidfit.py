"""Motion of a donor group: weighted Kabsch for 3+ donors, the twist-free pair fit, a single donor's translation."""

from __future__ import annotations

import numba as nb
import numpy as np

from postproc.gapfill.context import _Context


@nb.njit(cache=True, nogil=True)
def _horn_rotations(H: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """Best rotations R (N, 3, 3) maximising tr(R H_n^T), H (N, 3, 3) = Σ_m w_m (src_m − cs)(dst_nm − cd_n)^T:
    Horn's unit quaternion (1987), the eigenvector of the largest eigenvalue of the symmetric 4×4 matrix
    built from H, by cyclic Jacobi sweeps. Always a proper rotation (what Kabsch's det correction gives)."""
    N = H.shape[0]
    R = np.empty((N, 3, 3))
    A = np.empty((4, 4))
    V = np.empty((4, 4))
    for n in range(N):
        sxx, sxy, sxz = H[n, 0, 0], H[n, 0, 1], H[n, 0, 2]
        syx, syy, syz = H[n, 1, 0], H[n, 1, 1], H[n, 1, 2]
        szx, szy, szz = H[n, 2, 0], H[n, 2, 1], H[n, 2, 2]
        A[0, 0], A[0, 1], A[0, 2], A[0, 3] = sxx + syy + szz, syz - szy, szx - sxz, sxy - syx
        A[1, 1], A[1, 2], A[1, 3] = sxx - syy - szz, sxy + syx, szx + sxz
        A[2, 2], A[2, 3] = -sxx + syy - szz, syz + szy
        A[3, 3] = -sxx - syy + szz
        for i in range(4):
            for j in range(i):
                A[i, j] = A[j, i]
            for j in range(4):
                V[i, j] = 1.0 if i == j else 0.0
        for _sweep in range(50):
            off = 0.0
            dia = 0.0
            for i in range(4):
                dia += A[i, i] * A[i, i]
                for j in range(i + 1, 4):
                    off += A[i, j] * A[i, j]
            if not off > 1e-32 * dia:
                break
            for p in range(3):
                for q in range(p + 1, 4):
                    apq = A[p, q]
                    if apq == 0.0:
                        continue
                    th = (A[q, q] - A[p, p]) / (2.0 * apq)
                    t = 1.0 / (abs(th) + np.sqrt(th * th + 1.0))
                    if th < 0.0:
                        t = -t
                    c = 1.0 / np.sqrt(t * t + 1.0)
                    s = t * c
                    for r in range(4):  # A P (columns p, q)
                        arp, arq = A[r, p], A[r, q]
                        A[r, p], A[r, q] = c * arp - s * arq, s * arp + c * arq
                    for r in range(4):  # P^T (A P) (rows p, q)
                        apr, aqr = A[p, r], A[q, r]
                        A[p, r], A[q, r] = c * apr - s * aqr, s * apr + c * aqr
                    for r in range(4):
                        vrp, vrq = V[r, p], V[r, q]
                        V[r, p], V[r, q] = c * vrp - s * vrq, s * vrp + c * vrq
        b = 0
        for i in range(1, 4):
            if A[i, i] > A[b, b]:
                b = i
        q0, qx, qy, qz = V[0, b], V[1, b], V[2, b], V[3, b]
        nq = q0 * q0 + qx * qx + qy * qy + qz * qz
        q0, qx, qy, qz = q0 / np.sqrt(nq), qx / np.sqrt(nq), qy / np.sqrt(nq), qz / np.sqrt(nq)
        R[n, 0, 0] = q0 * q0 + qx * qx - qy * qy - qz * qz
        R[n, 0, 1] = 2.0 * (qx * qy - q0 * qz)
        R[n, 0, 2] = 2.0 * (qx * qz + q0 * qy)
        R[n, 1, 0] = 2.0 * (qy * qx + q0 * qz)
        R[n, 1, 1] = q0 * q0 - qx * qx + qy * qy - qz * qz
        R[n, 1, 2] = 2.0 * (qy * qz - q0 * qx)
        R[n, 2, 0] = 2.0 * (qz * qx - q0 * qy)
        R[n, 2, 1] = 2.0 * (qz * qy + q0 * qx)
        R[n, 2, 2] = q0 * q0 - qx * qx - qy * qy + qz * qz
    return R


def _kabsch(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted best rotation R (N,3,3) and translation t (N,3) with dst ≈ R src + t.

    src : (M, 3) donor positions at the reference frame; dst : (N, M, 3) at each target frame;
    w : (M,) weights (None = equal). The rotation of each frame by :func:`_horn_rotations` (one numba loop;
    a batched 3×3 SVD was the gap fill's hot spot); the SVD form (Kabsch/Umeyama) is the tests' slow path.
    """
    M = src.shape[0]
    w = np.ones(M) if w is None else np.asarray(w, dtype=np.float64)
    w = w / w.sum()
    cs = w @ src
    cd = np.tensordot(dst, w, axes=([1], [0]))  # (N, 3) weighted centroids
    A = (w[:, None] * (src - cs)).T  # (3, M)
    H = A @ (dst - cd[:, None, :])  # (N, 3, 3) = Σ_m w_m (src_m - cs)(dst_nm - cd_n)^T
    R = _horn_rotations(np.ascontiguousarray(H))
    t = cd - R @ cs
    return R, t


#: a donor pair's axis turned further than this (cosine) from the reference has no well-defined
#: smallest rotation (its rotation axis is lost near 180°): :func:`_axis_fit` declines such frames
AXIS_MIN_COS = -0.99


def _axis_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two donors: the smallest rotation taking the donor axis at the reference (src (2, 3)) to the
    axis at each target frame (dst (N, 2, 3)) — no twist about the axis — and the translation of
    their mid-point. Returns R (N, 3, 3), t (N, 3); NaN (declined, as for a missing donor) in the
    frames where the axis is turned nearly 180° (cosine < :data:`AXIS_MIN_COS`)."""
    u0 = src[1] - src[0]
    u0 = u0 / np.linalg.norm(u0)
    u = dst[:, 1] - dst[:, 0]
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)
    v = np.cross(u0, u)
    c = u @ u0
    Vx = np.zeros((u.shape[0], 3, 3))
    Vx[:, 0, 1], Vx[:, 0, 2], Vx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    Vx[:, 1, 0], Vx[:, 2, 0], Vx[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    R = np.eye(3)[None] + Vx + np.einsum("nij,njk->nik", Vx, Vx) / np.maximum(1.0 + c, 1e-9)[:, None, None]
    t = dst.mean(axis=1) - np.einsum("nij,j->ni", R, src.mean(axis=0))
    flip = c < AXIS_MIN_COS
    R[flip], t[flip] = np.nan, np.nan
    return R, t


def _fit(
    P: np.ndarray, ref: int, S: tuple[int, ...], w: np.ndarray, frames: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Motion of donor group ``S`` from its configuration at ``ref`` to each of ``frames`` (F,):
    R (F, 3, 3), t (F, 3); NaN where a donor is missing."""
    F = frames.size
    R = np.full((F, 3, 3), np.nan)
    t = np.full((F, 3), np.nan)
    ok = np.isfinite(P[frames][:, list(S), 0]).all(axis=1)
    if not ok.any():
        return R, t
    src = P[ref, list(S)]
    dst = P[frames[ok]][:, list(S)]
    if len(S) == 1:
        R[ok] = np.eye(3)
        t[ok] = dst[:, 0] - src[0]
    else:
        R[ok], t[ok] = _axis_fit(src, dst) if len(S) == 2 else _kabsch(src, dst, w)
    return R, t


def _local(P: np.ndarray, k: int, R: np.ndarray, t: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Marker ``k`` in the donor group's frame, R^T (p - t): (F, 3)."""
    return np.einsum("nji,nj->ni", R, P[frames, k] - t)


def _gap_residual(
    P: np.ndarray, ref: int, S: tuple[int, ...], w: np.ndarray, R: np.ndarray, t: np.ndarray, ctx: _Context
) -> float:
    """How far the donor group itself departs from a rigid motion *during* the gap (mm): the weighted RMS
    distance of each donor from where the group's fitted motion puts it, over the gap's frames."""
    i0 = int(np.searchsorted(ctx.win, ctx.a))
    sl = slice(i0, i0 + ctx.n)
    src = P[ref, list(S)]
    pred = np.einsum("nij,mj->nmi", R[sl], src) + t[sl][:, None, :]
    r2 = np.sum((pred - P[ctx.win[sl]][:, list(S)]) ** 2, axis=2)
    wn = w / w.sum()
    return float(np.sqrt(np.mean(r2 @ wn)))
