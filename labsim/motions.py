"""The 22 thesis motions M1–M22 (seed Table 6.2) as joint-angle scripts from the initial pose (§6.4.2).

Initial pose (thesis Fig. 6.5, the simplified skeleton's default pose, which the
dataset's motions start from): standing upright facing the Kinect, legs straight and
hip-width apart, arms hanging at the sides slightly away from the body (12° abduction)
with the elbows slightly bent (8°).

A script is a list of key poses (``Key``: move time, semantic angles, hold time) that
the subject moves through with smooth (smoothstep) transitions, starting and ending
at the initial pose after a short rest. Semantic angles (degrees): per shoulder
``(flexion, abduction, horizontal adduction, internal rotation)``, elbow flexion, hip
``(thigh elevation forward from vertical, abduction, rotation)``, knee flexion,
``spine``/``neck`` ``(forward flexion, lateral bend to the right, twist to the left)``,
``pitch`` (trunk bend at the hips), ``dy`` (pelvis backwards, m) and ``lift`` (m, airborne).
Feet stay flat on the floor (ankles compensate) and the lowest foot point touches
the floor unless ``lift`` > 0.

Variation: the subject's ``speed`` and ``amplitude`` (labsim.subject) scale the
script's durations and its angles' excursions from the initial pose; each trial
draws (from its rng) a global amplitude factor (±6 %), per-key timing (±8 %) and angle
jitter (3°), rest lengths, a position offset (4 cm), a facing yaw (5°), breathing and sway.

API
---
``MOTION_NAMES`` ('M01'…'M22'), ``MOTION_TITLES``, ``normalise_motion_name('M2') -> 'M02'``.
``ScriptedMotion(motion, subject, rng)`` with ``.duration_s`` (natural length),
``.needs_chair``, ``.chair`` (seat geometry for the scene, world metres) and
``.pose(t_s (T,)) -> body.Pose`` (world frame, metres; t clamps to [0, duration]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labsim import body
from labsim.errors import LabsimError
from labsim.subject import Subject

# Table 6.2 (its owner is tracker.thesis.TABLE_6_2; labsim imports third-party libraries only, so it
# keeps this copy, and tests/labsim/test_motions.py checks that the two agree)
MOTION_TITLES = {
    "M01": "Raise arms sideways without touching hands above head",
    "M02": "Raise arms sideways touching hands above head",
    "M03": "Raise arms to the front",
    "M04": "Punch using two hands, one after the other",
    "M05": "Cross two arms in front of chest",
    "M06": "Bend waist side to side, keeping arms in initial pose",
    "M07": "Put hands on hips, and bend waist side to side",
    "M08": "Bend waist forward, keeping arms in initial pose",
    "M09": "Put hands on hips, and bend waist forward",
    "M10": "Lift legs one after the other",
    "M11": "Kick with legs straight, one after the other",
    "M12": "Kick with legs bent first and then kick out, one after the other",
    "M13": "Squat, keeping arms in initial pose",
    "M14": "Jump and raise arms simultaneously",
    "M15": "Walk in place",
    "M16": "Run in place",
    "M17": "Little teapot motion",
    "M18": "Boxing motions with punching and dodging",
    "M19": "Point sideways (up, middle and down), one hand after the other",
    "M20": "Sit down on a chair and stand up, keeping arms in initial pose",
    "M21": "Put hands down, sit down on a chair and stand up",
    "M22": "Reach out to front (up, middle and down), one hand after the other",
}
MOTION_NAMES = tuple(MOTION_TITLES)

# channel layout of a semantic pose vector
CHANNELS = [
    "r_sh_flex",
    "r_sh_abd",
    "r_sh_hor",
    "r_sh_rot",
    "l_sh_flex",
    "l_sh_abd",
    "l_sh_hor",
    "l_sh_rot",
    "r_el",
    "l_el",
    "r_hip_elev",
    "r_hip_abd",
    "r_hip_rot",
    "l_hip_elev",
    "l_hip_abd",
    "l_hip_rot",
    "r_kn",
    "l_kn",
    "spine_flex",
    "spine_lat",
    "spine_tw",
    "neck_flex",
    "neck_lat",
    "neck_tw",
    "pitch",
    "dy",
    "lift",
]
CH = {c: i for i, c in enumerate(CHANNELS)}
INIT = dict(r_sh_abd=12.0, l_sh_abd=12.0, r_el=8.0, l_el=8.0, r_hip_abd=2.0, l_hip_abd=2.0, r_kn=2.0, l_kn=2.0)


def normalise_motion_name(name: str) -> str:
    """'M2', 'm02', 'M02' → 'M02'; unknown names raise LabsimError."""
    s = str(name).strip().upper()
    if s.startswith("M") and s[1:].isdigit():
        key = f"M{int(s[1:]):02d}"
        if key in MOTION_TITLES:
            return key
    raise LabsimError(f"unknown motion {name!r}: choose M1–M22 (thesis Table 6.2) or amc:SKELETON.asf:MOTION.amc")


@dataclass(frozen=True)
class Key:
    """Move to ``pose`` (semantic overrides of INIT) in ``move`` s, then hold ``hold`` s."""

    move: float
    pose: dict
    hold: float = 0.3
    exact: tuple = ()  # channels not scaled by amplitude (contacts such as touching hands)


def _arms(side: str, flex=0.0, abd=12.0, hor=0.0, rot=0.0, el=8.0) -> dict:
    return {
        f"{side}_sh_flex": flex,
        f"{side}_sh_abd": abd,
        f"{side}_sh_hor": hor,
        f"{side}_sh_rot": rot,
        f"{side}_el": el,
    }


def _both(**kw) -> dict:
    return {**_arms("r", **kw), **_arms("l", **kw)}


SIT_EXACT = ("r_hip_elev", "l_hip_elev", "r_kn", "l_kn", "dy")
HANDS_ON_HIPS = _both(flex=-15.0, abd=42.0, hor=0.0, rot=75.0, el=105.0)
GUARD = _both(flex=40.0, abd=20.0, hor=8.0, rot=5.0, el=115.0)


def _leg(side: str, elev=0.0, kn=2.0, abd=2.0) -> dict:
    return {f"{side}_hip_elev": elev, f"{side}_kn": kn, f"{side}_hip_abd": abd}


def _script(name: str, s: Subject) -> list[Key]:
    """Key poses of motion ``name`` for subject ``s`` (before speed/amplitude/trial variation)."""
    reach = s.upper_arm + s.forearm + 0.5 * s.hand
    touch_abd = 180.0 + math.degrees(math.asin(min(0.99, (s.shoulder_width / 2 - s.hand_r) / reach)))
    sit = dict(r_hip_elev=88.0, l_hip_elev=88.0, r_kn=92.0, l_kn=92.0, pitch=8.0, dy=s.thigh * 0.97)
    half_sit = dict(r_hip_elev=55.0, l_hip_elev=55.0, r_kn=70.0, l_kn=70.0, pitch=35.0, dy=s.thigh * 0.6)
    K: list[Key] = []
    if name == "M01":
        K = [Key(1.6, _both(abd=150.0, el=5.0), 0.4), Key(1.6, {}, 0.4)] * 3
    elif name == "M02":
        K = [Key(1.8, _both(abd=touch_abd, el=4.0), 0.5, exact=("r_sh_abd", "l_sh_abd")), Key(1.8, {}, 0.4)] * 3
    elif name == "M03":
        K = [Key(1.4, _both(flex=95.0, abd=5.0, el=3.0), 0.5), Key(1.4, {}, 0.4)] * 3
    elif name == "M04":
        K = [Key(1.0, GUARD, 0.4)]
        for _ in range(3):
            K += [
                Key(0.35, {**GUARD, **_arms("r", flex=90.0, abd=8.0, hor=12.0, el=4.0)}, 0.15),
                Key(0.45, GUARD, 0.25),
                Key(0.35, {**GUARD, **_arms("l", flex=90.0, abd=8.0, hor=12.0, el=4.0)}, 0.15),
                Key(0.45, GUARD, 0.25),
            ]
        K += [Key(1.0, {}, 0.3)]
    elif name == "M05":
        K = [Key(1.5, _both(flex=80.0, abd=5.0, hor=55.0, rot=15.0, el=95.0), 1.2), Key(1.5, {}, 0.5)] * 2
    elif name == "M06":
        K = [
            Key(1.4, dict(spine_lat=28.0), 0.4),
            Key(1.4, {}, 0.2),
            Key(1.4, dict(spine_lat=-28.0), 0.4),
            Key(1.4, {}, 0.3),
        ] * 2
    elif name == "M07":
        K = [Key(1.2, HANDS_ON_HIPS, 0.3)]
        K += [
            Key(1.4, {**HANDS_ON_HIPS, "spine_lat": 28.0}, 0.4),
            Key(1.4, HANDS_ON_HIPS, 0.2),
            Key(1.4, {**HANDS_ON_HIPS, "spine_lat": -28.0}, 0.4),
            Key(1.4, HANDS_ON_HIPS, 0.2),
        ] * 2
        K += [Key(1.2, {}, 0.3)]
    elif name == "M08":
        K = [Key(1.8, dict(pitch=55.0, spine_flex=20.0, neck_flex=10.0, dy=0.06), 0.6), Key(1.8, {}, 0.4)] * 3
    elif name == "M09":
        K = [Key(1.2, HANDS_ON_HIPS, 0.3)]
        K += [
            Key(1.8, {**HANDS_ON_HIPS, "pitch": 50.0, "spine_flex": 18.0, "dy": 0.06}, 0.6),
            Key(1.8, HANDS_ON_HIPS, 0.3),
        ] * 3
        K += [Key(1.2, {}, 0.3)]
    elif name == "M10":
        K = [
            Key(1.0, _leg("r", 75.0, 85.0), 0.6),
            Key(1.0, {}, 0.3),
            Key(1.0, _leg("l", 75.0, 85.0), 0.6),
            Key(1.0, {}, 0.3),
        ] * 2
    elif name == "M11":
        K = [
            Key(0.7, _leg("r", 62.0, 3.0), 0.2),
            Key(0.8, {}, 0.4),
            Key(0.7, _leg("l", 62.0, 3.0), 0.2),
            Key(0.8, {}, 0.4),
        ] * 2
    elif name == "M12":
        K = []
        for sd in ("r", "l", "r", "l"):
            K += [Key(0.8, _leg(sd, 70.0, 95.0), 0.2), Key(0.45, _leg(sd, 70.0, 5.0), 0.2), Key(0.9, {}, 0.4)]
    elif name == "M13":
        sq = dict(r_hip_elev=82.0, l_hip_elev=82.0, r_kn=112.0, l_kn=112.0, pitch=38.0, dy=0.10, spine_flex=8.0)
        K = [Key(1.6, sq, 0.5), Key(1.6, {}, 0.5)] * 3
    elif name == "M14":
        crouch = dict(
            r_hip_elev=35.0,
            l_hip_elev=35.0,
            r_kn=65.0,
            l_kn=65.0,
            pitch=25.0,
            dy=0.04,
            **_both(flex=-25.0, abd=15.0, el=15.0),
        )
        air = dict(lift=0.16, r_kn=8.0, l_kn=8.0, **_both(abd=165.0, el=5.0))
        K = [Key(0.7, crouch, 0.1), Key(0.22, air, 0.06), Key(0.22, crouch, 0.15), Key(0.8, {}, 0.6)] * 3
    elif name == "M15":
        stepR = {**_leg("r", 35.0, 60.0), **_arms("r", flex=-18.0), **_arms("l", flex=22.0, el=20.0)}
        stepL = {**_leg("l", 35.0, 60.0), **_arms("l", flex=-18.0), **_arms("r", flex=22.0, el=20.0)}
        K = [Key(0.32, stepR, 0.05), Key(0.27, {}, 0.0), Key(0.32, stepL, 0.05), Key(0.27, {}, 0.0)] * 6
    elif name == "M16":
        run_arms = lambda fr, fl: {**_arms("r", flex=fr, el=90.0), **_arms("l", flex=fl, el=90.0)}  # noqa: E731
        stepR = {**_leg("r", 50.0, 100.0), **run_arms(-30.0, 40.0), "lift": 0.04}
        stepL = {**_leg("l", 50.0, 100.0), **run_arms(40.0, -30.0), "lift": 0.04}
        mid = {**run_arms(5.0, 5.0)}
        K = [Key(0.6, mid, 0.1)] + [
            Key(0.18, stepR, 0.02),
            Key(0.15, mid, 0.0),
            Key(0.18, stepL, 0.02),
            Key(0.15, mid, 0.0),
        ] * 8
        K += [Key(0.8, {}, 0.3)]
    elif name == "M17":
        handle = _arms("l", flex=-15.0, abd=42.0, rot=75.0, el=105.0)
        spout = _arms("r", flex=10.0, abd=75.0, hor=20.0, rot=-40.0, el=65.0)
        K = [
            Key(1.2, handle, 0.5),
            Key(1.2, {**handle, **spout}, 0.8),
            Key(1.6, {**handle, **spout, "spine_lat": 32.0, "neck_lat": 10.0}, 0.8),
            Key(1.4, {**handle, **spout}, 0.4),
            Key(1.4, {}, 0.4),
        ] * 2
    elif name == "M18":
        bent = dict(r_hip_elev=12.0, l_hip_elev=12.0, r_kn=22.0, l_kn=22.0, pitch=8.0)
        G = {**GUARD, **bent}
        jabR = {**G, **_arms("r", flex=88.0, abd=8.0, hor=15.0, el=5.0), "spine_tw": -12.0}
        jabL = {**G, **_arms("l", flex=88.0, abd=8.0, hor=15.0, el=5.0), "spine_tw": 12.0}
        hook = {**G, **_arms("r", flex=80.0, abd=70.0, hor=70.0, rot=10.0, el=90.0), "spine_tw": -25.0}
        dodgeL = {**G, "spine_lat": -22.0, "spine_flex": 12.0}
        dodgeR = {**G, "spine_lat": 22.0, "spine_flex": 12.0}
        K = [
            Key(1.0, G, 0.4),
            Key(0.3, jabR, 0.1),
            Key(0.4, G, 0.2),
            Key(0.3, jabL, 0.1),
            Key(0.4, G, 0.2),
            Key(0.5, dodgeL, 0.3),
            Key(0.5, G, 0.1),
            Key(0.5, dodgeR, 0.3),
            Key(0.5, G, 0.1),
            Key(0.45, hook, 0.15),
            Key(0.5, G, 0.2),
            Key(0.3, jabL, 0.1),
            Key(0.4, G, 0.2),
            Key(0.5, dodgeR, 0.3),
            Key(0.5, G, 0.2),
            Key(1.0, {}, 0.3),
        ]
    elif name in ("M19", "M22"):
        K = []
        for sd in ("r", "l"):
            for ang in (135.0, 90.0, 45.0):
                a = _arms(sd, abd=ang, el=3.0) if name == "M19" else _arms(sd, flex=ang, abd=6.0, el=3.0)
                K.append(Key(0.9, a, 0.8))
            K.append(Key(1.0, {}, 0.4))
    elif name in ("M20", "M21"):
        arms = _both(abd=0.0, el=0.0) if name == "M21" else {}
        K = [Key(0.8, arms, 0.3)] if arms else []
        for _ in range(2):
            K += [
                Key(0.9, {**half_sit, **arms}, 0.0),
                Key(0.9, {**sit, **arms}, 1.5, exact=SIT_EXACT),
                Key(0.8, {**half_sit, **arms}, 0.0),
                Key(0.9, arms, 0.8),
            ]
        K += [Key(0.8, {}, 0.3)] if arms else []
    else:  # pragma: no cover - names are validated before
        raise LabsimError(f"no script for motion {name}")
    return K


def chair_geometry(s: Subject) -> dict:
    """Chair behind the subject for M20/M21 (metres, in the subject's body frame, before
    the trial's placement offset): seat top height, seat centre y, seat size, back height."""
    seated_hip_z = s.ankle_height + s.shank * math.cos(math.radians(4.0)) + s.thigh * math.cos(math.radians(88.0))
    return dict(
        seat_top=seated_hip_z - s.thigh_r - 0.005,
        seat_y=s.thigh * 0.97 + 0.06,
        seat_w=0.46,
        seat_d=0.42,
        back_h=0.45,
        seat_t=0.04,
    )


def _vec(d: dict) -> np.ndarray:
    v = np.zeros(len(CHANNELS))
    for k, x in {**INIT, **d}.items():
        if k not in CH:
            raise LabsimError(f"motion script: unknown channel {k!r}")
        v[CH[k]] = x
    return v


class ScriptedMotion:
    """One trial of a thesis motion for one subject (see module docstring)."""

    def __init__(self, motion: str, subject: Subject, rng: np.random.Generator):
        self.name = normalise_motion_name(motion)
        self.title = MOTION_TITLES[self.name]
        self.subject = s = subject
        keys = _script(self.name, s)
        amp = s.amplitude * float(np.clip(rng.normal(1.0, 0.06), 0.85, 1.15))
        init = _vec({})
        times = [0.0]
        rest0 = float(rng.uniform(0.8, 1.6))
        times.append(rest0)
        vals = [init, init]
        t = rest0
        for k in keys:
            v = _vec(k.pose)
            scaled = init + amp * (v - init)
            for c in k.exact:
                scaled[CH[c]] = v[CH[c]]
            jitter = rng.normal(0.0, 3.0, size=v.shape)
            jitter[CH["dy"]] = jitter[CH["lift"]] = 0.0
            for c in k.exact:
                jitter[CH[c]] = 0.0
            moved = v != init
            scaled = scaled + np.where(moved, jitter, 0.0)
            scaled[CH["lift"]] = max(0.0, scaled[CH["lift"]])
            f = float(np.clip(rng.normal(1.0, 0.08), 0.75, 1.3)) / s.speed
            t += max(0.08, k.move * f)
            times.append(t)
            vals.append(scaled)
            if k.hold > 0:
                t += k.hold * f
                times.append(t)
                vals.append(scaled)
        t += 0.8
        times.append(t)
        vals.append(init)
        t += float(rng.uniform(0.8, 1.5))
        times.append(t)
        vals.append(init)
        self._times = np.asarray(times)
        self._vals = np.asarray(vals)
        self.duration_s = float(t)
        self.offset = np.array([rng.normal(0.0, 0.04), rng.normal(0.0, 0.04), 0.0])
        self.yaw = math.radians(float(rng.normal(0.0, 5.0)))
        self._breath = (float(rng.uniform(0.2, 0.3)), float(rng.uniform(0, 2 * math.pi)))
        self._sway = (float(rng.uniform(0.15, 0.35)), float(rng.uniform(0, 2 * math.pi)))
        self.needs_chair = self.name in ("M20", "M21")
        g = chair_geometry(s)
        c, sn = math.cos(self.yaw), math.sin(self.yaw)
        seat_xy = self.offset[:2] + np.array([-sn * g["seat_y"], c * g["seat_y"]])
        self.chair = dict(g, centre=(float(seat_xy[0]), float(seat_xy[1])), yaw=self.yaw) if self.needs_chair else None

    def channels(self, t_s: np.ndarray) -> np.ndarray:
        """(T, C) semantic channels (degrees / metres) at times t (s)."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, self.duration_s)
        u = np.interp(t, self._times, np.arange(len(self._times), dtype=np.float64))
        i = np.minimum(np.floor(u).astype(int), len(self._times) - 2)
        fr = u - i
        e = fr * fr * (3 - 2 * fr)
        out = self._vals[i] + e[:, None] * (self._vals[i + 1] - self._vals[i])
        bf, bp = self._breath
        out[:, CH["spine_flex"]] += 1.2 * np.sin(2 * math.pi * bf * t + bp)
        return out

    def pose(self, t_s: np.ndarray) -> body.Pose:
        """World pose (metres) at times t (s), feet on the floor, placed and yawed for this trial."""
        ch = self.channels(t_s)
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, self.duration_s)
        sf, sp = self._sway
        sway = 0.006 * np.sin(2 * math.pi * sf * t + sp)
        return semantic_pose(self.subject, ch, self.offset + 0.0, self.yaw, sway)


def semantic_pose(
    s: Subject, ch: np.ndarray, offset: np.ndarray, yaw: float, sway_x: np.ndarray | float = 0.0
) -> body.Pose:
    """Pose from semantic channels (T, C) (see module docstring) for subject ``s``."""
    T = ch.shape[0]
    d = np.radians(ch)
    A = np.zeros((T, len(body.NODES), 4))
    I = body.IDX
    g = lambda c: d[:, CH[c]]  # noqa: E731
    A[:, I["root"], 0] = g("pitch")
    A[:, I["root"], 2] = yaw
    for node, w in (("waist", 0.6), ("chest", 0.4)):
        A[:, I[node], 0] = w * g("spine_flex")
        A[:, I[node], 1] = -w * g("spine_lat")
        A[:, I[node], 2] = w * g("spine_tw")
    A[:, I["neck"], 0] = g("neck_flex")
    A[:, I["neck"], 1] = -g("neck_lat")
    A[:, I["neck"], 2] = g("neck_tw")
    for sd, sg in (("r", 1.0), ("l", -1.0)):
        A[:, I[f"{sd}sho"]] = np.stack(
            [-g(f"{sd}_sh_flex"), sg * g(f"{sd}_sh_abd"), sg * g(f"{sd}_sh_hor"), sg * g(f"{sd}_sh_rot")], -1
        )
        A[:, I[f"{sd}elb"], 0] = -g(f"{sd}_el")
        elev = g(f"{sd}_hip_elev")
        A[:, I[f"{sd}hip"]] = np.stack(
            [-(elev + g("pitch")), sg * g(f"{sd}_hip_abd"), sg * g(f"{sd}_hip_rot"), np.zeros(T)], -1
        )
        A[:, I[f"{sd}kne"], 0] = g(f"{sd}_kn")
        A[:, I[f"{sd}ank"], 0] = elev - g(f"{sd}_kn")  # foot flat
    c, sn = math.cos(yaw), math.sin(yaw)
    dy = ch[:, CH["dy"]]
    root = np.zeros((T, 3))
    root[:, 0] = offset[0] - sn * dy + sway_x
    root[:, 1] = offset[1] + c * dy
    root[:, 2] = s.hip_height
    pose = body.fk_local(s, A, root)
    feet = pose.P[:, [I["rtoe"], I["rheel"], I["ltoe"], I["lheel"]], 2]
    dz = -(feet.min(axis=1) - s.foot_r) + ch[:, CH["lift"]]
    P = pose.P.copy()
    P[:, :, 2] += dz[:, None]
    return body.Pose(P, pose.W)
