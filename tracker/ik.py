"""Inverse kinematics: analytic two-link limb IK for proposals (§7.2 future work) and a
least-squares pose fit for initialisation.

Limb IK (:func:`limb_ik`): given each particle's torso (hence shoulder/hip position and
frame) and a target for the wrist/ankle, the elbow/knee angle follows from the triangle
(law of cosines); the elbow/knee lies on a circle around the root-target line, and its
position on that circle (the swivel) is taken from the particle's current elbow/knee plus
Gaussian noise; the 3 shoulder/hip angles are read back from the upper limb's frame
(``R = Rz·Ry·Rx``, Eq. 4.5) and passed through the angle limits.
"""

from __future__ import annotations

import numpy as np

from tracker import skeleton as sk

#: limb → (root point, middle point, end point, first DOF of the 3 root angles, bend DOF,
#:         bend sign (−1 elbow: forearm toward −z of the upper-arm frame; +1 knee), frame of the root)
LIMBS = {
    "rarm": ("RS", "RE", "RW", 12, 15, -1.0, "N"),
    "larm": ("LS", "LE", "LW", 16, 19, -1.0, "N"),
    "rleg": ("RH", "RK", "RA", 20, 23, +1.0, "P"),
    "lleg": ("LH", "LK", "LA", 24, 27, +1.0, "P"),
}
_BONE = {n: i for i, n in enumerate(sk.BONE_NAMES)}


def _parent_frames(X: np.ndarray) -> dict[str, np.ndarray]:
    """Accumulated rotations of the torso frames: "P" (root) and "N" (root·back). (N, 3, 3) each."""
    Rr = sk._joint_rot(X, "root")
    return {"P": Rr, "N": Rr @ sk._joint_rot(X, "back")}


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """(x, y, z) angles with R = Rz(z)·Ry(y)·Rx(x). R (N, 3, 3) → (N, 3)."""
    y = -np.arcsin(np.clip(R[:, 2, 0], -1.0, 1.0))
    x = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    z = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return np.stack([x, y, z], axis=1)


def limb_ik(
    X: np.ndarray,
    limb: str,
    target: np.ndarray,
    dims: sk.BodyDims,
    rng: np.random.Generator,
    swivel_sigma: float = 0.3,
    n_swivel: int = 8,
    uniform_share: float = 0.0,
) -> np.ndarray:
    """States whose ``limb`` end point (wrist/ankle) reaches ``target`` (3,), one per particle.

    X : (N, 28); only the limb's 3 root angles and its bend angle change. Returns (N, 28).
    A target out of reach is approached along the root-target line (limb stretched). The
    swivel starts where the current limb frame bends the middle joint, plus Gaussian noise;
    ``n_swivel`` offsets around the circle are tried and, per particle, the first one (in
    order of distance from the start) whose angles lie within the limits is kept — else the
    one that overshoots them least, reflected back. A share ``uniform_share`` of the particles
    draws its swivel uniformly around the circle instead (the current elbow/knee may be the
    wrong one: it explores the other side).
    """
    a, m, e, i0, ib, sign, frame = LIMBS[limb]
    L1 = dims.lengths[_BONE[f"{a}-{m}"]]
    L2 = dims.lengths[_BONE[f"{m}-{e}"]]
    N = len(X)
    P = sk.forward_kinematics(X, dims)
    S, Ecur = P[:, sk.PT[a]], P[:, sk.PT[m]]
    w = target[None, :] - S
    dist = np.linalg.norm(w, axis=1)
    n = w / np.maximum(dist, 1e-9)[:, None]
    d = np.clip(dist, abs(L1 - L2) + 1e-3, L1 + L2 - 1e-3)
    cos_a = np.clip((L1 * L1 + d * d - L2 * L2) / (2 * L1 * d), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a * cos_a)
    # the middle joint goes where the current limb frame bends it (the elbow out of +z', the
    # knee out of −z' of the upper limb) and toward where it is now, off the root-target line
    Rp = _parent_frames(X)[frame]
    RpT = np.transpose(Rp, (0, 2, 1))
    Rcur = sk._rot(X[:, i0], X[:, i0 + 1], X[:, i0 + 2])
    r = -sign * (Rp @ Rcur)[:, :, 2] + 0.25 * (Ecur - S)
    e1 = r - (r * n).sum(axis=1, keepdims=True) * n
    bad = np.linalg.norm(e1, axis=1) < 1e-6
    e1[bad] = np.cross(n[bad], np.array([1.0, 0.0, 0.0]))
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    phi0 = rng.normal(0.0, swivel_sigma, size=N) if swivel_sigma > 0 else np.zeros(N)
    if uniform_share > 0:
        u = rng.random(N) < uniform_share
        phi0[u] = rng.uniform(-np.pi, np.pi, int(u.sum()))
    W = S + d[:, None] * n
    lim = sk.LIMITS[i0 : i0 + 3]
    offsets = sorted(np.linspace(-np.pi, np.pi, n_swivel, endpoint=False), key=abs)
    best_ang = np.zeros((N, 3))
    best_bend = np.zeros(N)
    best_ex = np.full(N, np.inf)
    for off in offsets:
        phi = phi0 + off
        ring = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
        Emid = S + L1 * (cos_a[:, None] * n + sin_a[:, None] * ring)
        u = (Emid - S) / L1
        f = (W - Emid) / L2
        bend = np.arccos(np.clip((u * f).sum(axis=1), -1.0, 1.0))
        ul = np.einsum("nij,nj->ni", RpT, u)
        fl = np.einsum("nij,nj->ni", RpT, f)
        x1 = np.cross(ul, fl)
        straight = np.linalg.norm(x1, axis=1) < 1e-6
        x1[straight] = Rcur[straight][:, :, 0]  # straight limb: keep the current bend axis
        x1 -= (x1 * ul).sum(axis=1, keepdims=True) * ul
        x1 /= np.linalg.norm(x1, axis=1, keepdims=True)
        z1 = np.cross(x1, ul)
        # lower limb = R·(0, cos θ, sin θ): its z' component must have the bend's sign
        flip = ((fl * z1).sum(axis=1) * sign) < 0
        x1[flip] *= -1
        z1[flip] *= -1
        ang = euler_zyx(np.stack([x1, ul, z1], axis=2))
        # the same rotation as (x + π, π − y, z + π): keep the decomposition nearer the limits
        alt = (np.stack([ang[:, 0] + np.pi, np.pi - ang[:, 1], ang[:, 2] + np.pi], axis=1) + np.pi) % (
            2 * np.pi
        ) - np.pi
        ex1 = (np.maximum(lim[:, 0] - ang, 0) + np.maximum(ang - lim[:, 1], 0)).sum(axis=1)
        ex2 = (np.maximum(lim[:, 0] - alt, 0) + np.maximum(alt - lim[:, 1], 0)).sum(axis=1)
        ang = np.where((ex2 < ex1)[:, None], alt, ang)
        ex = np.minimum(ex1, ex2)
        better = ex < best_ex - 1e-9
        best_ang[better], best_bend[better], best_ex[better] = ang[better], bend[better], ex[better]
        if np.all(best_ex <= 0):
            break
    out = X.copy()
    out[:, i0 : i0 + 3] = best_ang
    out[:, ib] = sign * best_bend
    idx = np.r_[i0 : i0 + 3, ib]
    out[:, idx] = sk.reflect(out[:, idx], sk.LIMITS, idx)
    return out


def end_target(limb: str, detected: np.ndarray, X: np.ndarray, dims: sk.BodyDims) -> np.ndarray:
    """Wrist/ankle target from a detected hand/foot centre (3,): back off by the hand/foot bone.

    The detector sees the surface; the centre lies ``suppression`` behind it (z). The
    wrist lies one hand length from the hand centre toward the shoulder; the ankle one foot
    offset from the foot centre (foot direction turned with the root of the first particle).
    """
    a, _, e, _, _, _, _ = LIMBS[limb]
    end = {"RW": "RHd", "LW": "LHd", "RA": "RFt", "LA": "LFt"}[e]
    c = detected.copy()
    c[2] += dims.suppression[sk.PT[end]]
    Lb = dims.lengths[_BONE[f"{e}-{end}"]]
    if limb.endswith("arm"):
        S = sk.forward_kinematics(X[:1], dims)[0, sk.PT[a]]
        v = S - c
        return c + Lb * v / max(np.linalg.norm(v), 1e-9)
    Rr = sk._joint_rot(X[:1], "root")[0]
    return c - Lb * (Rr @ sk._FOOT_DIR)


def fit_state(
    targets: np.ndarray,
    points: np.ndarray,
    x0: np.ndarray,
    dims: sk.BodyDims,
    active: np.ndarray | None = None,
    prior: float = 0.05,
    max_nfev: int = 200,
) -> np.ndarray:
    """Least-squares pose: states whose model ``points`` best match ``targets``.

    targets : (J, 3) metres, NaN rows ignored. points : (J,) indices into POINTS.
    x0 : (28,) start and prior; ``prior`` weights (angles − x0) in metres per radian.
    active : (28,) bool DOFs to fit (default all). Returns (28,) within the limits.
    """
    from scipy.optimize import least_squares

    ok = np.all(np.isfinite(targets), axis=1)
    T, idx = targets[ok], np.asarray(points)[ok]
    act = np.ones(sk.D, bool) if active is None else np.asarray(active, bool)
    lo, hi = sk.LIMITS[act, 0], sk.LIMITS[act, 1]
    x_start = np.clip(x0[act], lo + 1e-6, hi - 1e-6)

    def full(z):
        x = x0.copy()
        x[act] = z
        return x

    ang = np.arange(sk.D)[act] >= 3

    def res(z):
        P = sk.forward_kinematics(full(z)[None], dims)[0, idx]
        return np.concatenate([(P - T).ravel(), prior * (z - x0[act])[ang]])

    r = least_squares(res, x_start, bounds=(lo, hi), max_nfev=max_nfev, x_scale=1.0)
    return full(r.x)
