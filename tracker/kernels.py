"""Compiled kernels (numba) of the detector's hot path: the dense m1/m2/m3 maps (§6.1.2).

The pure-Python reference of the same computation is ``tests/tracker/test_detect.py::m_maps_slow``
(the oracle of the tests).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False)
def m_maps(depth: np.ndarray, fx: float, step: int, n_dir: int, range_mm: float, jump_mm: float,
           with_m23: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Dense m1 (and m2, m3) maps on a grid sub-sampled every ``step`` pixels (§6.1.1–6.1.2).

    depth : (H, W) uint16 foreground depth, mm, 0 outside the foreground.
    For each grid pixel in the foreground, ``n_dir`` directions are searched radially from
    1 pixel up to ``range_mm`` converted to pixels at that pixel's depth (``range_mm·fx/z``);
    a direction scores 1 (V1) when a sharp depth *increase* (> ``jump_mm``, or leaving the
    foreground) is met within the range. m1 = mean(V1); m2/m3 = mean(V1 XOR V1 rotated by a
    quarter / half circle). Returns three (ceil(H/step), ceil(W/step)) float32 maps, −1 outside
    the foreground, and a uint8 map of the number of runs of 0s on the V1 ring (the "opening"
    count of §5.2.2: an endpoint body part opens to one side only).
    """
    H, W = depth.shape
    Hg = (H + step - 1) // step
    Wg = (W + step - 1) // step
    m1 = np.full((Hg, Wg), -1.0, np.float32)
    m2 = np.full((Hg, Wg), -1.0, np.float32)
    m3 = np.full((Hg, Wg), -1.0, np.float32)
    runs = np.zeros((Hg, Wg), np.uint8)
    cs = np.empty(n_dir)
    sn = np.empty(n_dir)
    for k in range(n_dir):
        a = 2.0 * np.pi * k / n_dir
        cs[k] = np.cos(a)
        sn[k] = -np.sin(a)  # clockwise in image coordinates (y down)
    v1 = np.zeros(n_dir, np.uint8)
    q4 = n_dir // 4
    q2 = n_dir // 2
    for gi in range(Hg):
        y0 = gi * step
        for gj in range(Wg):
            x0 = gj * step
            z = float(depth[y0, x0])
            if z <= 0.0:
                continue
            r = range_mm * fx / z
            nr = int(r)
            hits = 0
            for k in range(n_dir):
                v1[k] = 0
                for t in range(1, nr + 1):
                    xi = int(x0 + cs[k] * t + 0.5)
                    yi = int(y0 + sn[k] * t + 0.5)
                    if xi < 0 or yi < 0 or xi >= W or yi >= H:
                        v1[k] = 1
                        break
                    d = float(depth[yi, xi])
                    if d <= 0.0 or d - z > jump_mm:
                        v1[k] = 1
                        break
                hits += v1[k]
            m1[gi, gj] = hits / n_dir
            nrun = 0
            for k in range(n_dir):
                if v1[k] == 0 and v1[(k + n_dir - 1) % n_dir] == 1:
                    nrun += 1
            if nrun == 0 and hits == 0:
                nrun = 1
            runs[gi, gj] = nrun
            if with_m23:
                a2 = 0
                a3 = 0
                for k in range(n_dir):
                    a2 += v1[k] ^ v1[(k + q4) % n_dir]
                    a3 += v1[k] ^ v1[(k + q2) % n_dir]
                m2[gi, gj] = a2 / n_dir
                m3[gi, gj] = a3 / n_dir
    return m1, m2, m3, runs
