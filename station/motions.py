"""The thesis' 22 motions (Li 2013, §6.4.3, Table 6.2) with the operator's instruction text.

The table is the thesis' (:data:`tracker.thesis.TABLE_6_2`); the ids are the ones the
virtual lab and the session names use (``M01`` … ``M22``; ``M2`` is accepted as ``M02``).
"""

from __future__ import annotations

from tracker.thesis import TABLE_6_2

# Table 6.2, verbatim (owned by tracker.thesis), keyed by the session names' ids M01 ... M22
THESIS_MOTIONS = {f"M{int(m[1:]):02d}": text for m, text in TABLE_6_2.items()}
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
