"""Small synthetic inputs for the importer tests (made in tmp_path, so they run from a bare clone)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def utd_skeleton(n: int, rng: np.random.Generator) -> np.ndarray:
    """(20, 3, n) a standing person 2.5 m away in SDK skeleton space (x = person's right), small jitter."""
    base = np.array(
        [
            [0.0, 0.50, 2.5],
            [0.0, 0.30, 2.5],
            [0.0, 0.0, 2.5],
            [0.0, -0.10, 2.5],  # head, shoulder_c, spine, hip_c
            [-0.18, 0.25, 2.5],
            [-0.22, 0.0, 2.5],
            [-0.24, -0.22, 2.5],
            [-0.25, -0.30, 2.5],  # left arm
            [0.18, 0.25, 2.5],
            [0.22, 0.0, 2.5],
            [0.24, -0.22, 2.5],
            [0.25, -0.30, 2.5],  # right arm
            [-0.09, -0.15, 2.5],
            [-0.10, -0.60, 2.5],
            [-0.10, -1.0, 2.5],
            [-0.10, -1.05, 2.45],  # left leg
            [0.09, -0.15, 2.5],
            [0.10, -0.60, 2.5],
            [0.10, -1.0, 2.5],
            [0.10, -1.05, 2.45],  # right leg
        ]
    )
    S = base[:, :, None] + rng.normal(0, 0.003, (20, 3, n))
    return S


def utd_depth(n: int) -> np.ndarray:
    """(240, 320, n) uint16 mm: a 2.5 m 'person' box, background removed, in the SDK's mirrored image."""
    d = np.zeros((240, 320, n), np.uint16)
    d[60:220, 130:190, :] = 2500
    d[80:140, 100:130, :] = 2480  # an arm on the image's right (person's right in the mirrored image)
    return d


def write_utd(
    folder: Path,
    a: int = 1,
    s: int = 1,
    t: int = 1,
    n: int = 12,
    *,
    depth=None,
    skel=None,
    rng: np.random.Generator | None = None,
    depth_var: str = "d_depth",
    skel_var: str = "d_skel",
) -> Path:
    """Write a{a}_s{s}_t{t}_depth.mat + _skeleton.mat into ``folder``; returns the depth file."""
    import scipy.io

    rng = rng or np.random.default_rng(0)
    folder.mkdir(parents=True, exist_ok=True)
    depth = utd_depth(n) if depth is None else depth
    skel = utd_skeleton(n, rng) if skel is None else skel
    dp = folder / f"a{a}_s{s}_t{t}_depth.mat"
    scipy.io.savemat(dp, {depth_var: depth})
    scipy.io.savemat(folder / f"a{a}_s{s}_t{t}_skeleton.mat", {skel_var: skel})
    return dp


def png_depth_frames(n: int, h: int = 48, w: int = 64, rng: np.random.Generator | None = None) -> np.ndarray:
    """(n, h, w) uint16 mm: a moving box at 1.5-2.5 m over a 3 m wall, some holes."""
    rng = rng or np.random.default_rng(1)
    d = np.full((n, h, w), 3000, np.uint16)
    for i in range(n):
        d[i, 10:40, 5 + i : 25 + i] = 1500 + 50 * i
    d[rng.random(d.shape) < 0.05] = 0
    return d


def write_png_folder(folder: Path, depth: np.ndarray, pattern: str = "depth_{:05d}.png", start: int = 0) -> list[Path]:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i, img in enumerate(depth):
        p = folder / pattern.format(start + i)
        assert cv2.imwrite(str(p), img)
        out.append(p)
    return out
