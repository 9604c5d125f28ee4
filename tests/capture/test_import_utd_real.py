"""``kinlab import utd-mhad`` on real UTD-MHAD sequences (../shared/data, never carried: no redistribution licence).

Handedness is checked against the data, not against the importer's own constants:
the moving arm of a right-hand wave must be the SDK's *right* arm, must come out labelled R,
and must lie on the image's left in the imported (non-mirrored) image — where a right arm of
a person facing the camera lies — which the moving depth pixels show independently of any
skeleton. That the person faces the camera is read from the SDK's feet (toes nearer the
camera than the ankles).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import run_cli

SDK_NAMES = (
    "head",
    "shoulder_center",
    "spine",
    "hip_center",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_foot",
)


@pytest.fixture(scope="module")
def utd_dir(shared_file):
    return shared_file("utd_mhad/a3_s1_t1_depth.mat").parent


def _read(session):
    from capture import topics
    from capture.sessionreader import SessionReader

    with SessionReader(session) as r:
        depth = np.stack([f.image for f in r.iter_frames("depth")])
        K = np.array(r.camera_info(topics.DEPTH_INFO).k).reshape(3, 3)
        meta = r.metadata
        stamps = r.frame_stamps("depth")
    with SessionReader(session, "groundtruth.mcap") as g:
        js = [m.msg for m in g.iter_messages([topics.GT_JOINTS])]
        raw = [m.msg for m in g.iter_messages([topics.GT_REFERENCE_RAW])]
        gmeta = g.metadata
    return depth, K, meta, stamps, js, raw, gmeta


def _xyz(msgs_):
    return np.stack([np.stack([m.x, m.y, m.z], 1) for m in msgs_])


@pytest.mark.parametrize("subject", [1, 2])
def test_right_hand_wave_is_labelled_R_and_lies_on_the_image_left(utd_dir, tmp_path, capsys, subject):
    out = tmp_path / "wave"
    code, _, err = run_cli(["import", "utd-mhad", utd_dir / f"a3_s{subject}_t1_depth.mat", "-o", out], capsys)
    assert code == 0, err
    depth, K, _meta, _st, js, raw, _g = _read(out)
    names = list(js[0].names)
    J = _xyz(js)  # (T, 14, 3) camera frame
    R = _xyz(raw)  # (T, 20, 3) camera frame, SDK names
    rn = list(raw[0].names)
    assert rn == list(SDK_NAMES)
    # the person faces the camera: the SDK's toes are nearer than its ankles
    for side in ("left", "right"):
        assert np.median(R[:, rn.index(f"{side}_foot"), 2] - R[:, rn.index(f"{side}_ankle"), 2]) < -0.01
    # only one arm moves, and it is the one labelled R
    travel = np.linalg.norm(np.nanmax(J, 0) - np.nanmin(J, 0), axis=1)
    assert names[int(np.argmax(travel))] == "RW"
    assert travel[names.index("RW")] > 0.5 and travel[names.index("LW")] < 0.2
    # projected with K, every joint lands on the person in the stored depth image
    uv = np.einsum("ij,tkj->tki", K, J)
    uv = uv[..., :2] / uv[..., 2:]
    u, v = np.round(uv[..., 0]).astype(int), np.round(uv[..., 1]).astype(int)
    T = depth.shape[0]
    hit = np.mean(
        [
            depth[t, max(v[t, k] - 2, 0) : v[t, k] + 3, max(u[t, k] - 2, 0) : u[t, k] + 3].any()
            for t in range(T)
            for k in range(14)
        ]
    )
    assert hit > 0.95
    # the right arm is on the image's left of the neck, the left arm on its right
    N = names.index("N")
    assert np.all(u[:, names.index("RS")] < u[:, N]) and np.all(u[:, names.index("LS")] > u[:, N])
    assert np.median(u[:, names.index("RW")]) < np.median(u[:, N]) < np.median(u[:, names.index("LW")])
    # independently of the skeleton: the pixels the moving arm sweeps lie on the image's left of the body
    fg = depth > 0
    body = np.median(np.nonzero(fg[0])[1])
    swept = (fg & ~fg[0][None]).sum(0)
    cols = np.nonzero(swept)[1]
    w = swept[swept > 0]
    assert w[cols < body - 15].sum() > 3 * w[cols > body + 15].sum()


def test_round_trip_depth_joints_metadata(utd_dir, tmp_path, capsys):
    import scipy.io

    from capture import topics

    src = utd_dir / "a1_s1_t1_depth.mat"
    out = tmp_path / "S1_A01_T1"
    code, _, err = run_cli(["import", "utd-mhad", src, "-o", out], capsys)
    assert code == 0, err
    d = scipy.io.loadmat(src)["d_depth"]
    s = scipy.io.loadmat(utd_dir / "a1_s1_t1_skeleton.mat")["d_skel"]
    depth, K, meta, stamps, js, raw, gmeta = _read(out)
    T = d.shape[2]
    assert depth.shape == (T, 240, 320) and depth.dtype == np.uint16
    # the stored image is the dataset's image flipped left-right, value for value
    assert np.array_equal(depth, np.moveaxis(d, 2, 0)[:, :, ::-1])
    sdk = np.moveaxis(s, 2, 0)
    cam = sdk * np.array([-1.0, -1.0, 1.0])
    np.testing.assert_array_equal(_xyz(raw), cam)
    J = _xyz(js)
    names = list(js[0].names)
    assert names == ["H", "N", "RS", "LS", "RE", "LE", "RW", "LW", "RH", "LH", "RK", "LK", "RA", "LA"]
    i = {n: SDK_NAMES.index(n) for n in SDK_NAMES}
    np.testing.assert_allclose(J[:, 1], 0.5 * (cam[:, i["left_shoulder"]] + cam[:, i["right_shoulder"]]))
    for k, sdkname in (
        ("H", "head"),
        ("RS", "right_shoulder"),
        ("LW", "left_wrist"),
        ("RH", "right_hip"),
        ("LA", "left_ankle"),
        ("RK", "right_knee"),
    ):
        np.testing.assert_array_equal(J[:, names.index(k)], cam[:, i[sdkname]])
    assert all(int(m.kinect_frame) == t for t, m in enumerate(js)) and all((np.asarray(m.flags) == 0).all() for m in js)
    # the SDK's own projection, mirrored: u_stored = 319 - u_sdk
    u_sdk = 160 + 285.63 * sdk[..., 0] / sdk[..., 2]
    uv = np.einsum("ij,tkj->tki", K, cam)
    np.testing.assert_allclose(uv[..., 0] / uv[..., 2], 319 - u_sdk, atol=1e-9)
    # 30 Hz stamps, metadata
    assert [x.frame_index for x in stamps] == list(range(T))
    np.testing.assert_allclose(np.diff([x.stamp_ns for x in stamps]), 1e9 / 30, atol=1)
    assert meta["session"]["subject"] == "S1" and meta["session"]["motion"] == "A01" and meta["session"]["trial"] == "1"
    assert meta["session"]["segmented"] == "true"
    p = meta["provenance"]
    assert p["dataset"] == "UTD-MHAD" and "a1_s1_t1_depth.mat" in p["source_files"]
    assert "research use only" in p["licence"] and "Chen, R. Jafari, N. Kehtarnavaz" in p["licence"]
    g = gmeta["groundtruth"]
    assert g["source"] == "kinect-sdk" and g["topic"] == topics.GT_JOINTS and g["count_missing"] == "0"
    assert json.loads(g["mapping"])["N"] == ["left_shoulder", "right_shoulder"]
    # kinlab info shows it
    code, txt, _ = run_cli(["info", out], capsys)
    assert code == 0 and f"{T} frames" in txt and "subject=S1" in txt and "import:utd-mhad" in txt
    assert "provenance: UTD-MHAD (a1_s1_t1_depth.mat a1_s1_t1_skeleton.mat); licence: research use only" in txt


def test_folder_becomes_a_dataset_of_named_sessions(utd_dir, tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    for stem in ("a1_s1_t1", "a1_s2_t1", "a3_s2_t1"):
        for kind in ("depth", "skeleton"):
            (src / f"{stem}_{kind}.mat").symlink_to(utd_dir / f"{stem}_{kind}.mat")
    out = tmp_path / "utd"
    code, _, err = run_cli(["import", "utd-mhad", src, "-o", out], capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["S1_A01_T1", "S2_A01_T1", "S2_A03_T1", "import.json"]
    for s in ("S1_A01_T1", "S2_A01_T1", "S2_A03_T1"):
        assert (out / s / "capture.mcap").is_file() and (out / s / "groundtruth.mcap").is_file()
    idx = json.loads((out / "import.json").read_text())
    assert [x["name"] for x in idx["sessions"]] == ["S1_A01_T1", "S2_A01_T1", "S2_A03_T1"]
    assert "3 sessions" in err and not list(tmp_path.glob(".utd*"))
