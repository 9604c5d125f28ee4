"""One simulated trial: a subject doing a motion in the lab, seen by the Kinect and the MOCAP system.

This is the API the capture adapter (capture/devices/sim.py) drives; it emits only what
the real hardware would emit (Kinect frames with device/host times, sync-box events,
the MOCAP vendor file) and writes the hidden truth on request.

Timeline (host clock, ns; all deterministic from ``seed``):
``background_seconds`` of empty-room frames, then the trial frames; the motion's time 0
is the exposure of the first trial frame, and it lasts ``seconds`` (default: the
motion's natural length). Before time 0 the subject is outside the volume (no
markers). The recorder calls ``trigger(host_ns)`` once; the MOCAP clock starts
``start_latency`` later and runs until ``stop(host_ns)`` or, by default, 0.4 s after the
last Kinect frame.

API
---
``TrialWorld(subject='S1'|Subject|'path.yaml', motion='M02'|'amc:SKEL.asf:MOTION.amc', trial=1, seed=0,
seconds=None, background_seconds=0.0, chair=None (auto: M20/M21), clutter=True,
mocap_rate_hz=200.0, markerset='thesis26', kinect_model=None, mocap_model=None,
optics=None, T_world_camera=None, device_serial=DEFAULT_DEVICE_SERIAL, host=DEFAULT_HOST)``
(the Kinect's crystal drift and its stamp latency on that host come from ``device_serial`` and
``host``, not from the seed: every trial of one device on one host shares them, as real hardware does;
``labsim.kinect.device_host_timing``)
``.device_serial``, ``.host``, ``.optics`` (labsim.optics.Optics), ``.T_world_camera`` (RigidTransform, mm), ``.n_frames``,
``.n_background``, ``.fps``, ``.marker_names``, ``.mocap_rate_hz``, ``.metadata()`` (public facts:
subject id, motion, trial, rates — what an operator would note; no truth).
``.kinect_frames() -> Iterator[KinectFrame]`` (frame_index from 1, background then trial).
``.trigger(host_time_ns)`` (once), ``.stop(host_time_ns)`` (optional),
``.mocap_link_events(t0_host_ns, t1_host_ns) -> list[LinkEvent]`` (labsim.mocapclock),
``.write_mocap(path, fmt=None)`` ('trc' | 'c3d', default from the suffix),
``.write_truth(truth_dir)`` (files described in docs/labsim.md).
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from labsim import body, face, mocapcams, mocapclock, mocapfiles, mocapsys, raycast
from labsim import scene as scene_mod
from labsim.errors import LabsimError
from labsim.kinect import DEFAULT_DEVICE_SERIAL, DEFAULT_HOST, KinectClock, KinectModel
from labsim.kinectrig import KinectFrame, KinectRig
from labsim.motions import ScriptedMotion
from labsim.optics import DEFAULT_T_WORLD_CAMERA, Optics, RigidTransform
from labsim.retarget import AmcMotion
from labsim.subject import Subject, get_subject, load_subject_yaml

#: 2026-03-02 09:00:00 UTC: the virtual host clock starts 1 h to 30 days after this (seed-determined)
VIRTUAL_EPOCH_S = 1_772_442_000

__all__ = ["TrialWorld", "KinectFrame", "resolve_subject", "make_motion"]


def resolve_subject(subject) -> Subject:
    """'S1'…'S5', a Subject, or a path to a subject YAML file."""
    if isinstance(subject, Subject):
        return subject
    s = str(subject)
    if s.lower().endswith((".yaml", ".yml")):
        return load_subject_yaml(s)
    return get_subject(s)


def make_motion(
    motion: str,
    subject: Subject,
    rng: np.random.Generator,
    optics: Optics | None = None,
    T_world_camera: RigidTransform | None = None,
):
    """A ScriptedMotion ('M1'…'M22') or an AmcMotion ('amc:SKELETON.asf:MOTION.amc').

    A CMU path is placed where the Kinect with ``optics`` at ``T_world_camera`` (the trial's camera;
    the lab's default when None) sees the whole body.
    """
    m = str(motion)
    if m.lower().startswith("amc:"):
        parts = m.split(":", 2)
        if len(parts) != 3 or not parts[1] or not parts[2]:
            raise LabsimError(f"motion {motion!r}: write amc:SKELETON.asf:MOTION.amc")
        for p in parts[1:]:
            if not Path(p).is_file():
                raise LabsimError(f"motion {motion!r}: file {p} does not exist")
        return AmcMotion(parts[1], parts[2], subject, optics=optics, T_world_camera=T_world_camera)
    return ScriptedMotion(m, subject, rng)


def _key(s: str) -> int:
    return zlib.crc32(s.encode())


class TrialWorld:
    """See module docstring."""

    def __init__(
        self,
        subject="S1",
        motion="M02",
        trial: int = 1,
        seed: int = 0,
        seconds: float | None = None,
        background_seconds: float = 0.0,
        chair: bool | None = None,
        clutter: bool = True,
        mocap_rate_hz: float = 200.0,
        markerset: str = "thesis26",
        kinect_model: KinectModel | None = None,
        mocap_model: mocapsys.MocapNoiseModel | None = None,
        optics: Optics | None = None,
        T_world_camera: RigidTransform | None = None,
        device_serial: str = DEFAULT_DEVICE_SERIAL,
        host: str = DEFAULT_HOST,
    ):
        if not (isinstance(seed, (int, np.integer)) and 0 <= seed < 2**63):
            raise LabsimError(f"seed must be an integer >= 0, got {seed!r}")
        if not (isinstance(trial, (int, np.integer)) and trial >= 1):
            raise LabsimError(f"trial must be an integer >= 1, got {trial!r}")
        if seconds is not None and not (math.isfinite(seconds) and 0 < seconds <= 3600):
            raise LabsimError(f"seconds must be within (0, 3600], got {seconds}")
        if not (math.isfinite(background_seconds) and 0 <= background_seconds <= 600):
            raise LabsimError(f"background_seconds must be within [0, 600], got {background_seconds}")
        if not (math.isfinite(mocap_rate_hz) and 1 <= mocap_rate_hz <= 2000):
            raise LabsimError(f"mocap_rate_hz must be within [1, 2000] Hz, got {mocap_rate_hz}")
        if markerset not in body.MARKER_SETS:
            raise LabsimError(f"unknown marker set {markerset!r}: choose {', '.join(body.MARKER_SETS)}")
        self.subject = resolve_subject(subject)
        self.clothed = True  # the Kinect sees the subject's clothes (labsim.body.CLOTHING_CAPS); MOCAP the skin
        self.seed, self.trial = int(seed), int(trial)
        base = (self.seed, self.trial, _key(self.subject.name), _key(str(motion).upper()))
        self._base = base
        self.optics = optics or Optics()
        self.T_world_camera = T_world_camera or DEFAULT_T_WORLD_CAMERA
        self.motion = make_motion(
            motion, self.subject, np.random.default_rng(base + (1,)), self.optics, self.T_world_camera
        )
        self.motion_name = self.motion.name
        self.duration_s = float(seconds) if seconds is not None else self.motion.duration_s
        self.markerset = body.MARKER_SETS[markerset]
        self.marker_names = self.markerset.names
        self.mocap_rate_hz = float(mocap_rate_hz)
        self.kinect_model = kinect_model or KinectModel()
        self.mocap_model = mocap_model or mocapsys.MocapNoiseModel()
        rc = np.random.default_rng(base + (2,))
        # the Kinect's drift and stamp latency belong to the device and the host, not to the trial
        self.device_serial, self.host = str(device_serial), str(host)
        try:
            self.kinect_clock = KinectClock.random(
                rc, fps=self.kinect_model.fps, device_serial=self.device_serial, host=self.host
            )
        except LabsimError as exc:
            raise LabsimError(f"device_serial/host: {exc}") from None
        self.mocap_clock = mocapclock.MocapClock.random(rc, rate_hz=self.mocap_rate_hz)
        self.fps = self.kinect_clock.fps
        # virtual host clock: a seed-determined wall-clock date in March 2026 (UNIX epoch ns, the
        # magnitude of the real recorder's time.time_ns() stamps, so the stages meet the float64
        # rounding of real sessions: ~0.25 µs at 1.8e18 ns)
        self.host_start_ns = (VIRTUAL_EPOCH_S + int(rc.integers(3_600, 30 * 86_400))) * 10**9 + int(
            rc.integers(0, 10**9)
        )
        self.n_background = int(round(background_seconds * self.fps))
        self.n_trial = int(math.ceil(self.duration_s * self.fps))
        self.n_frames = self.n_background + self.n_trial
        want_chair = self.motion.needs_chair if chair is None else bool(chair)
        ch = None
        if want_chair:
            from labsim.motions import chair_geometry

            ch = self.motion.chair or dict(
                chair_geometry(self.subject), centre=(0.0, chair_geometry(self.subject)["seat_y"]), yaw=0.0
            )
        self.scene = scene_mod.lab_scene(chair=ch, clutter=clutter)
        alb, ir, _tex = scene_mod.material_table(self.subject)
        self.rig = KinectRig(
            self.optics,
            self.T_world_camera,
            self.scene,
            alb,
            ir,
            self.kinect_model,
            self.kinect_clock,
            base,
            self.host_start_ns,
        )
        self.t0_motion_ns = self.rig.exposure_ns(self.n_background)
        self.trigger_ns: int | None = None
        self.stop_ns: int | None = None
        self._mocap: dict | None = None
        self.mocap_cameras = mocapcams.room_cameras(scene_mod.ROOM)

    # ------------------------------------------------------------------ public facts
    def metadata(self) -> dict:
        """Facts an operator would record (no truth): subject id, motion, trial, rates, frame count."""
        return {
            "subject": self.subject.name,
            "sex": self.subject.sex,
            "motion": self.motion_name,
            "motion_title": self.motion.title,
            "trial": self.trial,
            "kinect_fps": self.fps,
            "mocap_rate_hz": self.mocap_rate_hz,
            "n_frames": self.n_frames,
            "n_background": self.n_background,
            "markers": list(self.marker_names),
            "markerset": self.markerset.name,
        }

    # ------------------------------------------------------------------ Kinect
    def _motion_time(self, t_ns: np.ndarray | float) -> np.ndarray:
        return (np.asarray(t_ns, float) - self.t0_motion_ns) / 1e9

    def body_prims_camera(self, t_motion_s: float) -> raycast.CamPrims:
        """Camera-frame primitives of the body at motion time t (s)."""
        pose = self.motion.pose(np.array([t_motion_s]))
        bp = body.primitives(self.subject, pose, clothed=self.clothed)
        caps, ells = scene_mod.to_camera(self.T_world_camera, caps=bp.caps[0], ells=bp.ells[0])
        z = np.zeros(0, np.int32)
        return raycast.CamPrims(
            caps,
            bp.cap_mat.astype(np.int32),
            ells,
            bp.ell_mat.astype(np.int32),
            np.zeros((0, 15)),
            z,
            np.zeros((0, 4)),
            z,
        )

    def kinect_frames(self) -> Iterator[KinectFrame]:
        """All Kinect frames in order: ``n_background`` empty-room frames, then the trial."""
        self.rig.colour.gain = None
        self.rig._last_n = None
        for n in range(self.n_frames):
            if n < self.n_background:
                yield self.rig.frame(n, None, "background")
            else:
                tm = float(self._motion_time(self.rig.exposure_ns(n)))
                prims = self.body_prims_camera(tm)
                # a face on the head (ellipsoid 0) in the colour image; depth unchanged (labsim/face.py)
                hook = face.face_hook(prims.ells[0], self.rig.rays)
                yield self.rig.frame(n, prims, "trial", colour_hook=hook)

    def kinect_exposure_ns(self) -> np.ndarray:
        """(n_frames,) true host exposure times (float ns)."""
        return self.kinect_clock.exposure_ns(self.host_start_ns, np.arange(self.n_frames))

    # ------------------------------------------------------------------ MOCAP
    def trigger(self, host_time_ns: int) -> None:
        """The recorder triggers the MOCAP system at this host time (once)."""
        if self.trigger_ns is not None:
            raise LabsimError("trigger: the MOCAP system was already triggered for this trial")
        self.trigger_ns = int(host_time_ns)

    def stop(self, host_time_ns: int) -> None:
        """The operator stops the MOCAP recording at this host time (default: 0.4 s after the last Kinect frame)."""
        if self.trigger_ns is None:
            raise LabsimError("stop: trigger() the MOCAP system first")
        if host_time_ns <= self.trigger_ns:
            raise LabsimError(f"stop: time {host_time_ns} is not after the trigger {self.trigger_ns}")
        self.stop_ns = int(host_time_ns)
        self._mocap = None

    def _stop(self) -> float:
        if self.stop_ns is not None:
            return float(self.stop_ns)
        return float(self.rig.exposure_ns(self.n_frames - 1)) + 0.4e9

    def mocap_link_events(self, t0_host_ns: int, t1_host_ns: int) -> list[mocapclock.LinkEvent]:
        """Sync-box reports received in [t0, t1) (trigger echo, then frame numbers)."""
        if self.trigger_ns is None:
            return []
        ev = mocapclock.link_events(self.mocap_clock, self.trigger_ns, int(t0_host_ns), int(t1_host_ns))
        fr = self.mocap_frames()
        last = int(fr[-1]) if len(fr) else 0
        return [e for e in ev if e.kind == "trigger" or e.mocap_frame <= last]

    def mocap_frames(self) -> np.ndarray:
        """(T,) MOCAP frame numbers recorded (first_frame … last before stop)."""
        if self.trigger_ns is None:
            raise LabsimError("MOCAP data: trigger() the MOCAP system first")
        return self.mocap_clock.frames_between(self.trigger_ns, self.trigger_ns, self._stop())

    def _mocap_data(self) -> dict:
        if self._mocap is not None:
            return self._mocap
        frames = self.mocap_frames()
        if len(frames) == 0:
            raise LabsimError("MOCAP data: the recording stopped before the MOCAP clock started")
        if self.trigger_ns is None:  # mocap_frames() refused that already
            raise LabsimError("MOCAP data: trigger() the MOCAP system first")
        t_ns = self.mocap_clock.frame_host_ns(self.trigger_ns, frames)
        tm = self._motion_time(t_ns)
        pose = self.motion.pose(tm)
        prims = body.primitives(self.subject, pose)
        M = body.markers(self.subject, pose, self.markerset)
        J = body.joints(self.subject, pose, self.markerset)
        Nrm = body.marker_normals(self.subject, pose, self.markerset)
        chair = (
            np.array([b for b, _ in scene_mod.chair_boxes(self.scene.chair)]) if self.scene.chair else np.zeros((0, 15))
        )
        vis, nseen = mocapcams.visibility(
            M, Nrm, prims.caps, prims.ells, chair, self.mocap_cameras, self.mocap_model.min_cameras
        )
        present = tm >= 0
        vis &= present[:, None]
        obs = mocapsys.observe(
            M * 1000.0,
            vis,
            list(self.marker_names),
            self.mocap_model,
            np.random.default_rng(self._base + (3,)),
            self.mocap_rate_hz,
        )
        self._mocap = dict(
            frames=frames,
            t_ns=t_ns,
            tm=tm,
            markers=M * 1000.0,
            joints=J * 1000.0,
            visible=vis,
            n_seen=nseen,
            obs=obs,
            present=present,
        )
        return self._mocap

    def write_mocap(self, path: str | Path, fmt: str | None = None) -> Path:
        """Write the MOCAP vendor file (TRC or C3D) of the whole recording; returns the path."""
        path = Path(path)
        fmt = (fmt or path.suffix.lstrip(".")).lower()
        if fmt not in ("trc", "c3d"):
            raise LabsimError(f"write_mocap: format must be 'trc' or 'c3d', got {fmt!r}")
        d = self._mocap_data()
        obs = d["obs"]
        w = mocapfiles.write_trc if fmt == "trc" else mocapfiles.write_c3d
        w(path, list(obs.names), obs.xyz, self.mocap_rate_hz, first_frame=int(d["frames"][0]))
        return path

    # ------------------------------------------------------------------ truth
    def write_truth(self, truth_dir: str | Path) -> Path:
        """Write the hidden ground truth into ``truth_dir`` (created): see docs/labsim.md."""
        out = Path(truth_dir)
        out.mkdir(parents=True, exist_ok=True)
        # Kinect times
        n = np.arange(self.n_frames)
        t_exp = self.kinect_exposure_ns()
        tm = self._motion_time(t_exp)
        trial = n >= self.n_background
        pose = self.motion.pose(tm)
        Jk = body.joints(self.subject, pose, self.markerset) * 1000.0
        Jk[~trial] = np.nan
        Rcw = np.asarray(self.T_world_camera.R)
        Jc = (Jk - np.asarray(self.T_world_camera.t)) @ Rcw
        np.savez_compressed(
            out / "kinect_joints.npz",
            frame_index=n + 1,
            exposure_host_ns=np.round(t_exp).astype(np.int64),
            motion_time_s=tm,
            joints_world_mm=Jk,
            joints_camera_mm=Jc,
            in_trial=trial,
        )
        meta = {
            "version": 1,
            "units": {"positions": "mm", "times": "ns (host clock) unless *_s"},
            "joint_order": list(body.JOINTS),
            "subject": self.subject.to_dict(),
            "motion": self.motion_name,
            "motion_title": self.motion.title,
            "trial": self.trial,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "markerset": self.markerset.to_dict(),
            "intrinsics": {
                "fx": self.optics.fx,
                "fy": self.optics.fy,
                "cx": self.optics.cx,
                "cy": self.optics.cy,
                "dist_k1_k2_p1_p2_k3": list(self.optics.dist),
                "width": self.optics.width,
                "height": self.optics.height,
            },
            "T_world_camera_mm": np.asarray(self.T_world_camera.matrix()).tolist(),
            "kinect_clock": {
                "fps": self.kinect_clock.fps,
                "device_offset_us": self.kinect_clock.device_offset_us,
                "drift_ppm": self.kinect_clock.drift_ppm,
                "ts_jitter_us": self.kinect_clock.ts_jitter_us,
                "latency_min_ns": self.kinect_clock.latency_min_ns,
                "latency_extra_mean_ns": self.kinect_clock.latency_extra_ns,
                "host_start_ns": self.host_start_ns,
                "device_serial": self.device_serial,
                "host": self.host,
                "motion_t0_host_ns": int(round(self.t0_motion_ns)),
            },
            "chair": self.scene.chair,
            "kinect_model": {k: getattr(self.kinect_model, k) for k in self.kinect_model.__dataclass_fields__},
            "mocap_cameras_m": self.mocap_cameras.tolist(),
        }
        if hasattr(self.motion, "in_view_share"):  # a CMU path placed in the Kinect's view (labsim.viewplacement)
            meta["motion_placement"] = {
                "turned_deg": float(self.motion.turned_deg),
                "in_view_share": float(self.motion.in_view_share),
            }
        if self.trigger_ns is not None:
            d = self._mocap_data()
            np.savez_compressed(
                out / "mocap_truth.npz",
                mocap_frame=d["frames"],
                exposure_host_ns=np.round(d["t_ns"]).astype(np.int64),
                motion_time_s=d["tm"],
                markers_mm=d["markers"],
                joints_mm=d["joints"],
                visible=d["visible"],
                n_cameras_seeing=d["n_seen"],
                subject_present=d["present"],
                exported_names=np.array(d["obs"].names),
                exported_xyz_mm=d["obs"].xyz,
            )
            c = self.mocap_clock
            meta["mocap_clock"] = {
                "rate_hz": c.rate_hz,
                "trigger_host_ns": self.trigger_ns,
                "start_latency_ns": c.start_latency_ns,
                "first_frame_host_ns": int(round(self.trigger_ns + c.start_latency_ns)),
                "drift_ppm": c.drift_ppm,
                "first_frame": c.first_frame,
                "box_offset_us": c.box_offset_us,
                "box_drift_ppm": c.box_drift_ppm,
                "receive_latency_min_ns": c.receive_latency_min_ns,
                "receive_latency_extra_mean_ns": c.receive_latency_mean_extra_ns,
                "stop_host_ns": int(self._stop()),
            }
            meta["mocap_injections"] = d["obs"].injections
            meta["mocap_gaps"] = _gaps(d["visible"], list(self.marker_names))
        (out / "truth.json").write_text(json.dumps(meta, indent=1, default=_json_default))
        return out


def _gaps(vis: np.ndarray, names: list[str]) -> list[dict]:
    """Occlusion gaps as [start, end) sample-index runs per marker."""
    out = []
    for k, n in enumerate(names):
        v = vis[:, k].astype(np.int8)
        d = np.diff(np.concatenate([[1], v, [1]]))
        starts, ends = np.nonzero(d == -1)[0], np.nonzero(d == 1)[0]
        out += [{"marker": n, "frames": [int(a), int(b)]} for a, b in zip(starts, ends)]
    return out


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(type(o))
