"""Benchmark of the recorder (issue 2): bounded memory at 30 Hz, unthrottled rate, vs the thesis design.

Three measurements, each in its own process (so peak RSS figures do not mix):

1. ``realtime``  pattern device, 30 Hz, 640x480 depth + colour, zstd, for --minutes:
   dropped / late frames, RSS sampled every second (reported at 1, 5, 10 min and
   the peak up to each mark), CPU share of the writer and grab threads.
2. ``burst``     pattern device unthrottled (fps=0) for --burst-seconds, per
   compression (zstd, lz4, none): sustained frame-pair rate as a multiple of real
   time (30 pairs/s) and file size / raw size.
3. ``thesis``    the thesis design (§6.4.1): every frame kept in RAM during the
   trial, written after (same pattern frames, --thesis-seconds of 30 Hz worth),
   peak RSS and the write-after time.

    .venv/bin/python bench/record.py --minutes 10          # the full run
    .venv/bin/python bench/record.py --minutes 1 --burst-seconds 10 --thesis-seconds 20   # short
    .venv/bin/python bench/record.py --minutes 10 --only-realtime --preview --track   # + live skeleton
    .venv/bin/python bench/record.py --minutes 10 --only-realtime --loop-sim          # its baseline

``--preview`` adds the live preview (5 Hz per stream) and a Foxglove WebSocket client in another
process; ``--track`` also the station room's live tracker (``kinlab record --track``), on a 30 Hz
device that loops a short virtual-lab trial (a person to track; ``--loop-sim`` is that device without
any preview); ``--codec-cost`` only compares the two kinds of frames' zstd cost.

The burst is measured for ``zstd`` (as shipped: level 1), ``zstd:3`` (mcap's
own default level, for comparison), ``lz4`` and ``none``; ``--compression``
sets the codec of the 30 Hz run (default ``zstd``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

RAW_PAIR = 640 * 480 * 2 + 640 * 480 * 3


def _machine() -> str:
    cpu = ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.node()} {os.cpu_count()} cores {cpu}; load {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}"


class _Sampler:
    """RSS every ``period`` s, in a daemon thread."""

    def __init__(self, period: float = 1.0) -> None:
        import psutil

        self.proc = psutil.Process()
        self.period = period
        self.samples: list[tuple[float, int]] = []
        self._stop = threading.Event()
        self.t0 = time.monotonic()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.samples.append((time.monotonic() - self.t0, self.proc.memory_info().rss))
            self._stop.wait(self.period)

    def stop(self) -> None:
        self._stop.set()
        self._t.join()
        self.samples.append((time.monotonic() - self.t0, self.proc.memory_info().rss))

    def peak(self, until_s: float | None = None) -> int:
        return max(r for t, r in self.samples if until_s is None or t <= until_s)

    def at(self, t_s: float) -> int:
        return min(self.samples, key=lambda s: abs(s[0] - t_s))[1]


def _thread_cpu(threads: dict) -> dict[str, float]:
    import psutil

    by_id = {t.id: t.user_time + t.system_time for t in psutil.Process().threads()}
    return {name: by_id.get(th.native_id, float("nan")) for name, th in threads.items()}


class _ThreadCPU:
    """Last seen CPU seconds of the recorder's threads (read every 0.5 s while they live)."""

    def __init__(self, rec) -> None:
        self.rec = rec
        self.extra: dict = {}  # name -> thread, besides the recorder's own
        self.cpu: dict[str, float] = {}
        self._done = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._done.wait(0.5):
            if self.rec.threads:
                th = {**self.rec.threads, **self.extra}
                self.cpu.update({k: v for k, v in _thread_cpu(th).items() if v == v})

    def stop(self) -> dict[str, float]:
        self._done.set()
        self._t.join()
        return self.cpu


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


PREVIEW_TOPICS = ["/preview/depth", "/preview/color", "/preview/status"]
TRACK_TOPICS = ["/preview/track", "/preview/track/status"]


def _client(port: int, seconds: float, topics: list[str]) -> subprocess.Popen:
    """A Foxglove WebSocket client in a process of its own (tests/capture/foxglove_client.py) that
    subscribes to the preview and prints, per topic, the count, the rate (messages per second over the
    span it received) and the latency (its receive time - the message's log time: the time the recorder
    received the frame, for the images and the skeleton annotations)."""
    code = (
        "import json, sys, numpy as np; sys.path.insert(0, sys.argv[1]); from foxglove_client import collect;"
        "r = collect(f'ws://127.0.0.1:{sys.argv[2]}', sys.argv[4].split(','), float(sys.argv[3]));"
        "m = r['messages'];"
        "st = lambda v: {'n': len(v), 'rate_hz': (len(v) - 1) / ((v[-1][0] - v[0][0]) / 1e9) if len(v) > 1 else 0.0,"
        " 'latency_ms_median': float(np.median([(a - b) / 1e6 for a, b, _ in v])) if v else None,"
        " 'latency_ms_p95': float(np.percentile([(a - b) / 1e6 for a, b, _ in v], 95)) if v else None};"
        "out = {'topics': {k: st(v) for k, v in m.items()}};"
        "lat = np.array([(a - b) / 1e6 for a, b, _ in m['/preview/depth'] + m['/preview/color']]);"
        "span = [(x[-1][0] - x[0][0]) / 1e9 for x in m.values() if len(x) > 1];"
        "ts = [json.loads(p) for _, _, p in m.get('/preview/track/status', [])];"
        "out['track_states'] = {s: sum(t['state'] == s for t in ts) for s in {t['state'] for t in ts}};"
        "out['track_last'] = {k: ts[-1].get(k) for k in ('state', 'offered', 'tracked', 'skeletons', 'dropped', 'fps',"
        " 'body', 'error')} if ts else None;"
        "print(json.dumps({'n': {k: len(v) for k, v in m.items()}, 'span_s': max(span) if span else 0,"
        " 'latency_ms_median': float(np.median(lat)) if lat.size else None,"
        " 'latency_ms_p95': float(np.percentile(lat, 95)) if lat.size else None, **out}))"
    )
    return subprocess.Popen(
        [sys.executable, "-c", code, str(REPO / "tests" / "capture"), str(port), str(seconds), ",".join(topics)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


#: the virtual lab's trial looped by the --track run (a person who moves, for the live tracker)
TRACK_SIM = dict(subject="S1", motion="M02", trial=1, seconds=4.0, background=1.0, seed=3)


def _loop_device():
    """A 30 Hz device (the pattern device's real-time pacing and fresh buffers) whose frames are a short
    virtual-lab trial rendered once: its empty room until the trial starts (the background clip), then
    the trial's frames in a loop. The sim device itself renders ~6 frames/s here, too slow for 30 Hz."""
    import dataclasses

    import numpy as np

    from capture.devices.pattern import PatternDevice
    from capture.devices.sim import SimDevice, make_trial_world

    class LoopDevice(PatternDevice):
        def open(self):
            super().open()
            world = make_trial_world(**TRACK_SIM)
            sim = SimDevice(world)
            info = sim.open()
            pools: dict[str, tuple[list, list]] = {"background": ([], []), "trial": ([], [])}
            for kf in world.kinect_frames():
                d, c = pools["background" if kf.phase == "background" else "trial"]
                d.append(kf.depth)
                c.append(kf.rgb)
            self.pools = {k: (np.stack(d), np.stack(c)) for k, (d, c) in pools.items() if d}
            for d, c in self.pools.values():
                d.setflags(write=False)
                c.setflags(write=False)
            self._use("background" if "background" in self.pools else "trial")
            spec = ",".join(f"{k}={v}" for k, v in TRACK_SIM.items())
            return dataclasses.replace(info, uri=f"loop of sim:{spec} at 30 Hz", fps=30.0)

        def _use(self, phase: str) -> None:
            self._depth, self._color = self.pools[phase]
            self.pool_n = len(self._depth)

        def begin_trial(self):
            self._use("trial")
            return None

    return LoopDevice("fps=30")


def codec_cost(passes: int = 3) -> dict[str, dict[str, float]]:
    """zstd level 1 (as shipped) CPU ms per depth + colour pair and size ratio: the pattern device's frames
    vs the looped virtual-lab trial's (--loop-sim / --track), compressed directly, 30 pairs x ``passes``."""
    import numpy as np
    import zstandard

    from capture.devices.pattern import render_pool
    from capture.devices.sim import make_trial_world

    d, c = render_pool(8, np.random.default_rng(0))
    world = make_trial_world(**{**TRACK_SIM, "background": 0.0, "seconds": 1.0})
    sim = [(kf.depth, kf.rgb) for kf in world.kinect_frames()][:30]
    cz = zstandard.ZstdCompressor(level=1)
    out = {}
    for name, pairs in (("pattern", [(d[i % 8], c[i % 8]) for i in range(30)]), ("loop-sim", sim)):
        t0, n, raw = time.process_time(), 0, 0
        for a, b in pairs * passes:
            n += len(cz.compress(a.tobytes())) + len(cz.compress(b.tobytes()))
            raw += a.nbytes + b.nbytes
        out[name] = {"cpu_ms_per_pair": 1000 * (time.process_time() - t0) / (len(pairs) * passes), "ratio": n / raw}
    return out


def worker_realtime(
    minutes: float,
    out: Path,
    compression: str = "zstd",
    preview: bool = False,
    track: bool = False,
    loop_sim: bool = False,
) -> dict:
    from capture.devices import open_device
    from capture.recorder import Recorder, RecordOptions

    loop_sim = loop_sim or track
    dev = _loop_device() if loop_sim else open_device("pattern:fps=30")
    background_s = TRACK_SIM["background"] if loop_sim else 0.0
    pv = client = None
    if preview:
        from capture.preview import Preview

        pv = Preview(f"127.0.0.1:{_free_port()}", rate_hz=5.0)
        if track:  # what `kinlab record --preview ... --track` adds (the station room's add-on)
            from station.livetrack import factory

            pv.addons.append(factory(pv))
        pv.start()
        client = _client(pv.port, minutes * 60 + background_s + 5, PREVIEW_TOPICS + (TRACK_TOPICS if track else []))
    rec = Recorder(
        dev,
        out,
        options=RecordOptions(seconds=minutes * 60, status=False, compression=compression, background_s=background_s),
        device_spec="loop:sim" if loop_sim else "pattern:fps=30",
        tap=None if pv is None else pv.offer,
    )
    if pv is not None:
        pv.sample = rec.sample
        pv.camera = lambda: rec.device_info
    sampler = _Sampler(1.0)
    tc = _ThreadCPU(rec)
    if pv is not None:
        tc.extra["preview"] = pv._thread
    t0 = time.process_time()
    res = rec.run(handle_signals=False)
    cpu = tc.stop()
    proc_cpu = time.process_time() - t0
    sampler.stop()
    extra: dict = {}
    if pv is not None:
        extra["preview_server"] = pv.stats()
        extra["addons"] = [a.summary() for a in pv.addons]
        pv.stop()
        o, e = client.communicate(timeout=60)
        extra["preview_client"] = json.loads(o.strip().splitlines()[-1]) if o.strip() else {"error": e[-500:]}
        extra["preview_cpu_share"] = cpu.get("preview", float("nan")) / res.wall_s
    marks = sorted({m for m in (1, 5, 10) if m <= minutes + 1e-9} | {minutes})
    return {
        "minutes": minutes,
        "pairs": res.frames_written.get("depth", 0),
        "expected_pairs": res.ledger.get("depth", {}).get("expected", 0),
        "dropped": res.dropped,
        "late": res.late,
        "rss_mb_at": {f"{m:g} min": sampler.at(m * 60) / 2**20 for m in marks},
        "peak_rss_mb_until": {f"{m:g} min": sampler.peak(m * 60 + 0.5) / 2**20 for m in marks},
        "rss_mb_first_10s": sampler.peak(10) / 2**20,
        "writer_cpu_share": cpu.get("writer", float("nan")) / res.wall_s,
        "grab_cpu_share": cpu.get("grab", float("nan")) / res.wall_s,
        "process_cpu_share": proc_cpu / res.wall_s,
        "peak_buffer_mb": res.peak_buffer_mb,
        "size_ratio": res.bytes_written / max(1, res.frames_written.get("depth", 0) * RAW_PAIR),
        "wall_s": res.wall_s,
        "compression": _label(compression),
        **extra,
    }


def _label(compression: str) -> str:
    from capture.compression import parse_compression

    codec, level = parse_compression(compression)
    return codec if level is None else f"zstd level {level}" + (" (shipped)" if compression == "zstd" else "")


def worker_burst(seconds: float, compression: str, out: Path) -> dict:
    from capture.devices import open_device
    from capture.recorder import Recorder, RecordOptions

    dev = open_device("pattern:fps=0")
    rec = Recorder(
        dev,
        out,
        options=RecordOptions(seconds=seconds, status=False, compression=compression),
        device_spec="pattern:fps=0",
    )
    sampler = _Sampler(0.5)
    tc = _ThreadCPU(rec)
    res = rec.run(handle_signals=False)
    cpu = tc.stop()
    sampler.stop()
    n = res.frames_written.get("depth", 0)
    writer_ms = 1000 * cpu.get("writer", float("nan")) / max(1, n)
    return {
        "compression": _label(compression),
        "pairs": n,
        "pairs_per_s": n / res.duration_s,
        "x_real_time": n / res.duration_s / 30.0,
        "size_ratio": res.bytes_written / max(1, n * RAW_PAIR),
        "dropped": res.dropped,
        "late": res.late,
        "peak_rss_mb": sampler.peak() / 2**20,
        "writer_cpu_ms_per_pair": writer_ms,
        "writer_bound_x_real_time": 1000 / writer_ms / 30.0,
    }


def worker_thesis(seconds: float, out: Path) -> dict:
    """All frames in RAM during the trial (as the grab thread copies them), written after."""
    from capture import topics
    from capture.devices import open_device
    from capture.sessionwriter import SessionWriter

    dev = open_device("pattern:fps=0")
    dev.open()
    dev.start()
    sampler = _Sampler(0.2)
    n_pairs = int(seconds * 30)
    frames = []
    t = 0
    for _i in range(n_pairs):
        for f in dev.read(1.0):
            frames.append((f.stream, f.frame_index, f.device_timestamp_us, f.image.copy()))
    rss_end_of_trial = sampler.proc.memory_info().rss
    t0 = time.monotonic()
    with SessionWriter(out) as w:
        for stream, idx, ts, img in frames:
            t = 1_000_000_000 + ts * 1000
            w.write_image(
                topics.STREAM_TOPICS[stream],
                img,
                encoding="16UC1" if stream == "depth" else "rgb8",
                stamp_ns=t,
                log_time_ns=t,
                sequence=idx,
            )
    write_s = time.monotonic() - t0
    sampler.stop()
    return {
        "seconds_of_30hz": seconds,
        "pairs": n_pairs,
        "peak_rss_mb": sampler.peak() / 2**20,
        "rss_mb_end_of_trial": rss_end_of_trial / 2**20,
        "mb_per_minute_of_trial": (rss_end_of_trial - sampler.samples[0][1]) / 2**20 / seconds * 60,
        "write_after_s": write_s,
    }


def _run_worker(args: list[str]) -> dict:
    r = subprocess.run([sys.executable, __file__, "--worker", *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"worker {args} failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--burst-seconds", type=float, default=20.0)
    ap.add_argument("--thesis-seconds", type=float, default=60.0)
    ap.add_argument("--compression", default="zstd", help="codec of the 30 Hz run (zstd, zstd:N, lz4, none)")
    ap.add_argument("--skip-realtime", action="store_true")
    ap.add_argument("--only-realtime", action="store_true", help="skip the burst and thesis measurements")
    ap.add_argument(
        "--preview",
        action="store_true",
        help="30 Hz run with the live preview (5 Hz) and a Foxglove WebSocket client connected",
    )
    ap.add_argument(
        "--track",
        action="store_true",
        help="with --preview: the live skeleton too (station/livetrack.py), on a looped virtual-lab trial at 30 Hz",
    )
    ap.add_argument(
        "--loop-sim",
        action="store_true",
        help="30 Hz run on the looped virtual-lab trial that --track uses (the baseline of a --track run)",
    )
    ap.add_argument(
        "--codec-cost",
        action="store_true",
        help="only: zstd-1 CPU ms per pair of the pattern frames vs the looped virtual-lab frames",
    )
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.track and not a.preview:
        ap.error("--track needs --preview (the skeleton is shown in the preview)")
    if a.worker:
        kind, *rest = a.worker
        out = Path(rest[-1])
        if kind == "realtime":
            mode = rest[2]  # "plain" | "preview" | "track", "+loop" when --loop-sim
            res = worker_realtime(
                float(rest[0]),
                out,
                rest[1],
                mode.startswith(("preview", "track")),
                mode.startswith("track"),
                mode.endswith("+loop"),
            )
        elif kind == "burst":
            res = worker_burst(float(rest[0]), rest[1], out)
        else:
            res = worker_thesis(float(rest[0]), out)
        print(json.dumps(res))
        return

    print(f"machine: {_machine()}")
    if a.codec_cost:
        for name, r in codec_cost().items():
            print(f"[zstd level 1] {name:<9} {r['cpu_ms_per_pair']:.1f} CPU ms per pair, size {r['ratio']:.3f} of raw")
        return
    print(f"python {platform.python_version()}, started {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}")
    with tempfile.TemporaryDirectory(prefix="kinlab-bench-") as tmp:
        tmp = Path(tmp)
        results: dict = {}
        for comp in () if a.only_realtime else ("zstd", "zstd:3", "lz4", "none"):
            name = comp.replace(":", "")
            r = _run_worker(["burst", str(a.burst_seconds), comp, str(tmp / f"burst_{name}.mcap")])
            (tmp / f"burst_{name}.mcap").unlink()
            results[f"burst_{name}"] = r
            print(
                f"[burst {a.burst_seconds:g} s unthrottled] {r['compression']:<26} {r['pairs_per_s']:6.1f} pairs/s"
                f" = {r['x_real_time']:.2f}x real time, size {r['size_ratio']:.3f} of raw, dropped {r['dropped']},"
                f" late (buffer full, grab waited) {r['late']}, peak RSS {r['peak_rss_mb']:.0f} MB;"
                f" writer thread {r['writer_cpu_ms_per_pair']:.1f} CPU-ms per pair = {r['writer_bound_x_real_time']:.2f}x"
                f" real time if it had a core to itself",
                flush=True,
            )
        th = (
            {"peak_rss_mb": float("nan"), "mb_per_minute_of_trial": float("nan")}
            if a.only_realtime
            else _run_worker(["thesis", str(a.thesis_seconds), str(tmp / "thesis.mcap")])
        )
        results["thesis"] = th
        if not a.only_realtime:
            print(
                f"[thesis design] {a.thesis_seconds:g} s of 30 Hz frames in RAM then written: peak RSS"
                f" {th['peak_rss_mb']:.0f} MB (+{th['mb_per_minute_of_trial']:.0f} MB per minute of trial), write-after"
                f" {th['write_after_s']:.1f} s",
                flush=True,
            )
        if not a.skip_realtime:
            rt = _run_worker(
                [
                    "realtime",
                    str(a.minutes),
                    a.compression,
                    ("track" if a.track else "preview" if a.preview else "plain") + ("+loop" if a.loop_sim else ""),
                    str(tmp / "realtime.mcap"),
                ]
            )
            results["realtime"] = rt
            print(
                f"[kinlab recorder, 30 Hz {rt['compression']}, {a.minutes:g} min] pairs {rt['pairs']} of {rt['expected_pairs']}"
                f" expected, dropped {rt['dropped']}, late {rt['late']}; size {rt['size_ratio']:.3f} of raw"
            )
            print(
                "   RSS MB at "
                + ", ".join(f"{k}: {v:.0f}" for k, v in rt["rss_mb_at"].items())
                + " | peak until "
                + ", ".join(f"{k}: {v:.0f}" for k, v in rt["peak_rss_mb_until"].items())
                + f" | peak in first 10 s: {rt['rss_mb_first_10s']:.0f}"
            )
            print(
                f"   CPU share of one core: writer thread {100 * rt['writer_cpu_share']:.1f}%, grab thread"
                f" {100 * rt['grab_cpu_share']:.1f}%, whole process {100 * rt['process_cpu_share']:.1f}%;"
                f" peak buffer fill {rt['peak_buffer_mb']:.1f} MB"
            )
            if a.preview:
                c, sv = rt["preview_client"], rt["preview_server"]
                print(
                    f"   preview (5 Hz per stream, a Foxglove WebSocket client connected): client received"
                    f" {c.get('n')} over {c.get('span_s', 0):.0f} s; latency frame received -> client median"
                    f" {c.get('latency_ms_median')} ms, p95 {c.get('latency_ms_p95')} ms (server side: sent"
                    f" {sv['sent']}, median {sv['latency_ms_median']:.1f} ms; {sv.get('yielded', 0)} ticks yielded to a filling"
                    f" buffer); preview thread"
                    f" {100 * rt['preview_cpu_share']:.1f}% of a core"
                )
                for t, v in c.get("topics", {}).items():
                    print(
                        f"   client {t}: {v['n']} messages, {v['rate_hz']:.2f} /s, latency median"
                        f" {v['latency_ms_median']} ms, p95 {v['latency_ms_p95']} ms"
                    )
                if a.track:
                    print(
                        f"   live tracker states seen by the client: {c.get('track_states')}; last {c.get('track_last')}"
                    )
                    for line in rt.get("addons", []):
                        print(f"   {line}")
            print(
                f"   side by side: peak RSS kinlab {rt['peak_rss_mb_until'][f'{a.minutes:g} min']:.0f} MB for"
                f" {a.minutes:g} min vs thesis design {th['peak_rss_mb']:.0f} MB for {a.thesis_seconds:g} s"
                f" (it would need ~{th['mb_per_minute_of_trial'] * a.minutes / 1024:.1f} GB for {a.minutes:g} min)"
            )
        print(f"finished {time.strftime('%H:%M:%S UTC', time.gmtime())}; load now {os.getloadavg()[0]:.2f}")
        print("json: " + json.dumps(results))


if __name__ == "__main__":
    main()
