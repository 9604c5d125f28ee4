"""The subject's body model without MOCAP: bone lengths and depth suppression from a reference
skeleton (e.g. the Kinect SDK's, imported with a public dataset) or from depth alone.

Post-processing measures a subject's bones from MOCAP marker pairs (``subject.yaml``, §6.4.2).
Imported recordings have no MOCAP: their reference skeleton is an estimate of its own (the
Kinect SDK's bones change length from frame to frame, by 10 % and more when a limb is hidden),
so lengths are taken as robust medians over the frames where both ends are known. Depth
suppression (§6.3: how far the visible surface lies in front of each model point along the
camera ray) is measured where the reference joints project onto the body in the depth images.
Shapes: reference joints (T, 14, 3) metres in :data:`tracker.skeleton.EVAL_JOINTS` order, NaN
where unknown; depth images (H, W) uint16 mm.
"""

from __future__ import annotations

import numpy as np

from tracker import skeleton as sk
from tracker.errors import TrackerError

_J = {j: i for i, j in enumerate(sk.EVAL_JOINTS)}


class BodyModelError(TrackerError):
    """The body model cannot be measured from what the session holds."""


def _points(J: np.ndarray, name: str) -> np.ndarray:
    if name == "P":
        return 0.5 * (J[:, _J["RH"]] + J[:, _J["LH"]])
    return J[:, _J[name]]


def bone_lengths_from_reference(J: np.ndarray) -> dict[str, float]:
    """Median length (mm) of every bone between two evaluation joints (or the pelvis centre, the
    hips' mid-point) over the frames where both are known. J (T, 14, 3) metres. Bones whose
    ends are never both known are left out (:meth:`BodyDims.from_mm` mirrors the other side)."""
    out: dict[str, float] = {}
    for name, parent, child, *_ in sk.BONES:
        if child not in _J or (parent not in _J and parent != "P"):
            continue
        L = np.linalg.norm(_points(J, child) - _points(J, parent), axis=1)
        L = L[np.isfinite(L)]
        if L.size:
            out[name] = float(np.median(L) * 1000.0)
    return out


def suppression_from_reference(
    J: np.ndarray, depths: list[np.ndarray], K: np.ndarray, frames: list[int], radius_px: int = 1
) -> dict[str, float]:
    """Depth suppression (mm) per evaluation joint: the median over the given frames of the joint's
    depth minus the body surface's depth at its pixel (the median of the valid pixels within
    ``radius_px``). J (T, 14, 3); depths: images of ``frames`` (indices into J). Joints that
    never project onto the body are left out (defaults apply)."""
    vals: dict[str, list[float]] = {j: [] for j in sk.EVAL_JOINTS}
    for img, k in zip(depths, frames):
        H, W = img.shape
        for j, i in _J.items():
            X = J[k, i]
            if not np.all(np.isfinite(X)) or X[2] <= 0:
                continue
            u = int(round(K[0, 0] * X[0] / X[2] + K[0, 2]))
            v = int(round(K[1, 1] * X[1] / X[2] + K[1, 2]))
            if not (radius_px <= u < W - radius_px and radius_px <= v < H - radius_px):
                continue
            patch = img[v - radius_px : v + radius_px + 1, u - radius_px : u + radius_px + 1].astype(float)
            patch = patch[patch > 0]
            if patch.size:
                vals[j].append(X[2] * 1000.0 - float(np.median(patch)))
    out = {}
    for j, diffs in vals.items():
        if len(diffs) >= 3:
            out[j] = float(np.clip(np.median(diffs), 0.0, 200.0))
    return out


def dims_from_reference(
    J: np.ndarray,
    depths: list[np.ndarray],
    frames: list[int],
    K: np.ndarray,
    subject: str = "",
    source: str = "reference skeleton",
) -> sk.BodyDims:
    """:class:`BodyDims` from a reference skeleton J (T, 14, 3) and some of its depth images."""
    if not np.isfinite(J).any():
        raise BodyModelError(f"{source}: no known reference joint in any frame; no body model can be measured")
    bones = bone_lengths_from_reference(J)
    sup = suppression_from_reference(J, depths, K, frames)
    dims = sk.BodyDims.from_mm(bones, sup, subject=subject, source=source)
    return dims
