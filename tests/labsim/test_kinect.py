"""Kinect v1 depth model: shadow side and width, z² quantisation and noise, ranges, IR-dark loss, registration window."""

import numpy as np
import pytest

from labsim import kinect
from labsim.errors import LabsimError
from labsim.optics import Optics

O = Optics()
RAYS = O.rays()
H, W = 480, 640


def _scene(z_bg=3.0, z_fg=None, box=(200, 300, 280, 360), ir_fg=1.0):
    z = np.full((H, W), z_bg, np.float32)
    mat = np.zeros((H, W), np.int16)
    nrm = np.zeros((H, W, 3), np.float32)
    nrm[..., 2] = -1
    if z_fg is not None:
        v0, v1, u0, u1 = box
        z[v0:v1, u0:u1] = z_fg
        mat[v0:v1, u0:u1] = 1
    ir = np.array([1.0, ir_fg])
    return z, mat, nrm, ir


def test_projector_shadow_left_of_foreground():
    m = kinect.KinectModel(edge_hole=0.0, edge_fatten=0.0, sigma_disp=0.0, sigma_disp_field=0.0, shadow_grow_p=0.0)
    z, mat, nrm, ir = _scene(3.5, 1.5)
    d = kinect.depth_artifacts(z, mat, nrm, RAYS, ir, m, np.random.default_rng(0))
    row = d[250]
    left = np.count_nonzero(row[240:280] == 0)
    right = np.count_nonzero(row[360:400] == 0)
    expected = O.fx * m.projector_x_m * (1 / 1.5 - 1 / 3.5)  # ≈ 10 px
    assert abs(left - expected) <= 2.0
    expected_r = O.fx * abs(m.ir_camera_x_m) * (1 / 1.5 - 1 / 3.5)
    assert abs(right - expected_r) <= 2.0 and right < left


def test_shadow_grows_by_correlation_window():
    base = dict(edge_hole=0.0, edge_fatten=0.0, sigma_disp=0.0, sigma_disp_field=0.0)
    z, mat, nrm, ir = _scene(3.5, 1.5)
    n = []
    for p in (0.0, 0.6):
        d = kinect.depth_artifacts(
            z, mat, nrm, RAYS, ir, kinect.KinectModel(shadow_grow_p=p, **base), np.random.default_rng(0)
        )
        n.append(np.count_nonzero(d[200:300, 230:280] == 0) / 100)
    assert 0.6 < n[1] - n[0] < 0.6 * 4 * 2  # at most shadow_grow_px px more on each side of the shadow


def test_independent_shadow_scan_slow_path():
    """shadow_scan vs a brute-force check of every pixel against every nearer pixel of its row."""
    rng = np.random.default_rng(2)
    z = (1.0 + 3 * rng.random((4, 60))).astype(np.float32)
    x = np.tile(np.linspace(-0.3, 0.3, 60), (4, 1))
    b = 0.05
    fast = kinect.shadow_scan(z, x, b)
    slow = np.zeros_like(fast)
    for v in range(4):
        xp = x[v] - b / z[v]
        for u in range(60):
            # hidden if some pixel to its right (towards the viewpoint) maps at or left of it
            slow[v, u] = np.any(xp[u + 1 :] <= xp[u])
    assert np.array_equal(fast, slow)


def test_quantisation_step_grows_with_z_squared():
    m = kinect.KinectModel(sigma_disp=0.0, sigma_disp_field=0.0)
    for zt in (1.0, 2.0, 3.0, 4.0):
        zs = np.linspace(zt - 0.2, zt + 0.2, W, dtype=np.float32)
        z = np.tile(zs, (H, 1))
        mat = np.zeros((H, W), np.int16)
        nrm = np.zeros((H, W, 3), np.float32)
        nrm[..., 2] = -1
        d = kinect.depth_artifacts(z, mat, nrm, RAYS, np.array([1.0]), m, np.random.default_rng(0))
        vals = np.unique(d[d > 0])
        step = np.median(np.diff(vals))
        assert step == pytest.approx(zt**2 * m.disp_step / m.fb * 1000, rel=0.15)  # 2.9 mm at 1 m, 46 mm at 4 m


def test_noise_grows_with_z_squared():
    """Noise is constant in disparity, so the depth error grows ∝ z² (Khoshelham & Elberink 2012)."""
    m = kinect.KinectModel(sigma_disp=0.08)
    zstd, dstd = [], []
    for zt in (1.0, 3.0):
        z, mat, nrm, ir = _scene(zt)
        fr = np.stack(
            [
                kinect.depth_artifacts(z, mat, nrm, RAYS, ir, m, np.random.default_rng(i))[200:280, 250:350]
                for i in range(10)
            ]
        ).astype(float)
        ok = (fr > 0).all(axis=0)
        zstd.append(np.sqrt(np.mean(fr.var(axis=0)[ok])))
        dstd.append(np.sqrt(np.mean((m.fb / (fr / 1000.0)).var(axis=0)[ok])))
    assert 0.7 < dstd[1] / dstd[0] < 1.4
    assert 6.0 < zstd[1] / zstd[0] < 12.0  # (3/1)² = 9


def test_range_window_and_ir_dark():
    m = kinect.KinectModel()
    z, mat, nrm, ir = _scene(5.2, 0.4, box=(100, 200, 100, 200))
    d = kinect.depth_artifacts(z, mat, nrm, RAYS, ir, m, np.random.default_rng(0))
    assert (d == 0).all()  # beyond 4.5 m and nearer than 0.5 m
    z, mat, nrm, ir = _scene(2.5, 2.0, box=(150, 300, 150, 300), ir_fg=0.02)
    d = kinect.depth_artifacts(z, mat, nrm, RAYS, ir, m, np.random.default_rng(0))
    assert (d[160:290, 160:290] == 0).mean() > 0.9  # IR-black surface: no depth
    assert (d[100:140, 400:500] > 0).mean() > 0.95
    u0, u1, v0, v1 = m.registration_window
    assert (d[:v0] == 0).all() and (d[:, :u0] == 0).all() and (d[:, u1 + 1 :] == 0).all()


def test_bad_model():
    with pytest.raises(LabsimError, match="far_m"):
        kinect.KinectModel(near_m=5.0)
    with pytest.raises(LabsimError, match="fps"):
        kinect.KinectModel(fps=-30)
    with pytest.raises(LabsimError, match="fps"):
        kinect.KinectClock(fps=0)


def _flat(zt=3.0):
    z = np.full((H, W), zt, np.float32)
    mat = np.zeros((H, W), np.int16)
    nrm = np.zeros((H, W, 3), np.float32)
    nrm[..., 2] = -1
    return z, mat, nrm, np.array([1.0])


@pytest.mark.parametrize("p", [kinect.KinectModel().outlier_p, 0.02])
def test_matching_outliers_share_and_size(p):
    """Matching outliers: a share outlier_p of the pixels (blocks of outlier_cell² px, binomial over blocks) is off
    by exactly ±outlier_steps disparity quanta — depth fb/(d ± k·step) against fb/d — with either sign equally."""
    base = dict(sigma_disp=0.0, sigma_disp_field=0.0, edge_fatten=0.0, edge_hole=0.0)
    m0, m = kinect.KinectModel(outlier_p=0.0, **base), kinect.KinectModel(outlier_p=p, **base)
    z, mat, nrm, ir = _flat(3.0)
    u0, u1, v0, v1 = m.registration_window
    n_px, diff, far = 0, 0, 0
    dq = np.floor(m.fb / 3.0 / m.disp_step + 0.5) * m.disp_step
    k = m.outlier_steps * m.disp_step
    z_far, z_near = np.floor(m.fb / (dq - k) * 1000 + 0.5), np.floor(m.fb / (dq + k) * 1000 + 0.5)
    for seed in range(4):
        d0 = kinect.depth_artifacts(z, mat, nrm, RAYS, ir, m0, np.random.default_rng(seed))[v0 : v1 + 1, u0 : u1 + 1]
        d1 = kinect.depth_artifacts(z, mat, nrm, RAYS, ir, m, np.random.default_rng(seed))[v0 : v1 + 1, u0 : u1 + 1]
        assert (d0 > 0).all() and (d1 > 0).all()
        ch = d1 != d0
        assert np.isin(d1[ch], [z_far, z_near]).all()  # exactly ±k quanta, nothing else
        n_px, diff, far = n_px + d0.size, diff + ch.sum(), far + (d1[ch] == z_far).sum()
    n_blocks = n_px / m.outlier_cell**2
    sd = np.sqrt(p * (1 - p) / n_blocks)
    assert abs(diff / n_px - p) < 4 * sd
    n_out = max(diff / m.outlier_cell**2, 1)
    assert abs(far / max(diff, 1) - 0.5) < 4 * np.sqrt(0.25 / n_out)


def test_outliers_do_not_shift_the_frame_stream():
    """The outliers come from a jumped copy of the frame's rng: the caller's stream (colour noise, timestamps
    drawn after the depth) is where it would be without them, and outlier_p = 0 is the model without outliers."""
    z, mat, nrm, ir = _flat(2.0)
    after = []
    for p in (0.0, 0.3):
        rng = np.random.default_rng(5)
        kinect.depth_artifacts(z, mat, nrm, RAYS, ir, kinect.KinectModel(outlier_p=p), rng)
        after.append(rng.random(4))
    assert np.array_equal(after[0], after[1])


def test_bad_outlier_model():
    with pytest.raises(LabsimError, match="outlier_p"):
        kinect.KinectModel(outlier_p=1.5)
    with pytest.raises(LabsimError, match="outlier_cell"):
        kinect.KinectModel(outlier_cell=0)


def _two_boxes(gap_px, z_left=2.8, z_right=2.8, z_bg=3.5):
    z, mat, nrm, ir = _scene(z_bg)
    z[200:300, 250:300] = z_left
    z[200:300, 300 + gap_px : 350 + gap_px] = z_right
    mat[200:300, 250:300] = 1
    mat[200:300, 300 + gap_px : 350 + gap_px] = 1
    return z, mat, nrm, np.array([1.0, 1.0])


def test_narrow_gaps_take_the_near_depth():
    """A gap of ≤ gap_fill_px between two near surfaces at similar depth is filled with their depth and material
    (an arm against the torso); a wider gap, or sides far apart in depth, keep the background."""
    m = kinect.KinectModel()
    z, mat, nrm, _ = _two_boxes(4)
    z2, m2, _n2 = kinect.fill_gaps(z, mat, nrm, m)
    assert np.allclose(z2[250, 300:304], 2.8) and (m2[250, 300:304] == 1).all()
    assert np.array_equal(z, _two_boxes(4)[0])  # the input is not modified
    for gap, zr in ((m.gap_fill_px + 4, 2.8), (4, 2.0)):
        z, mat, nrm, _ = _two_boxes(gap, z_right=zr)
        z2, _m2, _ = kinect.fill_gaps(z, mat, nrm, m)
        assert np.allclose(z2[250, 300 : 300 + gap], 3.5), (gap, zr)
    z, mat, nrm, _ = _two_boxes(4, z_right=2.9)  # sides 10 cm apart: interpolated between them
    z2, _m2, _ = kinect.fill_gaps(z, mat, nrm, m)
    assert np.all(np.diff(z2[250, 299:305]) > 0) and 2.8 < z2[250, 302] < 2.9
    z, mat, nrm, ir = _two_boxes(4)  # through the whole depth model: the gap has the boxes' depth
    quiet = dict(sigma_disp=0.0, sigma_disp_field=0.0, outlier_p=0.0, shadow_grow_p=0.0, edge_hole=0.0, edge_fatten=0.0)
    d = kinect.depth_artifacts(z, mat, nrm, RAYS, ir, kinect.KinectModel(**quiet), np.random.default_rng(0))
    assert (np.abs(d[220:280, 300:304].astype(int) - 2800) < 40).all()
    d0 = kinect.depth_artifacts(
        z, mat, nrm, RAYS, ir, kinect.KinectModel(gap_fill_px=0, **quiet), np.random.default_rng(0)
    )
    g0 = d0[220:280, 300:304]
    assert ((g0 == 0) | (g0 > 3000)).all() and (g0 > 3000).any()  # without the fill: background or shadow


def test_bad_gap_fill_model():
    with pytest.raises(LabsimError, match="gap_fill_px"):
        kinect.KinectModel(gap_fill_px=-1)
    with pytest.raises(LabsimError, match="gap_fill_px"):
        kinect.KinectModel(gap_fill_px=2.5)
