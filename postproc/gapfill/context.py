"""What every fill of one gap shares: the validation window, the ranked donors, the practice gaps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.gapfill.params import FillParams
from postproc.segments import local_spread


def _refs(v: np.ndarray, a: int, b: int) -> list[int]:
    T = v.shape[0]
    out = []
    if a - 1 >= 0 and v[a - 1]:
        out.append(a - 1)
    if b < T and v[b]:
        out.append(b)
    return out


@dataclass(frozen=True)
class _Context:
    """What every donor fill of one gap shares: the validation window and the ranked donors."""

    a: int  # first frame of the gap
    refs: list[int]  # measured frames of k next to the gap (a - 1 and/or b)
    win: np.ndarray  # (W,) frames of the validation window around the gap
    cand: list[int]  # donors present through the gap and at the refs, most locally rigid first
    spread: dict[int, float]  # local distance spread (mm) to k over the window's measured frames
    n: int  # gap length (frames)
    m: int  # length of the policy's pseudo-gaps (the gap's, shorter without room)
    starts: np.ndarray  # (S,) pseudo-gap starts: window indices s with k measured on s .. s + m + 1
    offs: np.ndarray  # (O,) offsets 1..m of the scored frames inside each pseudo-gap
    rate_hz: float


def _context(
    P: np.ndarray, k: int, a: int, b: int, cand: list[int] | None, rate_hz: float, params: FillParams
) -> _Context | None:
    T, K, _ = P.shape
    v = np.isfinite(P[:, :, 0])
    refs = _refs(v[:, k], a, b)
    if not refs:
        return None
    n = b - a
    W = max(int(round(params.window_s * rate_hz)), 2 * n)
    win = np.arange(max(0, a - W), min(T, b + W))
    kv = v[win, k]
    pool = [j for j in (range(K) if cand is None else cand) if j != k]
    pool = [j for j in pool if v[a:b, j].all() and all(v[r, j] for r in refs)]
    s = local_spread(P, k, np.array(pool, dtype=int), win[kv], min_frames=min(3, int(kv.sum())))
    order = np.argsort(s, kind="stable")
    ranked = [pool[i] for i in order if np.isfinite(s[i])]
    # the policy's pseudo-gaps [s + 1, s + m] inside the marker's measured samples of the window
    bad = np.concatenate([[0], np.cumsum(~kv)])
    m, starts = n, np.zeros(0, dtype=int)
    while m >= 1:
        st = np.arange(0, win.size - m - 1)
        st = st[bad[st + m + 2] - bad[st] == 0]
        if st.size >= params.min_sites:
            starts = st
            break
        m = m // 2
    m = max(m, 1)
    offs = np.unique(np.round(np.linspace(1, m, min(m, params.n_offsets))).astype(int))
    return _Context(a, refs, win, ranked, {pool[i]: float(s[i]) for i in order}, n, m, starts, offs, rate_hz)
