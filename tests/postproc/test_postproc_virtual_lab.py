"""postproc against the virtual lab's hidden truth (tests may read truth/; postproc never does).

Two short simulated trials (M16 running in place, 4 s; M02 raising the arms, 6 s: the refinement needs
motion) through the real recorder (``kinlab sim trial``), an ideal calibration
built from truth.json (calibration error is the calibration room's test), ``kinlab postproc``.
Thresholds are looser than the benchmark's (bench/postproc_virtual.py: several seeds, 12 s
trials) because this trial is 4 s long.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from postproc_helpers import run_cli

from capture.sessionreader import SessionReader
from postproc.clock import ClockFit


def _ideal_calibration(truth_json: Path, out: Path) -> None:
    import yaml

    t = json.loads(truth_json.read_text())
    i = t["intrinsics"]
    M = np.array(t["T_world_camera_mm"])
    out.write_text(
        yaml.safe_dump(
            {
                "camera_info": {
                    "image_width": i["width"],
                    "image_height": i["height"],
                    "camera_matrix": {"data": [i["fx"], 0, i["cx"], 0, i["fy"], i["cy"], 0, 0, 1]},
                    "distortion_coefficients": {"data": i["dist_k1_k2_p1_p2_k3"]},
                },
                "T_world_camera": {"matrix": M.tolist()},
            }
        )
    )


@pytest.fixture(scope="module")
def vtrial(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    d = tmp_path_factory.mktemp("vlab") / "S1_M16_T1"
    code, _, err = run_cli(
        [
            "sim",
            "trial",
            str(d),
            "--motion",
            "M16",
            "--seed",
            "3",
            "--seconds",
            "4",
            "--background",
            "0.3",
            "--mocap-format",
            "c3d",
        ]
    )
    if code != 0:
        pytest.fail(f"kinlab sim trial failed: {err[-2000:]}")
    _ideal_calibration(d / "truth" / "truth.json", d.parent / "calibration.yaml")
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(d.parent / "calibration.yaml"), "--json"])
    assert code == 0, err
    return d, json.loads(out)


def test_clock_against_truth(vtrial: tuple[Path, dict]) -> None:
    d, rep = vtrial
    truth = json.loads((d / "truth" / "truth.json").read_text())
    mt = np.load(d / "truth" / "mocap_truth.npz")
    frames, expo = mt["mocap_frame"].astype(float), mt["exposure_host_ns"].astype(float)

    def err_ms(key: str) -> float:
        f = ClockFit.from_dict({**rep["clock"][key], "refinement_ns": 0.0})
        return float(np.mean(f.host_ns(frames) - expo) / 1e6)

    assert rep["clock"]["base"] == "box-anchored"
    assert abs(err_ms("box_anchored")) < 0.1
    # the lower envelope keeps the link's minimum latency (0.5–2 ms in the virtual lab)
    lat_min = truth["mocap_clock"]["receive_latency_min_ns"] / 1e6
    assert abs(err_ms("lower_envelope") - lat_min) < 0.3
    for key in ("box_anchored", "lower_envelope"):
        assert abs(rep["clock"][key]["drift_ppm"] - truth["mocap_clock"]["drift_ppm"]) < 5.0


def test_alignment_at_kinect_frames_and_joints(vtrial: tuple[Path, dict]) -> None:
    d, rep = vtrial
    mt = np.load(d / "truth" / "mocap_truth.npz")
    kt = np.load(d / "truth" / "kinect_joints.npz")
    frames, expo = mt["mocap_frame"].astype(float), mt["exposure_host_ns"].astype(float)
    true_by = {int(f): (e, j) for f, e, j in zip(kt["frame_index"], kt["exposure_host_ns"], kt["joints_camera_mm"])}
    rate = rep["mocap"]["rate_hz"]
    align, errs = [], []
    with SessionReader(d, "groundtruth.mcap") as r:
        for m in r.iter_messages(["/groundtruth/joints"]):
            g = m.msg
            e, tj = true_by[int(g.kinect_frame)]
            if expo[0] < e < expo[-1] and np.isfinite(g.mocap_frame):
                align.append((g.mocap_frame - np.interp(float(e), expo, frames)) / rate * 1e3)
            est = np.stack([g.x, g.y, g.z], axis=-1) * 1000.0
            sel = (np.asarray(g.flags) == 0) & np.isfinite(tj).all(1)
            if sel.any():
                errs.append(np.linalg.norm(est[sel] - tj[sel], axis=1))
    align_ms = float(np.mean(align))
    # the Kinect stamps lag the exposure by the device's transfer latency (~17 ms in the virtual
    # lab); without the refinement the alignment is off by that much, with it within 2 ms here
    assert rep["refinement"]["applied"]
    assert abs(align_ms) < 2.0, (align_ms, rep["refinement"])
    e = np.concatenate(errs)
    assert e.size > 500 and np.sqrt(np.mean(e**2)) < 2.0


def virtual_trial(tmp_path: Path, motion: str, seed: int, seconds: float) -> tuple[Path, Path]:
    """``kinlab sim trial`` (0.3 s background, TRC) + an ideal calibration from its truth: (session, calibration.yaml)."""
    d = tmp_path / f"S1_{motion}_T1"
    code, _, err = run_cli(
        [
            "sim",
            "trial",
            str(d),
            "--motion",
            motion,
            "--seed",
            str(seed),
            "--seconds",
            str(seconds),
            "--background",
            "0.3",
            "--mocap-format",
            "trc",
        ]
    )
    if code != 0:
        pytest.fail(f"kinlab sim trial failed: {err[-2000:]}")
    _ideal_calibration(d / "truth" / "truth.json", tmp_path / "calibration.yaml")
    return d, tmp_path / "calibration.yaml"


def _alignment_ms(d: Path, rep: dict) -> float:
    """Mean over Kinect frames of (MOCAP time the ground truth used − MOCAP time at the true exposure), ms."""
    mt = np.load(d / "truth" / "mocap_truth.npz")
    kt = np.load(d / "truth" / "kinect_joints.npz")
    frames, expo = mt["mocap_frame"].astype(float), mt["exposure_host_ns"].astype(float)
    true_e = {int(f): float(e) for f, e in zip(kt["frame_index"], kt["exposure_host_ns"])}
    align = []
    with SessionReader(d, "groundtruth.mcap") as r:
        for m in r.iter_messages(["/groundtruth/joints"]):
            e = true_e[int(m.msg.kinect_frame)]
            if expo[0] < e < expo[-1] and np.isfinite(m.msg.mocap_frame):
                align.append((m.msg.mocap_frame - np.interp(e, expo, frames)) / rep["mocap"]["rate_hz"] * 1e3)
    return float(np.mean(align))


def test_refinement_arm_raising_trial(tmp_path: Path) -> None:
    """M02 (raise arms sideways), 6 s: the refined alignment lands within 1.5 ms of the truth, and the reported
    σ is not understated by much (|error| within 4σ + 0.3 ms). Before the no-depth state and the
    block bootstrap this trial type was off by ±4 ms with σ ≈ 0.3 ms in 2 of 5 12-s seeds. A second run
    that calls every applied refinement uncertain must say so, with σ's parts."""
    d, _ = virtual_trial(tmp_path, "M02", 5, 6)
    code, out, err = run_cli(["postproc", str(d), "--calibration", str(tmp_path / "calibration.yaml"), "--json"])
    assert code == 0, err
    rep = json.loads(out)
    assert rep["refinement"]["applied"], rep["refinement"]
    a = _alignment_ms(d, rep)
    assert abs(a) < 1.5, (a, rep["refinement"])
    assert abs(a) < 4 * rep["refinement"]["sigma_ms"] + 0.3, (a, rep["refinement"])
    ref = rep["refinement"]
    assert len(ref["halves_ms"]) == 2 and np.isfinite(ref["depth_only_ms"]) and ref["markers"] > 10, ref
    assert ref["sigma_ms"] >= ref["sigma_boot_ms"], ref  # σ includes the bootstrap part
    assert not any("uncertain" in w for w in rep["warnings"]) or ref["sigma_ms"] > 2.0

    from postproc.groundtruth import Options, run

    rep2 = run(
        d, Options(calibration=tmp_path / "calibration.yaml", force=True, progress=False, refine_warn_sigma_ms=0.0)
    )
    assert rep2["refinement"]["applied"]
    w = [x for x in rep2["warnings"] if "uncertain" in x]
    assert len(w) == 1 and "bootstrap" in w[0] and "halves" in w[0] and "capture.mcap" in w[0], rep2["warnings"]


def test_phantoms_removed_and_outputs(vtrial: tuple[Path, dict]) -> None:
    d, rep = vtrial
    truth = json.loads((d / "truth" / "truth.json").read_text())
    ph = {i["column"] for i in truth["mocap_injections"] if i["kind"] == "phantom"}
    assert ph <= set(rep["phantom_columns"])
    assert rep["cleaning"]["rejected_percent"] < 1.0
    assert (d / "report" / "marker_availability.png").exists() and (d / "subject.yaml").exists()


def test_subject_model_against_truth(vtrial: tuple[Path, dict]) -> None:
    """Bone lengths vs the true joints; depth suppression vs the true limb radii of the subject."""
    import yaml

    from postproc.markerset import BONES

    d, _ = vtrial
    truth = json.loads((d / "truth" / "truth.json").read_text())
    subj = yaml.safe_load((d / "subject.yaml").read_text())
    kt = np.load(d / "truth" / "kinect_joints.npz")
    J = kt["joints_world_mm"][kt["in_trial"]]
    I = {n: i for i, n in enumerate(truth["joint_order"])}
    P = 0.5 * (J[:, I["RH"]] + J[:, I["LH"]])
    for a, b in BONES:
        pa = P if a == "P" else J[:, I[a]]
        L = float(np.median(np.linalg.norm(pa - J[:, I[b]], axis=1)))
        assert abs(subj["bones"][f"{a}-{b}"]["length"] - L) < 1.0, (a, b)
    s = truth["subject"]
    radius = {
        "H": s["head_y"],
        "RS": s["shoulder_r"],
        "RE": s["elbow_r"],
        "RW": s["wrist_r"],
        "RH": s["pelvis_y"],
        "RK": s["knee_r"],
        "RA": s["ankle_r"],
    }
    for j, r in radius.items():
        for jj in {j, "L" + j[1:] if j[0] == "R" else j}:
            assert abs(subj["depth_suppression"][jj]["value"] - 1000.0 * r) < 1.0, jj
