"""Writes the Foxglove layouts of docs/foxglove/ with foxglove-sdk's layout builder (foxglove.layouts).

    .venv/bin/python docs/foxglove/make_layouts.py

Import a layout in Foxglove: Layouts (top bar) -> Import from file. Topics: capture/topics.py,
postproc and tracker outputs (docs/session-format.md).
"""

from __future__ import annotations

from pathlib import Path

import foxglove.layouts as fl

HERE = Path(__file__).resolve().parent


def image(
    topic: str, title: str, calib: str | None = None, colormap: bool = False, annotations: tuple[str, ...] = ()
) -> fl.ImagePanel:
    ann = {t: fl.ImageAnnotationSettings(visible=True) for t in annotations} or None
    mode = fl.ImageModeConfig(image_topic=topic, calibration_topic=calib, annotations=ann)
    if colormap:  # depth 16UC1 in mm: a colour map over 0.5-4.5 m
        mode = fl.ImageModeConfig(
            image_topic=topic,
            calibration_topic=calib,
            color_mode="colormap",
            color_map="turbo",
            min_value=500.0,
            max_value=4500.0,
        )
    return fl.ImagePanel(config=fl.ImageConfig(image_mode=mode), title=title)


def raw(topic: str, title: str) -> fl.RawMessagesPanel:
    return fl.RawMessagesPanel(config=fl.RawMessagesConfig(topic_path=topic), title=title)


def row(*items, proportions=None) -> fl.SplitContainer:
    props = proportions or [1] * len(items)
    return fl.SplitContainer(
        direction="row", items=[fl.SplitItem(proportion=p, content=c) for c, p in zip(items, props)]
    )


def col(*items, proportions=None) -> fl.SplitContainer:
    props = proportions or [1] * len(items)
    return fl.SplitContainer(
        direction="column", items=[fl.SplitItem(proportion=p, content=c) for c, p in zip(items, props)]
    )


LAYOUTS = {
    # a recorded trial: capture.mcap
    "capture": fl.Layout(
        content=col(
            row(
                image("/kinect/color/image_raw", "colour", "/kinect/color/camera_info"),
                image(
                    "/kinect/depth/image_raw",
                    "depth (mm, registered to colour)",
                    "/kinect/depth/camera_info",
                    colormap=True,
                ),
            ),
            row(
                raw("/kinlab/events", "session events"),
                raw("/mocap/sync", "MOCAP sync events"),
                raw("/kinlab/drops", "drop ledger"),
            ),
            proportions=[3, 1],
        )
    ),
    # capture.mcap + groundtruth.mcap opened together
    "groundtruth": fl.Layout(
        content=row(
            fl.ThreeDeePanel(
                config=fl.ThreeDeeConfig(follow_tf="kinect_color_optical_frame"),
                title="markers and joints (/groundtruth/*_viz)",
            ),
            col(
                image("/kinect/color/image_raw", "colour", "/kinect/color/camera_info"),
                raw("/groundtruth/joints", "joints"),
            ),
            proportions=[2, 1],
        )
    ),
    # capture.mcap + tracking.mcap (+ groundtruth.mcap)
    "tracking": fl.Layout(
        content=row(
            fl.ThreeDeePanel(
                config=fl.ThreeDeeConfig(follow_tf="kinect_color_optical_frame"),
                title="tracked skeleton (/tracker/skeleton) and ground truth",
            ),
            col(
                image("/kinect/depth/image_raw", "depth", "/kinect/depth/camera_info", colormap=True),
                raw("/tracker/detections", "detections"),
            ),
            proportions=[2, 1],
        )
    ),
    # the live preview of kinlab record --preview [--track] / kinlab station (the skeleton, /preview/track,
    # drawn over the live depth; its channels exist only with --track)
    "live-preview": fl.Layout(
        content=col(
            row(
                image("/preview/color", "live colour"),
                image("/preview/depth", "live depth (colour-mapped) + live skeleton", annotations=("/preview/track",)),
            ),
            row(
                raw("/preview/status", "recorder status (frames, drops, buffer)"),
                raw("/preview/track/status", "live tracker (--track): state, joints, rate, latency"),
            ),
            proportions=[3, 1],
        )
    ),
}


def main() -> None:
    for name, layout in LAYOUTS.items():
        (HERE / f"{name}.json").write_text(layout.to_json() + "\n")
        print(HERE / f"{name}.json")


if __name__ == "__main__":
    main()
