"""The human-readable files of a release: README.md, the default LICENCE notice, the trials index CSV."""

from __future__ import annotations

import csv
import io

INDEX_FIELDS = (
    "trial",
    "subject",
    "motion",
    "trial_number",
    "depth_frames",
    "duration_s",
    "colour_frames_published",
    "colour_frames_dropped",
    "groundtruth",
    "tracking",
    "mocap",
    "oae_cm",
    "mocap_quality",
)


def index_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=INDEX_FIELDS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k) for k in INDEX_FIELDS})
    return buf.getvalue()


def licence_text() -> str:
    return (
        "No licence was chosen for this release.\n\n"
        "Until the lab that recorded it publishes one, all rights are reserved: do not redistribute.\n"
        "(The lab: export again with `kinlab dataset export ROOT OUT --licence FILE`, e.g. the text of\n"
        "CC BY 4.0.)\n"
    )


def _motions(trials: list[dict]) -> str:
    from tracker.thesis import MOTIONS
    from tracker.thesis import TABLE_6_2 as titles

    seen = sorted({t["motion"] for t in trials}, key=lambda m: (MOTIONS.index(m) if m in MOTIONS else 99, m))
    rows = []
    for m in seen:
        n = sum(1 for t in trials if t["motion"] == m)
        rows.append(f"| {m} | {titles.get(m, '')} | {n} |")
    return "| motion | title | trials |\n|---|---|---|\n" + "\n".join(rows)


def readme_text(trials: list[dict], report: dict) -> str:
    subjects = sorted({t["subject"] for t in trials})
    colour = {
        "blur": "colour frames with the subject's head pixelated (blocks of 16 px or more over the whole head "
        "box); frames where no head position was known are not published (see export_report.json)",
        "drop": "no colour frames (depth only)",
        "keep": "colour frames as recorded (faces visible: published with the subjects' consent)",
    }[report["colour"]]
    ex = trials[0]["trial"] if trials else "P000_M02_T1"
    return f"""# Kinect v1 + MOCAP human-motion dataset (kinlab release)

{len(trials)} trials of {len(subjects)} subjects ({", ".join(subjects)}; pseudonyms), recorded with a
Kinect v1 (640 × 480 depth registered to colour, 30 fps, OpenNI2) while a marker-based motion-capture
system (MOCAP, ~200 Hz) recorded the ground truth, as in Li (2013), *Human motion tracking from
depth images*, §6.4. Made with kinlab (`kinlab dataset export`); colour: {colour}.

## Layout

```
README.md  LICENCE  SHA256SUMS  trials.csv  trials.json  export_report.json
{ex}/            one folder per trial: PSEUDONYM_MOTION_TTRIAL
  capture.mcap         Kinect depth (16UC1, mm, unchanged) + colour (rgb8), camera info, frame stamps, sync events
  groundtruth.mcap     joints (14, camera frame, m) at Kinect frame times, cleaned labelled markers
  tracking.mcap        kinlab's tracker: tracked joints, body-part detections (where present)
  calibration.yaml     colour camera (ROS camera_info layout) and T_world_camera (MOCAP world, mm)
  subject.yaml         bone lengths and depth suppression (mm) of the subject
  mocap.trc            the MOCAP system's marker export (where the lab recorded TRC)
```

All MCAP files use the ROS 2 profile (CDR messages; standard `sensor_msgs/Image`, `CameraInfo`,
`tf2_msgs/TFMessage`, `visualization_msgs/MarkerArray`, and kinlab's own `kinlab_msgs/*` whose
definitions are embedded in each file). Joint order: H N RS LS RE LE RW LW RH LH RK LK RA LA.

## Motions

{_motions(trials)}

## Reading a trial

Python (`pip install mcap mcap-ros2-support`):

```python
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

with open("{ex}/groundtruth.mcap", "rb") as f:
    for schema, channel, message, joints in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
        topics=["/groundtruth/joints"]
    ):
        print(joints.kinect_frame, list(zip(joints.names, joints.x, joints.y, joints.z)))
```

With kinlab: `SessionReader("{ex}").iter_frames("depth")` (capture.session).

Foxglove: open `capture.mcap`, `groundtruth.mcap` and `tracking.mcap` of one trial together
(*Open local file(s)*, select all three); the image panels show `/kinect/depth/image_raw` and
`/kinect/color/image_raw`, the 3D panel `/groundtruth/joints_viz` and `/tracker/skeleton`.

## Integrity

`sha256sum -c SHA256SUMS` in this folder checks every file; `kinlab dataset verify .` also opens and
decodes every trial and checks the de-identification.

## De-identification

Subject ids are replaced by pseudonyms; operator, host names, device serials, free-text notes and file
paths are removed from every metadata record and message (`export_report.json` lists every field
removed or rewritten, and every colour frame not published and why). Face detector: {report["face_detector"]}.

## Citation

Cite the dataset as given by the lab that published it, and the method:
Li, *Human motion tracking from depth images* (thesis, 2013).
"""
