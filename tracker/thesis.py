"""Published values of the thesis, for side-by-side tables (Li 2013).

Table 6.2: the 22 motions, each with its description (the text the station shows the subject).

Table 6.3: Overall Average Error (cm) per motion (M1–M22) and subject (S1–S5), 110 real
videos; overall mean 10.7 cm, std 3.1 cm. Transcribed from the seed text, whose OCR scrambled
parts of the table: the columns M5–M22 are as printed (S1…S5); M1–M4 were rebuilt from the
subjects' rows and checked against the printed motion means and standard deviations;
where a column and a row disagree (M7, M8, M13 for S4) the row value is used (the printed
means support it).
"""

from __future__ import annotations

MOTIONS = tuple(f"M{i}" for i in range(1, 23))
SUBJECTS = ("S1", "S2", "S3", "S4", "S5")

TABLE_6_2 = {  # motion: its description, verbatim (§6.4.3)
    "M1": "Raise arms sideways without touching hands above head",
    "M2": "Raise arms sideways touching hands above head",
    "M3": "Raise arms to the front",
    "M4": "Punch using two hands, one after the other",
    "M5": "Cross two arms in front of chest",
    "M6": "Bend waist side to side, keeping arms in initial pose",
    "M7": "Put hands on hips, and bend waist side to side",
    "M8": "Bend waist forward, keeping arms in initial pose",
    "M9": "Put hands on hips, and bend waist forward",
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

TABLE_6_3 = {  # motion: (S1, S2, S3, S4, S5) in cm
    "M1": (7.4, 7.5, 7.2, 6.4, 6.8),
    "M2": (6.8, 9.3, 7.8, 7.2, 7.6),
    "M3": (6.8, 10.2, 7.5, 6.7, 11.8),
    "M4": (14.8, 13.1, 8.4, 8.9, 10.1),
    "M5": (12.1, 19.8, 11.9, 8.1, 14.9),
    "M6": (7.1, 9.0, 9.1, 7.5, 6.7),
    "M7": (12.1, 12.7, 11.8, 9.9, 10.4),
    "M8": (8.1, 9.6, 8.3, 9.0, 8.6),
    "M9": (11.6, 12.4, 9.6, 10.6, 11.1),
    "M10": (9.6, 10.2, 7.9, 8.5, 8.8),
    "M11": (7.8, 8.7, 9.4, 7.3, 8.0),
    "M12": (9.4, 11.9, 10.8, 7.8, 10.1),
    "M13": (7.8, 8.2, 8.5, 7.6, 11.1),
    "M14": (11.6, 21.2, 18.6, 12.4, 18.6),
    "M15": (17.4, 11.6, 9.0, 10.0, 11.9),
    "M16": (8.4, 9.2, 11.4, 11.9, 12.2),
    "M17": (9.4, 14.0, 8.3, 12.6, 9.6),
    "M18": (13.8, 15.8, 10.0, 16.1, 19.7),
    "M19": (8.2, 12.1, 8.3, 11.4, 10.0),
    "M20": (12.6, 13.7, 8.5, 14.5, 12.4),
    "M21": (12.4, 15.3, 11.8, 9.7, 13.1),
    "M22": (13.1, 14.6, 8.1, 12.2, 12.3),
}
OAE_MEAN_CM = 10.7
OAE_STD_CM = 3.1
#: Table 5.1: precision / recall of endpoint detection (ch. 5, TOF camera, LSC + learned models)
TABLE_5_1 = {"head": (0.87, 0.91), "hand": (0.80, 0.82), "foot": (0.99, 0.91)}


def motion_mean(m: str) -> float:
    v = TABLE_6_3[m]
    return sum(v) / len(v)


def normalise_motion(m: str) -> str:
    """'M02' → 'M2'."""
    m = m.strip().upper()
    return f"M{int(m[1:])}" if m.startswith("M") and m[1:].isdigit() else m
