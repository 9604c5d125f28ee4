"""Subject model from MOCAP: bone lengths and per-joint depth suppression (thesis §6.4.3, §6.3).

Thesis §6.4.3: "Bone lengths and the joint suppression depth values are calculated using
the MOCAP data for each human subject. The final result is obtained by averaging over all
the frames". §6.3: "the depth sensed by the depth camera is the surface depth, so a certain
amount of depth suppression needs to be considered".

- Bone length: distance between joint centres (:data:`postproc.markerset.BONES`), robust
  average (median) over the frames where both ends were measured, with spread (1.4826 MAD)
  and the count.
- Depth suppression of a joint: how far the visible body surface lies in front of the
  joint centre along the camera ray. The joint's two markers sit on opposite sides of the
  limb, on the surface (marker centre one marker radius off the skin); modelling the
  cross-section as round, the surface facing the camera lies
  ``|m_a - m_b| / 2 - marker_radius`` in front of the centre, whatever the limb's
  orientation. Median over measured frames, with spread.

The subject file (YAML, read by the tracker)::

    kinlab_subject: 1
    subject: S1
    units: mm
    joints: [H, N, ...]
    bones: {P-RH: {length: .., spread: .., n: ..}, ...}      # P = pelvis centre (mid RH, LH)
    depth_suppression: {H: {value: .., spread: .., n: ..}, ...}
    source: {...}
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from postproc.markerset import BONES, JOINTS, MarkerSet

MARKER_RADIUS_MM = 7.0  # 14 mm markers (thesis' lab; labsim uses the same)


def _robust(v: np.ndarray) -> dict:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"value": None, "spread": None, "n": 0}
    m = float(np.median(v))
    return {"value": round(m, 2), "spread": round(float(1.4826 * np.median(np.abs(v - m))), 2), "n": int(v.size)}


def bone_lengths(joints: np.ndarray, joint_measured: np.ndarray) -> dict[str, dict]:
    """Robust bone lengths. joints (T, 14, 3) mm; joint_measured (T, 14) bool."""
    J = {n: i for i, n in enumerate(JOINTS)}
    P = 0.5 * (joints[:, J["RH"]] + joints[:, J["LH"]])
    Pm = joint_measured[:, J["RH"]] & joint_measured[:, J["LH"]]
    out = {}
    for a, b in BONES:
        pa, ma = (P, Pm) if a == "P" else (joints[:, J[a]], joint_measured[:, J[a]])
        pb, mb = joints[:, J[b]], joint_measured[:, J[b]]
        L = np.linalg.norm(pa - pb, axis=1)
        L[~(ma & mb)] = np.nan
        r = _robust(L)
        out[f"{a}-{b}"] = {"length": r["value"], "spread": r["spread"], "n": r["n"]}
    return out


def depth_suppression(
    positions: np.ndarray,
    measured: np.ndarray,
    labels: tuple[str, ...],
    ms: MarkerSet,
    marker_radius_mm: float = MARKER_RADIUS_MM,
) -> dict[str, dict]:
    """Per-joint depth suppression (mm). positions (T, K, 3) mm; measured (T, K) bool."""
    idx = {n: i for i, n in enumerate(labels)}
    pairs = ms.pairs()
    out: dict[str, dict] = {}
    for j in JOINTS:
        mk = pairs.get(j) if j != "N" else (None if isinstance(ms.neck, str) else tuple(ms.neck))
        if not mk or len(mk) < 2:
            out[j] = {"value": None, "spread": None, "n": 0, "note": "derived joint: no marker pair"}
            continue
        a, b = idx[mk[0]], idx[mk[1]]
        d = np.linalg.norm(positions[:, a] - positions[:, b], axis=1) / 2.0 - marker_radius_mm
        d[~(measured[:, a] & measured[:, b])] = np.nan
        out[j] = _robust(d)
    if out["N"]["value"] is None:
        # neck from the shoulders: the trunk's front-back half depth at the shoulders
        rs, ls = out["RS"], out["LS"]
        if rs["value"] is not None and ls["value"] is not None:
            out["N"] = {
                "value": round(0.5 * (rs["value"] + ls["value"]), 2),
                "spread": round(0.5 * (rs["spread"] + ls["spread"]), 2),
                "n": min(rs["n"], ls["n"]),
                "note": "mean of RS and LS (neck derived from the shoulders)",
            }
    return out


def subject_doc(subject: str, bones: dict, suppression: dict, source: dict) -> dict:
    return {
        "kinlab_subject": 1,
        "subject": subject,
        "units": "mm",
        "joints": list(JOINTS),
        "bones": bones,
        "depth_suppression": suppression,
        "source": source,
    }


def write_subject(path: str | Path, doc: dict) -> None:
    import yaml

    from capture.atomic import write_text

    write_text(path, yaml.safe_dump(doc, sort_keys=False))


def read_subject(path: str | Path) -> dict:
    import yaml

    return yaml.safe_load(Path(path).read_text())
