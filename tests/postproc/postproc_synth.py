"""Small synthetic generators for postproc tests (not the virtual lab): a moving rigid/articulated
marker cloud, a clock with one-sided latency, and a toy depth renderer of spheres.

Everything is seeded through an injected ``rng``.
"""

from __future__ import annotations

import numpy as np

from postproc.markerset import JOINTS, THESIS26


def rot(axis: str, a: float | np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# rest-pose joint centres (mm, world: x left->right of the subject, y backwards, z up) and limb radii
REST = {
    "H": (0, 0, 1650),
    "RS": (-190, 0, 1450),
    "LS": (190, 0, 1450),
    "RE": (-200, 0, 1150),
    "LE": (200, 0, 1150),
    "RW": (-210, 0, 900),
    "LW": (210, 0, 900),
    "RH": (-100, 0, 950),
    "LH": (100, 0, 950),
    "RK": (-110, 0, 500),
    "LK": (110, 0, 500),
    "RA": (-110, 0, 80),
    "LA": (110, 0, 80),
}
RADIUS = {
    "H": 95,
    "RS": 60,
    "LS": 60,
    "RE": 40,
    "LE": 40,
    "RW": 30,
    "LW": 30,
    "RH": 80,
    "LH": 80,
    "RK": 50,
    "LK": 50,
    "RA": 35,
    "LA": 35,
}
MARKER_R = 7.0


def body_motion(
    n: int, rate_hz: float, rng: np.random.Generator, amp_mm: float = 250.0, sway: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Joint centres (n, 13, 3) mm (JOINTS without N) and the 26 thesis markers (n, 26, 3) mm.

    Each joint swings smoothly (sum of sinusoids, a few rad/s) around its rest place plus a
    common sway of the body; each joint's two markers sit on opposite sides of the joint
    at radius + marker radius, front/back (x-axis for medial/lateral joints).
    """
    t = np.arange(n) / rate_hz
    names = [j for j in JOINTS if j != "N"]
    J = np.zeros((n, len(names), 3))
    sw = np.stack([80 * np.sin(0.7 * t + 0.3), 60 * np.sin(0.5 * t), 20 * np.sin(0.9 * t)], axis=1) * float(sway)
    for i, j in enumerate(names):
        base = np.array(REST[j], dtype=float)
        limb = 1.0 if j[-1] in "EWKA" else 0.3
        f = rng.uniform(0.6, 2.0, size=3) * 2 * np.pi / 2.0
        ph = rng.uniform(0, 2 * np.pi, size=3)
        J[:, i] = base + sw + limb * amp_mm * 0.5 * np.sin(f * t[:, None] + ph)
    M = np.zeros((n, 26, 3))
    pairs = THESIS26.pairs()
    order = list(THESIS26.markers)
    for i, j in enumerate(names):
        a, b = pairs[j]
        r = RADIUS[j] + MARKER_R
        d = np.array([0, -1.0, 0]) if j in ("H", "RS", "LS", "RH", "LH") else np.array([1.0, 0, 0])
        M[:, order.index(a)] = J[:, i] + r * d
        M[:, order.index(b)] = J[:, i] - r * d
    return J, M


def with_neck(J13: np.ndarray) -> np.ndarray:
    """(n, 14, 3) in JOINTS order from (n, 13, 3) (N = mid-point of the shoulders)."""
    names = [j for j in JOINTS if j != "N"]
    out = np.zeros((J13.shape[0], 14, 3))
    for i, j in enumerate(names):
        out[:, JOINTS.index(j)] = J13[:, i]
    out[:, 1] = 0.5 * (out[:, JOINTS.index("RS")] + out[:, JOINTS.index("LS")])
    return out


def render_spheres(
    centres_cam: np.ndarray,
    radii: np.ndarray,
    K: np.ndarray,
    H: int = 480,
    W: int = 640,
    wall_mm: float = 3500.0,
    step: int = 1,
) -> np.ndarray:
    """Toy depth image (H, W) uint16 mm of spheres in front of a wall; z-buffered, exact ray-sphere depth
    (``step`` is accepted for compatibility and ignored)."""
    depth = np.full((H, W), wall_mm)
    for c, r in zip(centres_cam, radii):
        if not np.isfinite(c).all() or c[2] <= r:
            continue
        uc, vc = K[0, 0] * c[0] / c[2] + K[0, 2], K[1, 1] * c[1] / c[2] + K[1, 2]
        rp = K[0, 0] * r / (c[2] - r) + 2
        u0, u1 = max(0, int(uc - rp)), min(W, int(uc + rp) + 1)
        v0, v1 = max(0, int(vc - rp)), min(H, int(vc + rp) + 1)
        if u0 >= u1 or v0 >= v1:
            continue
        v, u = np.mgrid[v0:v1, u0:u1]
        ray = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(u.shape)], axis=-1)
        rr = (ray * ray).sum(-1)
        b = (ray * c).sum(-1)
        disc = b * b - rr * ((c * c).sum() - r * r)
        hit = disc >= 0
        sdep = (b - np.sqrt(np.where(hit, disc, 0))) / rr
        sub = depth[v0:v1, u0:u1]
        m = hit & (sdep > 0) & (sdep < sub)
        sub[m] = sdep[m]
    return np.round(depth).astype(np.uint16)


# ------------------------------------------------------------------ a whole synthetic session

K_CAM = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])


def camera_pose() -> tuple[np.ndarray, np.ndarray]:
    """T_world_camera (R, t mm): camera 3 m in front of the subject (world -y), looking along +y."""
    # camera axes in world: x_cam = +x_world, y_cam = -z_world (down), z_cam = +y_world (forward)
    R = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    R = R @ rot("x", 0.05)  # slight tilt
    t = np.array([0.0, -3000.0, 1000.0])
    return R, t


def write_calibration(path, R: np.ndarray, t: np.ndarray, board_id: str = "board-A", date: str = "2026-12-12") -> None:
    import yaml

    doc = {
        "kinlab_calibration": 1,
        "image_width": 640,
        "image_height": 480,
        "camera_matrix": {"rows": 3, "cols": 3, "data": K_CAM.ravel().tolist()},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5},
        "T_world_camera": {"matrix": np.vstack([np.hstack([R, t[:, None]]), [[0, 0, 0, 1]]]).tolist()},
        "board_id": board_id,
        "date": date,
    }
    path.write_text(yaml.safe_dump(doc))


def make_session(
    out_dir,
    rng: np.random.Generator,
    duration_s: float = 6.0,
    mocap_rate: float = 200.0,
    kinect_fps: float = 30.0,
    min_latency_ms: float = 1.5,
    drift_ppm: float = 30.0,
    mocap_start_s: float = 0.3,
    mocap_extra_s: float = 1.0,
    sync: bool = True,
    board_id: str = "board-A",
    ext: str = "c3d",
    step: int = 2,
    static: bool = False,
    device_serial: str | None = None,
) -> dict:
    """Write capture.mcap + mocap.<ext> + calibration.yaml into ``out_dir``; return the truth (dict).

    MOCAP frame n (first frame 1) is exposed at host time
    ``t0 + mocap_start + (n - 1) / rate / (1 + drift)``; the link reports it after
    ``min_latency + Exp(1 ms)``. Kinect frames are captured at ``t0 + k / fps`` (stamps exact).
    Depth frames show the 13 joint spheres (radius = marker pair half-distance minus the
    marker radius) in front of a wall.
    """
    from capture.records import SyncEvent
    from capture.sessionwriter import SessionWriter
    from postproc.markers import MarkerData
    from postproc.mocapfile import write_mocap

    t0 = 1_000_000_000_000
    n_m = int((duration_s + mocap_extra_s) * mocap_rate)
    J13, M = body_motion(n_m, mocap_rate, rng, amp_mm=0.0 if static else 250.0, sway=not static)
    slope = 1.0 / (1.0 + drift_ppm * 1e-6)
    frames = np.arange(1, n_m + 1)
    host_true = t0 + mocap_start_s * 1e9 + (frames - 1) / mocap_rate * 1e9 * slope
    R, t = camera_pose()
    out_dir.mkdir(parents=True, exist_ok=True)
    write_calibration(out_dir / "calibration.yaml", R, t, board_id=board_id)
    Mn = M + rng.normal(0, 0.3, size=M.shape)
    write_mocap(MarkerData(Mn, THESIS26.markers, mocap_rate, 1), out_dir / f"mocap.{ext}")
    n_k = int(duration_s * kinect_fps)
    k_true = t0 + (np.arange(n_k) / kinect_fps * 1e9).astype(np.int64) + int(0.5e9)
    names = [j for j in JOINTS if j != "N"]
    radii = np.array([RADIUS[j] for j in names], dtype=float)
    with SessionWriter(out_dir / "capture.mcap", compression="zstd", fsync=False) as w:
        w.add_metadata(
            "session",
            {
                "subject": "SYN",
                "motion": "M01",
                "trial": 1,
                "board_id": "board-A",
                "started_at": "2026-12-12T07:00:00Z",
                **({"device_serial": device_serial, "host": "syn-host"} if device_serial else {}),
            },
        )
        if sync:
            w.write_sync_event(SyncEvent("trigger", int(t0), -1, -1, "START sent"))
            lat = min_latency_ms * 1e6 + rng.exponential(1e6, size=n_m)
            for f, h in zip(frames, host_true + lat):
                w.write_sync_event(SyncEvent("frame", int(h), int(f), -1, ""))
        for k in range(n_k):
            ts = int(k_true[k])
            fi = (ts - t0 - mocap_start_s * 1e9) / (1e9 * slope) * mocap_rate  # fractional sample index
            i = int(np.floor(fi))
            if 0 <= i < n_m - 1:
                u = fi - i
                Jw = J13[i] * (1 - u) + J13[i + 1] * u
                Jc = (Jw - t) @ R
                depth = render_spheres(Jc, radii, K_CAM, step=1)
            else:
                depth = np.full((480, 640), 3500, dtype=np.uint16)
            w.write_image(
                "/kinect/depth/image_raw", depth, encoding="16UC1", stamp_ns=ts, log_time_ns=ts + 20_000_000, sequence=k
            )
            # the frame stamps: receive time = stamp (no transfer latency in this synthetic world, where the
            # stamps are the exposure times); postproc re-stamps the frames from these (postproc/latency.py)
            w.write_frame_stamp(
                stream="depth",
                frame_index=k,
                device_timestamp_us=int(round((ts - t0) / 1000)),
                stamp_ns=ts,
                host_receive_ns=ts,
            )
    return {
        "t0": t0,
        "mocap_start_s": mocap_start_s,
        "slope": slope,
        "drift_ppm": drift_ppm,
        "rate": mocap_rate,
        "host_true": host_true,
        "joints13_world": J13,
        "kinect_stamps": k_true,
        "R": R,
        "t": t,
        "min_latency_ms": min_latency_ms,
    }


def true_joints_at(truth: dict, stamps: np.ndarray) -> np.ndarray:
    """(F, 14, 3) true joints (camera mm) at Kinect stamps, from the generator's own smooth motion."""
    J = with_neck(truth["joints13_world"])
    fi = (stamps - truth["t0"] - truth["mocap_start_s"] * 1e9) / (1e9 * truth["slope"]) * truth["rate"]
    i = np.clip(np.floor(fi).astype(int), 0, J.shape[0] - 2)
    u = (fi - i)[:, None, None]
    Jw = J[i] * (1 - u) + J[i + 1] * u
    return (Jw - truth["t"]) @ truth["R"]
