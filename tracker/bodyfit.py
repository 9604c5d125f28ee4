"""Bone lengths from depth alone (the thesis' future work, §7.2): no MOCAP, no reference skeleton.

The subject stands in a standard pose in the first frames of a trial (upright, facing the camera,
arms hanging or slightly out — how every trial of the thesis' protocol starts, and most of
UTD-MHAD's). A trial that starts otherwise (seated: UTD-MHAD's sit-to-stand) is fitted from the
first frames where the subject stands (:func:`standing_start`, from the silhouette's height and
where its mass sits over the first frames). From those frames:

1. the stature from the silhouette's top and bottom rows at the body's median depth;
2. a starting body with average adult proportions for that stature (Winter, Table 4.1;
   :func:`tracker.skeleton.default_dims`);
3. one least-squares fit of nine bone-length scales (hips, trunk, neck-head, shoulders, upper
   arms, forearms, thighs, shanks; left and right equal) and one pose shared by the frames,
   minimising the refinement's residuals (:mod:`tracker.refine`: the body points' distance to
   the bone capsules, the bones' depth and silhouette fit) with a weak prior toward the
   average proportions (a straight arm does not tell where its elbow is).

The fit measures the capsule model's anatomy: joint centres as the lab's marker pairs define
them (capture/jointset.py: hip joint centres, the head's centre, the shoulder centres). A
reference that defines its joints otherwise is met by a *joint convention* (:data:`CONVENTIONS`):
per bone group, the ratio of that convention's bone to the anatomical one, applied after the fit.
The Kinect SDK v1 (UTD-MHAD's reference) puts its hips high and close together (the trunk short,
the thighs long), its head joint near the crown and its shoulders low on the arm (short upper
arms); its factors were fitted once on UTD-MHAD subject 1 (27 sequences: the SDK's median bone
over the depth fit's median bone) and are scored on subject 2 (``bench/bodyfit_real.py``, which
also scores subject 1 with factors fitted on subject 2). Which convention a session's output should
follow: the one its reference skeleton declares (``groundtruth`` metadata ``source``), else the
anatomical one (kinlab's own MOCAP sessions and bodies without any reference).

Depth suppression keeps its defaults (measuring it needs joint positions). Shapes: depth (H, W)
uint16 mm; K (3, 3); states (28,).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from tracker import cues
from tracker import skeleton as sk
from tracker.errors import TrackerError

#: bone groups whose length scale the fit estimates (left and right share one)
GROUPS = (
    ("P-RH", "P-LH"),
    ("P-N",),
    ("N-H",),
    ("N-RS", "N-LS"),
    ("RS-RE", "LS-LE"),
    ("RE-RW", "LE-LW"),
    ("RH-RK", "LH-LK"),
    ("RK-RA", "LK-LA"),
)
PRIOR = 0.02  # residual metres per unit of log-scale: ±15 % costs about one body point's 2 cm miss

#: joint convention -> {bone group (its first bone): (factor, offset m)}: the convention's bone is
#: ``factor · anatomical + offset`` (both sides alike; groups not named are the same in both).
#: "kinect-sdk": the four groups where the SDK's joints differ from the anatomy — hip half-width,
#: trunk and upper arm as ratios, the head joint as a fixed distance (the SDK's head joint lies a
#: constant ~8–10 cm above the head's centre, near the crown, whatever the head's size); fitted on
#: UTD-MHAD subject 1 (``bench/bodyfit_real.py``: SDK median bone over the depth fit's median bone, or
#: their difference), subject 2 held out.
CONVENTIONS: dict[str, dict[str, tuple[float, float]]] = {
    "anatomical": {},
    "kinect-sdk": {"P-RH": (0.759, 0.0), "P-N": (0.725, 0.0), "N-H": (1.0, 0.080), "RS-RE": (0.857, 0.0)},
}
#: how each group of a convention is fitted from data: "x" a factor, "+" an offset
CONVENTION_FORM: dict[str, dict[str, str]] = {"kinect-sdk": {"P-RH": "x", "P-N": "x", "N-H": "+", "RS-RE": "x"}}


class BodyFitError(TrackerError):
    """Bone lengths cannot be measured from the session's depth."""


def stature(mask: np.ndarray, depth_mm: np.ndarray, K: np.ndarray) -> float:
    """Height (m) of the silhouette: top to bottom row at the body's median depth."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size < 10:
        return float("nan")
    z = float(np.median(depth_mm[mask])) / 1000.0
    return (rows[-1] - rows[0] + 1) * z / K[1, 1]


def _scaled(base: sk.BodyDims, logs: np.ndarray) -> sk.BodyDims:
    L = list(base.lengths)
    for g, ls in zip(GROUPS, logs):
        for name in g:
            i = sk.BONE_NAMES.index(name)
            L[i] = base.lengths[i] * float(np.exp(ls))
    return sk.BodyDims(tuple(L), base.suppression, base.subject, base.source, base.notes)


def fit(
    frames: list[np.ndarray],
    K: np.ndarray,
    dist: np.ndarray | None = None,
    background: np.ndarray | None = None,
    subject: str = "",
    source: str = "depth",
) -> sk.BodyDims:
    """Body dimensions from depth frames of a standing subject (module docstring)."""
    from scipy.optimize import least_squares

    from tracker import initpose
    from tracker import refine as rf
    from tracker.detect import foreground

    obs, heights = [], []
    for img in frames:
        mask, d = foreground(img, background)
        if mask.sum() < 500:
            continue
        heights.append(stature(mask, d, K))
        o = cues.Observation(
            d.astype(np.float32) / 1000.0,
            np.zeros((1, 1), np.float32),
            4,
            np.full((5, 3), np.nan),
            K,
            dist,
            cues.cloud_points(d, K, dist, 150),
        )
        obs.append((o, rf._silhouette_distance(o.depth), mask, d))
    if len(obs) < 2:
        raise BodyFitError(
            f"{source}: fewer than 2 of the first {len(frames)} depth frames show a body; bone lengths "
            "from depth need the subject standing in view at the start (or pass --subject FILE)"
        )
    h = float(np.median(heights))
    if not (1.0 <= h <= 2.3):
        raise BodyFitError(
            f"{source}: the silhouette is {h:.2f} m tall in the first frames, no standing adult; bone "
            "lengths from depth need the subject standing fully in view at the start"
        )
    base = sk.default_dims(h)
    base = sk.BodyDims(base.lengths, base.suppression, subject, f"{source} (stature {h * 1000:.0f} mm)")
    x0 = initpose.from_depth_only(obs[0][2], obs[0][3], base, K, dist)
    if x0 is None:
        raise BodyFitError(
            f"{source}: the first body frame shows too little at the hip row to place the pelvis; bone lengths "
            "from depth need the subject standing fully in view at the start (or pass --subject FILE)"
        )
    act = rf._ACT
    lo = np.r_[sk.LIMITS[act, 0], np.full(len(GROUPS), -0.4)]
    hi = np.r_[sk.LIMITS[act, 1], np.full(len(GROUPS), 0.4)]
    z0 = np.clip(np.r_[x0[act], np.zeros(len(GROUPS))], lo + 1e-6, hi - 1e-6)

    samples = sk.bone_samples(base, tuple(range(sk.NB)))  # fractions along the bones: valid for any length

    def res(z):
        x = x0.copy()
        x[act] = z[: act.size]
        dims = _scaled(base, z[act.size :])
        parts = [rf._residuals(x[None], dims, samples, o, dt, x, np.zeros(act.size), 0.15)[0] for o, dt, _, _ in obs]
        return np.concatenate(parts + [PRIOR * z[act.size :]])

    r = least_squares(res, z0, bounds=(lo, hi), max_nfev=60, diff_step=1e-3)
    dims = _scaled(base, r.x[act.size :])
    return sk.BodyDims(
        dims.lengths,
        dims.suppression,
        subject,
        f"{source} (stature {h * 1000:.0f} mm, fitted)",
        (
            f"bone lengths from depth alone: stature {h * 1000:.0f} mm from the silhouette, "
            f"{len(GROUPS)} length scales fitted to {len(obs)} standing frames",
        ),
    )


def convention_length(conv: dict, bone: str, anatomical_m: float) -> float:
    """The length (m) in convention ``conv`` ({group: (factor, offset m)}) of a bone whose anatomical length is given."""
    for g in GROUPS:
        if bone in g and g[0] in conv:
            f, o = conv[g[0]]
            return float(f) * anatomical_m + float(o)
    return anatomical_m


def in_convention(dims: sk.BodyDims, conv: dict, name: str = "") -> sk.BodyDims:
    """``dims`` (anatomical) in joint convention ``conv`` ({group's first bone: (factor, offset m)})."""
    if not conv:
        return dims
    L = [convention_length(conv, b, v) for b, v in zip(sk.BONE_NAMES, dims.lengths)]
    desc = ", ".join(f"{k} ×{f:.3f}{o * 1000:+.0f} mm" for k, (f, o) in conv.items())
    notes = dims.notes + (f"joint convention {name or 'custom'}: {desc}",)
    return sk.BodyDims(tuple(L), dims.suppression, dims.subject, f"{dims.source}, {name or 'custom'} joints", notes)


def session_convention(session: Path) -> str:
    """The joint convention of a session's reference skeleton if it declares a known one, else "anatomical"."""
    from tracker.inputs import reference_source

    src = reference_source(Path(session))
    return src if src in CONVENTIONS else "anatomical"


def centre_height(mask: np.ndarray, depth_mm: np.ndarray, K: np.ndarray) -> float:
    """Height (m) of the silhouette's median row above its lowest row, at the body's median depth: where
    the body's mass sits. Raised arms move little of it (a tenth of the silhouette); sitting moves all of it."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size < 10:
        return float("nan")
    v = np.nonzero(mask)[0]
    z = float(np.median(depth_mm[mask])) / 1000.0
    return (rows[-1] - float(np.median(v))) * z / K[1, 1]


def standing_start(statures: np.ndarray, centres: np.ndarray, sitting: float = 0.85, standing: float = 0.95) -> int:
    """Index of the first frame from which the subject stands, from the silhouette's height
    (:func:`stature`) and its mass centre's height (:func:`centre_height`) per frame ((N,) metres each,
    NaN: no body).

    The protocol starts a trial standing, and then this is 0. A trial that starts seated (UTD-MHAD's
    sit-to-stand) or crouched shows first bodies much lower than the body is later: the first three
    bodies' median stature *and* median centre height below ``sitting`` × their 75th percentile over
    the frames. Then the fit starts at the first frame where both are at least ``standing`` × it
    (risen, not rising). Both, because arms raised above the head make the silhouette taller by a
    fifth — a protocol trial that raises them for a third of its frames has its standing start at
    0.83 × the stature's 75th percentile — but lift the centre height only to 0.89 of it, while a seated
    start is at 0.78–0.83 of either (UTD-MHAD A24 subjects 1–2). 0 when no frame qualifies."""
    h, c = np.asarray(statures, float), np.asarray(centres, float)
    ok = np.flatnonzero(np.isfinite(h) & np.isfinite(c))
    if ok.size < 3:
        return 0
    ref_h, ref_c = float(np.percentile(h[ok], 75)), float(np.percentile(c[ok], 75))
    first = ok[:3]
    if float(np.median(h[first])) >= sitting * ref_h or float(np.median(c[first])) >= sitting * ref_c:
        return 0
    risen = ok[(h[ok] >= standing * ref_h) & (c[ok] >= standing * ref_c)]
    return int(risen[0]) if risen.size else 0


def dims_from_session(
    session: Path,
    K: np.ndarray,
    dist: np.ndarray | None,
    subject: str = "",
    n_frames: int = 10,
    convention: str | None = None,
    scan_frames: int = 300,
) -> sk.BodyDims:
    """:func:`fit` on ``n_frames`` depth frames of a session (and its background clip), in
    ``convention`` (a key of :data:`CONVENTIONS`; None: :func:`session_convention`): the first ones,
    or — when the first ``scan_frames`` show the subject not yet standing at the start
    (:func:`standing_start`, every 3rd frame's stature and centre height) — those from where the
    subject stands."""
    conv = session_convention(session) if convention is None else convention
    if conv not in CONVENTIONS:
        raise BodyFitError(f"joint convention {conv!r}: use one of {', '.join(CONVENTIONS)}")
    from capture import topics
    from capture.sessionreader import SessionReader
    from tracker.detect import foreground

    frames, bg = [], None
    with SessionReader(session) as r:
        if topics.BG_DEPTH in r.topics:
            from tracker.detect import background_model

            b = [f.image for f in r.iter_frames(topics.BG_DEPTH)]
            bg = background_model(np.stack(b)) if b else None
        heights, centres = [], []
        for i, f in enumerate(r.iter_frames(topics.DEPTH)):
            if i >= scan_frames:
                break
            if i % 3 == 0:
                mask, d = foreground(f.image, bg)
                body = mask.sum() >= 500
                heights.append(stature(mask, d, K) if body else float("nan"))
                centres.append(centre_height(mask, d, K) if body else float("nan"))
        start = 3 * standing_start(np.asarray(heights), np.asarray(centres))
        for i, f in enumerate(r.iter_frames(topics.DEPTH)):
            if i >= start:
                frames.append(f.image)
            if len(frames) >= n_frames:
                break
    dims = fit(frames[::3] if len(frames) >= 9 else frames, K, dist, bg, subject, f"{session}/capture.mcap")
    if start:
        h = np.asarray(heights)
        seen = h[np.isfinite(h) & np.isfinite(np.asarray(centres))]
        note = (
            f"the subject stands from depth frame {start} on (the first bodies' silhouette "
            f"{float(np.median(seen[:3])):.2f} m tall against {float(np.percentile(seen, 75)):.2f} m later): "
            "bones fitted there"
        )
        dims = replace(dims, notes=dims.notes + (note,))
    return in_convention(dims, CONVENTIONS[conv], conv)
