"""OpenCV's face detector as a second opinion beside the head joint (docs/publishing.md).

Two OpenCV detectors can serve: the Haar cascade (``cv2.CascadeClassifier`` with
``haarcascade_frontalface_default.xml``: OpenCV 4; the XML ships in ``cv2.data.haarcascades`` or
Debian's ``opencv-data``) and YuNet (``cv2.FaceDetectorYN``: OpenCV ≥ 4.8, needs its ONNX model
file). The opencv-python-headless 5.x wheel has neither a cascade classifier (removed from
OpenCV 5's objdetect) nor a YuNet model, so :func:`load_detector` says which one it found and, when
none, why — the export then relies on the head joint alone and says so in its report.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

CASCADE = "haarcascade_frontalface_default.xml"
CASCADE_DIRS = ("/usr/share/opencv4/haarcascades", "/usr/share/opencv/haarcascades")

Detector = Callable[[np.ndarray], list[tuple[float, float, float, float]]]


def load_detector(model: Path | None = None) -> tuple[Detector | None, str]:
    """(detect(rgb (H, W, 3) uint8) -> [(x, y, w, h) px], description) or (None, why none)."""
    import cv2

    from dataset.errors import ExportError

    if model is not None:
        m = Path(model)
        if not m.is_file():
            raise ExportError(f"--face-model {m}: no such file (a YuNet .onnx model for cv2.FaceDetectorYN)")
        if not hasattr(cv2, "FaceDetectorYN"):
            raise ExportError(f"--face-model {m}: this OpenCV ({cv2.__version__}) has no FaceDetectorYN")
        try:
            det = cv2.FaceDetectorYN.create(str(m), "", (640, 480), 0.6, 0.3, 50)
        except cv2.error as exc:
            raise ExportError(f"--face-model {m}: OpenCV cannot load it ({str(exc).strip()[:200]})") from None

        def yunet(rgb: np.ndarray) -> list[tuple[float, float, float, float]]:
            h, w = rgb.shape[:2]
            det.setInputSize((w, h))
            _, faces = det.detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            return [] if faces is None else [(float(f[0]), float(f[1]), float(f[2]), float(f[3])) for f in faces]

        return yunet, f"OpenCV FaceDetectorYN ({m.name})"
    if hasattr(cv2, "CascadeClassifier"):
        dirs = [getattr(getattr(cv2, "data", None), "haarcascades", "")] + list(CASCADE_DIRS)
        for d in dirs:
            p = os.path.join(d, CASCADE) if d else ""
            if p and os.path.isfile(p):
                cc = cv2.CascadeClassifier(p)

                def haar(rgb: np.ndarray, cc=cc) -> list[tuple[float, float, float, float]]:
                    g = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
                    return [
                        (float(a), float(b), float(c), float(d))
                        for a, b, c, d in cc.detectMultiScale(g, 1.1, 4, minSize=(20, 20))
                    ]

                return haar, f"OpenCV CascadeClassifier ({CASCADE})"
        return None, f"no face detector: OpenCV {cv2.__version__} has no {CASCADE} (install opencv-data)"
    return None, (
        f"no face detector: OpenCV {cv2.__version__} has no CascadeClassifier (removed in OpenCV 5) and no "
        "YuNet model was given (--face-model FILE.onnx); the head joint alone decides the blur"
    )
