"""Copy one session MCAP file into a release: cleaned metadata, cleaned message strings, colour handled.

Read with capture's :class:`~capture.sessionreader.SessionReader`, written with its
:class:`~capture.sessionwriter.SessionWriter` (so the copy is an ordinary kinlab session file: same
topics, types, log/publish times and sequences; depth images byte for byte). Metadata records go
through :func:`dataset.deident.clean_metadata`, every message through
:func:`dataset.deident.clean_message`; attachments are not published. Images on a colour topic are
handed to ``colour(frame_msg, image) -> image | None`` (None: the frame is not published).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from capture import msgs, topics
from dataset.deident import Change, clean_message, clean_metadata

COLOUR_TOPICS = (topics.COLOR, topics.BG_COLOR)


def copy_session_file(
    src: Path,
    dst: Path,
    label: str,
    pseudonym: Callable[[str], str],
    secrets: re.Pattern | None,
    colour: Callable[[str, object, np.ndarray], np.ndarray | None] | None = None,
    final_metadata: Callable[[], dict[str, dict[str, str]]] | None = None,
    tick: Callable[[], None] | None = None,
) -> list[Change]:
    """Write the cleaned copy of ``src`` to ``dst`` (must not exist); returns every change made.
    ``label`` names the file in the changes (``P031_M02_T1/capture.mcap``); ``final_metadata()``:
    records added after the messages (e.g. the export's own counts)."""
    from capture.images import image_array
    from capture.sessionreader import SessionReader
    from capture.sessionwriter import SessionWriter

    changes: list[Change] = []
    msg_hits: dict[tuple[str, str, str], int] = {}
    # split_images: a released capture keeps the recorder's layout (images in chunks of their own)
    with SessionReader(src) as r, SessionWriter(dst, compression="zstd", fsync=False, split_images=True) as w:
        for name, data in sorted(r.metadata.items()):
            clean, ch = clean_metadata(label, name, data, pseudonym, secrets)
            changes += ch
            if clean:
                w.add_metadata(name, clean)
        for a in r.attachments():
            changes.append(Change(label, "attachment", a[0], "removed", "attachments are not published"))
        for m in r.iter_messages():
            if colour is not None and m.topic in COLOUR_TOPICS and m.typename == "sensor_msgs/msg/Image":
                img = colour(m.topic, m, image_array(m.msg))
                if img is not None:
                    w.write_image(
                        m.topic,
                        img,
                        encoding=m.msg.encoding,
                        stamp_ns=msgs.time_ns(m.msg.header.stamp),
                        log_time_ns=m.log_time_ns,
                        sequence=m.sequence,
                        frame_id=m.msg.header.frame_id,
                    )
            else:
                msg, hits = clean_message(m.msg, secrets)
                for path, why in hits:
                    k = (m.topic, path, why)
                    msg_hits[k] = msg_hits.get(k, 0) + 1
                w.write(
                    m.topic,
                    m.typename,
                    msg,
                    log_time_ns=m.log_time_ns,
                    publish_time_ns=m.publish_time_ns,
                    sequence=m.sequence,
                )
            if tick is not None:
                tick()
        for name, data in (final_metadata() if final_metadata is not None else {}).items():
            w.add_metadata(name, data)
    for (topic, path, why), n in sorted(msg_hits.items()):
        changes.append(Change(label, f"messages {topic} ({n})", path, "rewritten", f"emptied: {why}"))
    return changes
