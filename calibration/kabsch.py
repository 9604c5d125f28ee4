"""Rigid and affine point-set fits (Camera-to-World solvers, thesis §6.4.1).

All inputs are centred before the SVD / least squares (numerical hygiene).
"""

from __future__ import annotations

import numpy as np


def kabsch(A: np.ndarray, B: np.ndarray, w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rigid (R, t) minimising Σ w ||R a + t - b||², det R = +1 (Kabsch / Umeyama without scale).

    A, B : (N, 3) corresponding points; w : (N,) non-negative weights or None.
    Returns R (3, 3) proper rotation, t (3,).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    w = np.ones(len(A)) if w is None else np.asarray(w, float)
    w = w / w.sum()
    ca = w @ A
    cb = w @ B
    H = (A - ca).T @ ((B - cb) * w[:, None])
    U, S, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    D = np.diag([1.0, 1.0, d if d != 0 else 1.0])
    R = Vt.T @ D @ U.T
    return R, cb - R @ ca


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """Proper rotation nearest (Frobenius) to a (3, 3) matrix: U diag(1, 1, det(UVᵀ)) Vᵀ."""
    U, _, Vt = np.linalg.svd(np.asarray(M, float))
    d = np.sign(np.linalg.det(U @ Vt))
    return U @ np.diag([1.0, 1.0, d if d != 0 else 1.0]) @ Vt


def affine_lstsq(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, float]:
    """General 3 × 4 least squares B ≈ M a + t (12 unknowns, no constraint) — the thesis' "least square sense".

    A, B : (N, 3). Returns M (3, 3), t (3,), rank of the centred design (≤ 3) and its
    condition number (inf when rank-deficient). Coplanar ``A`` gives rank 2: the matrix
    is then undetermined along the plane normal (the degeneracy the thesis fixes with
    virtual markers).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    X = A - ca
    scale = np.sqrt((X**2).sum(axis=1).mean())
    Xs = X / scale
    sol, _, rank, sv = np.linalg.lstsq(Xs, B - cb, rcond=1e-9)
    M = (sol / scale).T
    cond = float(sv[0] / sv[-1]) if sv[-1] > 1e-9 * sv[0] else float("inf")
    return M, cb - M @ ca, int(rank), cond
