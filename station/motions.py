"""The thesis' 22 motions (Li 2013, §6.4.3, Table 6.2) with the operator's instruction text.

The station owns this table (it may not import labsim); the ids are the ones the
virtual lab and the session names use (``M01`` … ``M22``; ``M2`` is accepted as ``M02``).
"""

from __future__ import annotations

# Table 6.2, verbatim
THESIS_MOTIONS = {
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
CHAIR_MOTIONS = ("M20", "M21")
# §6.4.2: every motion starts from the initial pose of the skeleton model (Fig. 6.5)
INITIAL_POSE = (
    "Start and end in the initial pose: stand upright facing the Kinect, legs straight and hip-width"
    " apart, arms hanging at the sides slightly away from the body."
)


def normalise_motion(name: object) -> str | None:
    """'M2', 'm02', 'M02' -> 'M02'; None when it is no thesis motion."""
    s = str(name).strip().upper()
    if len(s) >= 2 and s[0] == "M" and s[1:].isdigit():
        key = f"M{int(s[1:]):02d}"
        if key in THESIS_MOTIONS:
            return key
    return None


def instruction(motion: str) -> str:
    """Default instruction text the station shows for a thesis motion."""
    text = f"{THESIS_MOTIONS[motion]}. {INITIAL_POSE}"
    if motion in CHAIR_MOTIONS:
        text += " Place the chair behind the subject first."
    return text
