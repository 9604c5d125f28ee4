"""The tracker's live skeleton in the recording preview (``kinlab record --preview … --track``).

A preview add-on (:func:`capture.preview.register_addon`, registered as ``"track"`` by
:mod:`station.cli`): capture never imports the tracker; this room, right of it, injects itself.

Where the work runs: a worker **process** of its own (``spawn``, niced by 10), so the tracker's
Python and numba work never holds the recorder's GIL nor outranks it for a core. The preview
thread calls :meth:`LiveTracker.offer` with each new depth frame it takes (its reduced rate);
``offer`` only puts the frame into a one-slot mailbox. A pump thread sends the newest frame to
the worker and waits for its answer; frames that arrive meanwhile replace each other in the
slot — they are *dropped to the tracker* (counted), never queued, never waited for.

What the worker does, with the tracker's public functions only:

1. background phase (``--background``): keeps the frames and takes their per-pixel median
   (:func:`tracker.detect.background_model`) when the trial starts;
2. the first trial frames that show a body (3): bone lengths from depth alone
   (:func:`tracker.bodyfit.fit`; when it fails, the default adult body of the measured
   stature is used and the status says so);
3. then :func:`tracker.runner.track` with ``init="auto"`` (:func:`tracker.initpose.auto`, no
   ground truth) over the frames it is given — the tracker's own runner, fed one frame at a time.

Output (chosen: 2-D annotations over the depth image, where the operator looks anyway):

- ``/preview/track`` (``foxglove.ImageAnnotations``): the 18 bones as a line list and the 14
  evaluation joints as points, in the pixels of ``/preview/depth`` (the preview's scale), with
  the depth frame's timestamp; green while tracked, orange when the tracker says a joint is out
  of view (status 4); an empty annotation while there is no skeleton;
- ``/preview/track/status`` (JSON): state (``waiting`` | ``background`` | ``body`` | ``tracking``
  | ``no_person`` | ``error``), tracker status of the frame, the 14 joints in metres (camera
  frame; null where unknown), frames offered / tracked / dropped to the tracker, tracked frames
  per second, latency (frame received by the recorder → skeleton logged), body source.

The device's intrinsics come from the recorder once the device is open (``preview.camera()``).
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from multiprocessing.process import BaseProcess

#: trial frames showing a body that the bone-length fit uses
BODY_FRAMES = 3
#: background frames kept for the worker (the newest; it may still be starting while the clip runs)
BACKGROUND_FRAMES = 8
STATES = ("waiting", "background", "body", "tracking", "no_person", "error")


def factory(preview) -> LiveTracker:  # noqa: ANN001 — a capture.preview.Preview
    return LiveTracker(preview)


class LiveTracker:
    """Preview add-on: the tracker's skeleton, as many frames as the worker keeps up with."""

    def __init__(self, preview, nice: int = 10) -> None:  # noqa: ANN001
        self.pv = preview
        self.nice = nice
        from collections import deque

        self._slot: tuple | None = None
        self._bg: deque = deque(maxlen=BACKGROUND_FRAMES)
        self._ev = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._proc: BaseProcess | None = None
        self.offered = 0
        self.tracked = 0  # frames the worker answered in the trial phase
        self.background = 0  # background frames it was given
        self.skeletons = 0  # frames with a skeleton
        self.state = "waiting"
        self.error = ""
        self.latency_ms: list[float] = []
        self._t_first = 0.0
        self._t_last = 0.0

    # the preview thread: must return at once
    def offer(self, image, t_ns: int, phase: str) -> None:  # noqa: ANN001
        self.offered += 1
        if phase == "background":  # kept (a reference, at most BACKGROUND_FRAMES): the worker may still be starting
            self._bg.append((image, int(t_ns), phase))
        else:
            self._slot = (image, int(t_ns), phase)
        self._ev.set()

    @property
    def dropped(self) -> int:
        """Frames offered that the worker never saw (it was busy)."""
        return max(0, self.offered - self.tracked - self.background - (self._slot is not None) - len(self._bg))

    def start(self) -> None:
        import foxglove
        from foxglove.channels import ImageAnnotationsChannel

        self._ann = ImageAnnotationsChannel("/preview/track")
        self._status = foxglove.Channel("/preview/track/status", message_encoding="json")
        self._thread = threading.Thread(target=self._pump, name="kinlab-livetrack", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._ev.set()
        if self._thread is not None:
            self._thread.join(5)
        if self._proc is not None:
            self._proc.join(2)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(2)

    def summary(self) -> str:
        import numpy as np

        lat = np.asarray(self.latency_ms) if self.latency_ms else np.zeros(0)
        med = f"{np.median(lat):.0f} ms" if lat.size else "n/a"
        err = f"; error: {self.error}" if self.error else ""
        return (
            f"live tracker ({self.state}): {self.skeletons} skeletons in {self.tracked} trial frames given to it"
            f" ({self.fps():.1f} /s), {self.background} background frames, {self.dropped} frames dropped to it"
            f" (busy); latency median {med}{err}"
        )

    def fps(self) -> float:
        dt = self._t_last - self._t_first
        return (self.tracked - 1) / dt if self.tracked > 1 and dt > 0 else 0.0

    # ------------------------------------------------------------------ pump thread
    def _camera(self):
        while not self._stop.is_set():
            info = self.pv.camera() if self.pv.camera is not None else None
            if info is not None:
                return info
            self._stop.wait(0.1)
        return None

    def _pump(self) -> None:
        import multiprocessing as mp

        info = self._camera()
        if info is None:
            return
        if info.K is None:
            self._fail("the device reports no intrinsics: no skeleton without them")
            return
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=worker_main,
            args=(child, tuple(map(tuple, info.K)), tuple(info.D or (0.0,) * 5), self.nice),
            name="kinlab-livetrack-worker",
            daemon=True,
        )
        self._proc.start()
        child.close()
        try:
            while not self._stop.is_set():
                self._ev.wait(0.5)
                self._ev.clear()
                if self._bg:
                    item = self._bg.popleft()
                    self._ev.set()
                else:
                    item, self._slot = self._slot, None
                if item is None:
                    continue
                image, t_ns, phase = item
                parent.send((phase, t_ns, image))
                while not parent.poll(0.2):
                    if self._stop.is_set() or not self._proc.is_alive():
                        break
                else:
                    self._publish(parent.recv(), t_ns, phase)
                    continue
                if not self._proc.is_alive() and not self._stop.is_set():
                    self._fail(f"the tracker's worker process ended (exit code {self._proc.exitcode})")
                break
        except (OSError, EOFError) as exc:
            self._fail(f"the tracker's worker process is gone ({exc})")
        finally:
            try:
                parent.send(None)
            except (OSError, BrokenPipeError):
                pass

    def _fail(self, text: str) -> None:
        self.state, self.error = "error", text
        self._log_status({"state": "error", "error": text})

    def _log_status(self, d: dict) -> None:
        try:
            self._status.log(json.dumps(d))
        except Exception:
            pass

    def _publish(self, res: dict, t_ns: int, phase: str) -> None:
        now = time.time_ns()
        self.state = res["state"]
        if res["state"] == "error":
            self.error = res.get("error", "")
        if phase == "background":
            self.background += 1
        else:
            self.tracked += 1
            self._t_last = time.monotonic()
            if self.tracked == 1:
                self._t_first = self._t_last
        px = res.get("pixels")
        if px is not None:
            self.skeletons += 1
        try:
            self._ann.log(skeleton_annotations(px, res.get("status", 0), t_ns, self.pv.scale), log_time=t_ns)
        except Exception:
            pass
        self.latency_ms.append((time.time_ns() - t_ns) / 1e6)
        self._log_status(
            {
                "state": res["state"],
                "error": res.get("error", ""),
                "status": res.get("status"),
                "joints_m": res.get("joints"),
                "body": res.get("body", ""),
                "frame_t_ns": t_ns,
                "offered": self.offered,
                "tracked": self.tracked,
                "background": self.background,
                "skeletons": self.skeletons,
                "dropped": self.dropped,
                "fps": self.fps(),
                "latency_ms": (now - t_ns) / 1e6,
            }
        )


def skeleton_annotations(pixels, status: int, t_ns: int, scale: float):  # noqa: ANN001
    """foxglove ImageAnnotations of one skeleton: pixels (19, 2) full-resolution model points (the
    tracker's POINTS order) or None (an empty annotation), drawn at the preview's ``scale``."""
    from foxglove.messages import Color, ImageAnnotations, Point2, PointsAnnotation, PointsAnnotationType, Timestamp

    ts = Timestamp(t_ns // 10**9, t_ns % 10**9)
    if pixels is None:
        return ImageAnnotations(timestamp=ts)
    from tracker import skeleton as sk

    col = Color(r=1.0, g=0.55, b=0.0, a=1.0) if status == 4 else Color(r=0.1, g=1.0, b=0.2, a=1.0)

    def pt(i: int) -> Point2:
        return Point2(x=float(pixels[i][0]) * scale, y=float(pixels[i][1]) * scale)

    ok = [p[0] >= 0 and p[1] >= 0 for p in pixels]  # behind the camera: -1
    bones = [q for _, a, b, *_ in sk.BONES if ok[sk.PT[a]] and ok[sk.PT[b]] for q in (pt(sk.PT[a]), pt(sk.PT[b]))]
    joints = [pt(int(i)) for i in sk.EVAL_INDEX if ok[int(i)]]
    return ImageAnnotations(
        timestamp=ts,
        points=[
            PointsAnnotation(
                timestamp=ts, type=PointsAnnotationType.LineList, points=bones, outline_color=col, thickness=2.0
            ),
            PointsAnnotation(
                timestamp=ts, type=PointsAnnotationType.Points, points=joints, outline_color=col, thickness=5.0
            ),
        ],
    )


# ---------------------------------------------------------------------- worker process
def worker_main(conn, K, D, nice: int = 10) -> None:  # noqa: ANN001 — a multiprocessing Connection
    """The tracker, one frame per message: (phase, t_ns, depth (H, W) uint16 mm) -> a result dict;
    None ends it."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    try:
        os.nice(nice)
    except OSError:
        pass
    try:
        _Worker(conn, K, D).run()
    except (EOFError, OSError, KeyboardInterrupt):
        pass


class _Worker:
    def __init__(self, conn, K, D) -> None:  # noqa: ANN001
        import numpy as np

        self.conn = conn
        self.K = np.asarray(K, float)
        self.D = np.asarray(D, float)
        self.bg_frames: list = []
        self.body_frames: list = []
        self.background: np.ndarray | None = None
        self.body = ""
        self.pending: tuple | None = None  # the trial frame that started tracking, not yet answered

    def run(self) -> None:
        import numpy as np

        from tracker import detect, runner
        from tracker.inputs import Inputs

        while True:  # background and body phases: answer each frame here
            msg = self.conn.recv()
            if msg is None:
                return
            phase, t_ns, depth = msg
            if phase == "background":
                self.bg_frames.append(depth)
                self.conn.send({"state": "background"})
                continue
            if self.background is None and self.bg_frames:
                self.background = detect.background_model(np.stack(self.bg_frames))
                self.bg_frames = []
            mask, _ = detect.foreground(depth, self.background)
            if mask.sum() < 500:
                self.conn.send({"state": "no_person"})
                continue
            self.body_frames.append(depth)
            if len(self.body_frames) < BODY_FRAMES:
                self.conn.send({"state": "body"})
                continue
            dims = self._dims()
            self.pending = (t_ns, depth)
            break
        inp = Inputs(
            session=Path("<live preview>"),
            K=self.K,
            dist=self.D,
            dims=dims,
            background=self.background,
            gt=None,
            n_depth=0,
            calibration="device intrinsics",
            subject_file="",
        )
        runner.track(inp, self._frames(), runner.TrackOptions(init="auto"), on_frame=self._answer)

    def _dims(self):
        from tracker import bodyfit
        from tracker import skeleton as sk

        try:
            dims = bodyfit.fit(self.body_frames, self.K, self.D, self.background, source="depth (live preview)")
            self.body = dims.source
        except bodyfit.BodyFitError as exc:
            from tracker.detect import foreground

            mask, d = foreground(self.body_frames[-1], self.background)
            h = bodyfit.stature(mask, d, self.K)
            h = h if 1.0 <= h <= 2.3 else 1.75
            dims = sk.default_dims(h)
            self.body = f"default adult of {h:.2f} m (bone lengths from depth failed: {exc})"
        return dims

    def _frames(self):
        from types import SimpleNamespace

        n = 0
        while True:
            if self.pending is not None:
                (t_ns, depth), self.pending = self.pending, None
            else:
                msg = self.conn.recv()
                if msg is None:
                    return
                _, t_ns, depth = msg
            n += 1
            yield SimpleNamespace(sequence=n, stamp_ns=t_ns, image=depth)

    def _answer(self, f, det, P, st) -> None:  # noqa: ANN001 — tracker.runner.track's on_frame
        import numpy as np

        from tracker import detect
        from tracker import skeleton as sk

        if st in (0, 3, 4) and np.isfinite(P).all():
            px = detect.project(P, self.K, self.D)
            J = P[sk.EVAL_INDEX]
            res = {
                "state": "tracking",
                "status": int(st),
                "pixels": np.nan_to_num(px, nan=-1.0).tolist(),
                "joints": [[round(float(v), 4) for v in j] for j in J],
            }
        else:
            res = {"state": "no_person" if st == 1 else "tracking", "status": int(st)}
        res["body"] = self.body
        self.conn.send(res)
