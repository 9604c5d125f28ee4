"""Calibration scenes of the virtual lab: the board waved before the Kinect, or set at K placements in the MOCAP volume.

Thesis §6.4.1: the colour intrinsics are calibrated from chessboard views; then
the board carrying reflective markers is placed in the MOCAP volume where the
Kinect sees it, and the MOCAP system records the (unlabelled) markers.

API
---
``CalibrationWorld(kind='intrinsics'|'extrinsics', seed=0, placements=4, board=Board(), optics=Optics(),
T_world_camera=DEFAULT_T_WORLD_CAMERA, **options)``

``.kinect_frames()``
    iterator of :class:`KinectFrame` (frame_index, device_timestamp_us, host_time_ns,
    depth (480, 640) uint16 mm — a plane render of the board, 0 where no board —, rgb (480, 640, 3)
    uint8, phase: ``"wave"`` / ``"hold-03"`` (intrinsics), ``"placement-02"`` / ``"moving"`` (extrinsics),
    placement: index or -1). Rendering is deterministic per (seed, frame).
``.write_mocap(path, fmt='trc'|'c3d')``
    the MOCAP system's export of the run at ``mocap_rate_hz`` (200 Hz), as a static
    object is reported: unlabelled columns ``U001…`` in random order, a new set of
    trajectories each time the board is carried to a new placement, sub-mm noise
    (labsim.mocapsys), one persistent phantom (a reflection near the board), random
    short ghosts and flickers, and at some placements one marker missing.
``.write_truth(dir)``
    ``dir/calibration_truth.json``: true intrinsics, T_world_camera, the board,
    per placement T_world_board / T_camera_board and its Kinect/MOCAP frame ranges,
    per frame its placement, and what each MOCAP column really is.
``.write_board_yaml(path)``
    the board file ``kinlab calibrate`` reads.
``.board_pose_camera(frame_index) -> RigidTransform`` (T_camera_board, mm), ``.n_frames``,
``.keys`` (T_camera_board of each key pose / placement), ``.render(i) -> (rgb, depth)``.

Options (keyword): ``fps`` 30, ``mocap_rate_hz`` 200, ``views`` 24 / ``hold_frames`` 3 /
``move_frames`` 4 / ``max_tilt_deg`` 40 (intrinsics), ``hold_s`` 0.5 / ``move_s`` 0.6
(extrinsics), ``read_noise`` 2 grey levels, ``exposure_ms`` 20 (motion blur),
``mocap_noise_mm`` 0.3, ``phantom`` True, ``missing_prob`` 0.35 (one marker missing at a
placement, never the asymmetric one), ``missing_markers`` {placement: [names]} (overrides),
``placement_poses`` [T_world_board, …] (overrides the random placements).

The intrinsics run is "waved": the operator holds the board still for
``hold_frames`` at each of ``views`` key poses spread over the image (corners
included) and tilted up to ``max_tilt_deg``, and moves between them in
``move_frames`` (those frames are motion-blurred). The extrinsics run holds the
board still for ``hold_s`` at each of ``placements`` poses 1.4–2.8 m from the
camera, carried between them in ``move_s``.

Image model: the printed board (labsim.board albedo) intersected per ray with the
true distorted camera (2 × 2 supersampling), markers as shaded spheres, a textured
wall behind, exposure gain varying per frame, optical blur, motion blur along the
board's image motion, Gaussian read noise, 8-bit quantisation.

Parts: the board's poses and timeline are :mod:`labsim.boardposes`, the images
:mod:`labsim.boardrender`, the MOCAP export :mod:`labsim.boardmocap`; this module
holds the run together with its clocks (as a trial's) and its truth.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from labsim import kinectrig
from labsim.board import Board
from labsim.boardmocap import board_export, segment_of_mocap
from labsim.boardposes import build_timeline, placement_pose, wave_pose
from labsim.boardrender import BoardRenderer
from labsim.errors import LabsimError
from labsim.kinect import DEFAULT_DEVICE_SERIAL, DEFAULT_HOST, KinectClock
from labsim.mocapclock import MocapClock
from labsim.mocapsys import MocapNoiseModel
from labsim.optics import DEFAULT_T_WORLD_CAMERA, Optics, RigidTransform


@dataclass(frozen=True, eq=False)
class KinectFrame(kinectrig.KinectFrame):
    """One rendered Kinect frame of a calibration run: the rig's frame plus its board placement (-1 = none)."""

    placement: int = -1


class CalibrationWorld:
    """A calibration run of the virtual lab (see module docstring for the API)."""

    HOST_EPOCH_NS = 1_765_500_000_000_000_000

    def __init__(
        self,
        kind: str = "extrinsics",
        seed: int = 0,
        placements: int = 4,
        board: Board | None = None,
        optics: Optics | None = None,
        T_world_camera: RigidTransform | None = None,
        *,
        fps: float = 30.0,
        mocap_rate_hz: float = 200.0,
        views: int = 24,
        hold_frames: int = 3,
        move_frames: int = 4,
        hold_s: float = 0.5,
        move_s: float = 0.6,
        max_tilt_deg: float = 40.0,
        read_noise: float = 2.0,
        exposure_ms: float = 20.0,
        mocap_noise_mm: float = 0.3,
        phantom: bool = True,
        missing_prob: float = 0.35,
        missing_markers: dict | None = None,
        placement_poses: list[RigidTransform] | None = None,
        gesture_s: float = 4.0,
        device_serial: str = DEFAULT_DEVICE_SERIAL,
        host: str = DEFAULT_HOST,
    ) -> None:
        if kind not in ("intrinsics", "extrinsics", "gesture"):
            raise LabsimError(f"calibscene: kind must be 'intrinsics', 'extrinsics' or 'gesture', got {kind!r}")
        if kind == "gesture" and not (math.isfinite(gesture_s) and 1.0 <= gesture_s <= 60.0):
            raise LabsimError(f"calibscene: gesture_s must be within [1, 60] s, got {gesture_s}")
        if kind == "extrinsics" and placements < 1 and placement_poses is None:
            raise LabsimError(f"calibscene: placements must be >= 1, got {placements}")
        self.kind = kind
        self.seed = int(seed)
        self.board = board or Board()
        self.optics = optics or Optics()
        self.T_world_camera = T_world_camera or DEFAULT_T_WORLD_CAMERA
        self.fps = float(fps)
        self.mocap_rate_hz = float(mocap_rate_hz)
        self.read_noise = float(read_noise)
        self.exposure_s = exposure_ms / 1000.0
        self.noise_model = MocapNoiseModel(
            noise_mm=mocap_noise_mm,
            flicker_rate_hz=0.02,
            phantom_rate_hz=0.1,
            phantom_mean_frames=60.0,
            swap_rate_per_min=0.0,
        )
        self.phantom = phantom
        self.missing_prob = missing_prob
        self.missing_markers = missing_markers  # {placement: [marker names]} overrides the random choice
        self._rng = np.random.default_rng([self.seed, 4242])
        # clocks: the Kinect's drift and stamp latency belong to the device on this host (labsim.kinect),
        # the MOCAP clock starts when the recorder triggers it (labsim.mocapclock), as in a trial
        self.device_serial, self.host = str(device_serial), str(host)
        rc = np.random.default_rng([self.seed, 9090])
        self.kinect_clock = KinectClock.random(rc, fps=self.fps, device_serial=self.device_serial, host=self.host)
        self.mocap_clock = MocapClock.random(rc, rate_hz=self.mocap_rate_hz)
        self.host_start_ns = self.HOST_EPOCH_NS + int(rc.integers(0, 10**9))
        self.trigger_ns: int | None = None
        o, b, rng, Twc = self.optics, self.board, self._rng, self.T_world_camera
        if kind == "gesture":
            # the board swept continuously before the camera (no hold): a sync gesture
            move = max(2, round(0.45 * fps))
            n_keys = max(2, int(math.ceil(gesture_s * fps / (move + 1))) + 1)
            keys = [placement_pose(rng, o, b, Twc, i, n_keys) for i in range(n_keys)]
            hold = 1
        elif kind == "intrinsics":
            keys = [wave_pose(rng, o, b, i, views, max_tilt_deg) for i in range(views)]
            hold, move = hold_frames, move_frames
        else:
            if placement_poses is not None:
                keys = [Twc.inverse().compose(p) for p in placement_poses]
            else:
                keys = [placement_pose(rng, o, b, Twc, i, placements) for i in range(placements)]
            hold, move = max(1, round(hold_s * fps)), max(1, round(move_s * fps))
        self.timeline = build_timeline(kind, keys, hold, move)
        self.keys = self.timeline.keys
        self._phase, self._place = self.timeline.phase, self.timeline.place
        self.renderer = BoardRenderer(self.board, self.optics, self.seed, self.read_noise, self.exposure_s, self.fps)

    # ------------------------------------------------------------------ board poses (labsim.boardposes)
    @property
    def n_frames(self) -> int:
        return self.timeline.n_frames

    def board_pose_camera(self, i: float) -> RigidTransform:
        """T_camera_board at (fractional) frame index i, linearly interpolated between frames."""
        return self.timeline.pose(i)

    # ------------------------------------------------------------------ images (labsim.boardrender)
    def render(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) uint16 mm) of frame i."""
        return self.renderer.render(i, self.timeline.pose)

    def kinect_exposure_ns(self) -> np.ndarray:
        """(n_frames,) true host exposure times (float ns) of the Kinect frames."""
        return self.kinect_clock.exposure_ns(self.host_start_ns, np.arange(self.n_frames))

    def kinect_frames(self) -> Iterator[KinectFrame]:
        """Every frame of the run, rendered on demand (see module docstring). Times as a trial's
        (labsim.kinectrig): device timestamp with jitter on the device's crystal, host receipt after the
        device/host latency plus its exponential jitter."""
        c = self.kinect_clock
        t_exp = self.kinect_exposure_ns()
        for i in range(self.n_frames):
            rgb, depth = self.render(i)
            r = np.random.default_rng([self.seed, 31, i])
            dev_us = c.device_offset_us + int(round(i * 1e6 / c.fps + r.normal(0.0, c.ts_jitter_us)))
            host = int(round(t_exp[i] + c.latency_min_ns + r.exponential(c.latency_extra_ns)))
            yield KinectFrame(i, dev_us, host, depth, rgb, self._phase[i], self._place[i])

    # ------------------------------------------------------------------ MOCAP clock (as labsim.world)
    def trigger(self, host_time_ns: int) -> None:
        """The recorder triggers the MOCAP system at this host time (once); without a trigger the MOCAP
        export starts with the first Kinect frame's exposure (older callers writing folders of images)."""
        if self.trigger_ns is not None:
            raise LabsimError("trigger: the MOCAP system was already triggered for this run")
        self.trigger_ns = int(host_time_ns)
        self.__dict__.pop("_mocap", None)

    def _stop_ns(self) -> float:
        return float(self.kinect_exposure_ns()[-1]) + 0.4e9

    def _mocap_frames(self) -> np.ndarray:
        if self.trigger_ns is None:
            n = int(math.floor((self.n_frames / self.fps) * self.mocap_rate_hz))
            return np.arange(n, dtype=np.int64) + 1
        return self.mocap_clock.frames_between(self.trigger_ns, self.trigger_ns, self._stop_ns())

    def mocap_host_ns(self) -> np.ndarray:
        """(T,) true host exposure times (float ns) of the exported MOCAP samples."""
        fr = self._mocap_frames()
        if self.trigger_ns is None:
            return self.host_start_ns + (fr - 1) / self.mocap_rate_hz * 1e9 / (1 + self.kinect_clock.drift_ppm * 1e-6)
        return self.mocap_clock.frame_host_ns(self.trigger_ns, fr)

    def mocap_link_events(self, t0_host_ns: int, t1_host_ns: int) -> list:
        """Sync-box reports received in [t0, t1) (labsim.mocapclock.LinkEvent), [] before the trigger."""
        from labsim import mocapclock

        if self.trigger_ns is None:
            return []
        ev = mocapclock.link_events(self.mocap_clock, self.trigger_ns, int(t0_host_ns), int(t1_host_ns))
        last = int(self._mocap_frames()[-1]) if len(self._mocap_frames()) else 0
        return [e for e in ev if e.kind == "trigger" or e.mocap_frame <= last]

    # ------------------------------------------------------------------ MOCAP
    @property
    def mocap_n_frames(self) -> int:
        return int(len(self._mocap_frames()))

    def mocap_frame_to_kinect(self, j: np.ndarray) -> np.ndarray:
        """Fractional Kinect frame index of MOCAP sample j (0-based sample of the export) on the true clocks."""
        h = self.mocap_host_ns()[np.asarray(j, int)]
        return (h - self.host_start_ns) * self.fps * (1 + self.kinect_clock.drift_ppm * 1e-6) / 1e9

    @cached_property
    def _mocap(self) -> dict:
        """Exported MOCAP data: names, xyz (T, C, 3), and per column what it is (truth; labsim.boardmocap)."""
        rng = np.random.default_rng([self.seed, 555])
        kin = self.mocap_frame_to_kinect(np.arange(self.mocap_n_frames))
        tl = self.timeline
        seg = segment_of_mocap(self.kind, len(tl.keys), tl.hold, tl.move, kin)
        return board_export(
            self.board,
            tl.keys,
            self.T_world_camera,
            tl.pose,
            kin,
            seg,
            self.noise_model,
            self.mocap_rate_hz,
            rng,
            phantom=self.phantom,
            missing_prob=self.missing_prob,
            missing_markers=self.missing_markers,
        )

    def write_mocap(self, path: str | Path, fmt: str = "trc") -> Path:
        """Write the MOCAP export (unlabelled columns U001…, mm, world frame)."""
        from labsim import mocapfiles

        m = self._mocap
        path = Path(path)
        if fmt == "trc":
            mocapfiles.write_trc(
                path, m["names"], m["xyz"], self.mocap_rate_hz, first_frame=int(self._mocap_frames()[0])
            )
        elif fmt == "c3d":
            mocapfiles.write_c3d(
                path, m["names"], m["xyz"], self.mocap_rate_hz, first_frame=int(self._mocap_frames()[0])
            )
        else:
            raise LabsimError(f"calibscene: fmt must be 'trc' or 'c3d', got {fmt!r}")
        return path

    def write_board_yaml(self, path: str | Path) -> Path:
        return self.board.write_yaml(path)

    def truth(self) -> dict:
        o = self.optics
        c = self.kinect_clock
        out = {
            "kind": self.kind,
            "seed": self.seed,
            "intrinsics": {
                "width": o.width,
                "height": o.height,
                "fx": o.fx,
                "fy": o.fy,
                "cx": o.cx,
                "cy": o.cy,
                "dist": list(o.dist),
            },
            "T_world_camera": self.T_world_camera.matrix().tolist(),
            "board": self.board.to_dict(),
            "fps": self.fps,
            "mocap_rate_hz": self.mocap_rate_hz,
            "frame_phase": self._phase,
            "frame_placement": self._place,
            "device_serial": self.device_serial,
            "host": self.host,
            "kinect_clock": {
                "fps": c.fps,
                "device_offset_us": c.device_offset_us,
                "drift_ppm": c.drift_ppm,
                "latency_min_ns": c.latency_min_ns,
                "latency_extra_mean_ns": c.latency_extra_ns,
                "host_start_ns": self.host_start_ns,
            },
            "kinect_exposure_host_ns": [int(round(x)) for x in self.kinect_exposure_ns()],
        }
        if self.trigger_ns is not None:
            mc = self.mocap_clock
            out["mocap_clock"] = {
                "trigger_host_ns": self.trigger_ns,
                "start_latency_ns": mc.start_latency_ns,
                "drift_ppm": mc.drift_ppm,
                "first_frame": mc.first_frame,
                "first_frame_host_ns": int(round(self.trigger_ns + mc.start_latency_ns)),
            }
        pl = []
        for k, T in enumerate(self.keys if self.kind != "gesture" else []):
            frames = [i for i, p in enumerate(self._phase) if p.endswith(f"-{k:02d}")]
            ent = {"T_camera_board": T.matrix().tolist(), "frames": [frames[0], frames[-1] + 1]}
            if self.kind == "extrinsics":
                ent["T_world_board"] = self.T_world_camera.compose(T).matrix().tolist()
                kin = self.mocap_frame_to_kinect(np.arange(self.mocap_n_frames))
                js = np.nonzero((kin >= frames[0]) & (kin <= frames[-1]))[0]
                ent["mocap_samples"] = [int(js[0]), int(js[-1]) + 1]
            pl.append(ent)
        out["placements"] = pl
        if self.kind == "extrinsics":
            m = self._mocap
            out["mocap_columns"] = m["what"]
            out["missing_markers"] = {str(k): v for k, v in m["missing"].items()}
            out["mocap_injections"] = m["injections"]
        return out

    def write_truth(self, directory: str | Path) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        p = d / "calibration_truth.json"
        p.write_text(json.dumps(self.truth(), indent=1))
        return p
