"""Fault matrix (issue 11, item 7): SIGKILL at random points, disk full, a read-only session folder and an
existing output, for ``kinlab record`` (sim device), ``kinlab postproc`` and ``kinlab track`` — each a real
subprocess on a tiny simulated trial. After each: what is left on disk, and that the next stage refuses
or redoes it, never accepting a partial output.

Disk full and read-only use a small tmpfs (``mount -t tmpfs``, needs root); where mounting is not allowed
disk full falls back to ``RLIMIT_FSIZE`` in the subprocess (writes fail with EFBIG) and read-only to
``chmod a-w`` (not for root, who ignores it: then that case skips, saying so).
Set ``KINLAB_FAULT_TABLE=FILE`` to get the table (case, left on disk, next stage) as JSON lines.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(20261217)  # the random kill points


def _env() -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO), COLUMNS="200")
    env.pop("KINLAB_DEBUG", None)
    return env


def kinlab(args: list, fsize: int | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    def limit() -> None:
        if fsize is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run(
        [sys.executable, "-m", "kinlab", *map(str, args)],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=limit if fsize is not None else None,
    )


def killed(args: list, delay_s: float, after: Path | None = None) -> tuple[int | None, str]:
    """Start ``kinlab ARGS``, SIGKILL it ``delay_s`` after it starts (or after ``after`` appears) if it still
    runs; returns (exit code, or None when killed; stderr)."""
    p = subprocess.Popen(
        [sys.executable, "-m", "kinlab", *map(str, args)],
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    if after is not None:
        t0 = time.perf_counter()
        while not after.exists() and p.poll() is None and time.perf_counter() - t0 < 120:
            time.sleep(0.02)
    try:
        _, err = p.communicate(timeout=delay_s)
        return p.returncode, err
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
        _, err = p.communicate()
        return None, err


def listing(d: Path) -> list[str]:
    return sorted(str(q.relative_to(d)) for q in d.rglob("*") if q.is_file() or q.is_symlink())


def record(case: str, left: list[str], nxt: str) -> None:
    out = os.environ.get("KINLAB_FAULT_TABLE")
    if out:
        with open(out, "a") as fh:
            fh.write(json.dumps({"case": case, "left": left, "next": nxt}) + "\n")


@contextlib.contextmanager
def small_disk(d: Path, size: str):
    """A tmpfs of ``size`` at ``d``: yields None, or the RLIMIT_FSIZE bytes to use when mounting is not allowed."""
    d.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        yield int(size.rstrip("k")) * 1024
        return
    try:
        yield None
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


@contextlib.contextmanager
def read_only(d: Path):
    r = subprocess.run(["mount", "-o", "remount,ro", str(d)], capture_output=True)
    if r.returncode == 0:
        try:
            yield
        finally:
            subprocess.run(["mount", "-o", "remount,rw", str(d)], capture_output=True)
        return
    if os.geteuid() == 0:
        pytest.skip("cannot remount read-only here and root ignores chmod: the read-only case needs mount")
    d.chmod(0o555)
    try:
        yield
    finally:
        d.chmod(0o755)


def link_session(src: Path, dst: Path, names: list[str]) -> Path:
    dst.mkdir(parents=True, exist_ok=True)
    for n in names:
        os.symlink(src / n, dst / n)
    return dst


@pytest.fixture(scope="module")
def trial(tmp_path_factory) -> dict:
    """A 1 s virtual-lab trial, an ideal calibration from its truth (tests may read truth/), and a
    post-processed copy (for the track cases)."""
    import yaml

    root = tmp_path_factory.mktemp("faults")
    d = root / "S1_M02_T1"
    cp = kinlab(["sim", "trial", d, "--seconds", "1.0", "--background", "0", "--seed", "0"])
    assert cp.returncode == 0, cp.stderr[-2000:]
    t = json.loads((d / "truth" / "truth.json").read_text())
    i = t["intrinsics"]
    cal = root / "calibration.yaml"
    cal.write_text(
        yaml.safe_dump(
            {
                "camera_info": {
                    "image_width": i["width"],
                    "image_height": i["height"],
                    "camera_matrix": {"data": [i["fx"], 0, i["cx"], 0, i["fy"], i["cy"], 0, 0, 1]},
                    "distortion_coefficients": {"data": i["dist_k1_k2_p1_p2_k3"]},
                },
                "T_world_camera": {"matrix": np.array(t["T_world_camera_mm"]).tolist()},
            }
        )
    )
    done = link_session(d, root / "done", ["capture.mcap", "mocap.trc"])
    t0 = time.perf_counter()
    cp = kinlab(["postproc", done, "--calibration", cal, "--no-refine"])
    assert cp.returncode == 0, cp.stderr[-2000:]
    return {"root": root, "raw": d, "cal": cal, "done": done, "postproc_s": time.perf_counter() - t0}


def _digest(p: Path) -> str:
    import hashlib

    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_record_sigkill_and_disk_full(tmp_path: Path) -> None:
    # SIGKILL at a random point of the recording: what is on disk is the capture up to its last complete
    # chunk; info calls it NOT complete and a later stage warns (never treats it as the whole trial)
    out = tmp_path / "killed"
    rc, _ = killed(
        ["record", out, "--device", "sim:seconds=1.5,background=0", "--no-status", "--compression", "lz4"],
        float(RNG.uniform(0.0, 1.5)),
        after=out / "capture.mcap",
    )
    left = listing(out) if out.exists() else []
    if rc is None and (out / "capture.mcap").exists():
        cp = kinlab(["info", out, "--json"])
        if cp.returncode == 0:
            assert json.loads(cp.stdout)["complete"] is False
            nxt = "info: NOT complete (no summary); repair/stages warn"
        else:
            assert cp.returncode == 2 and "kinlab: error:" in cp.stderr and "Traceback" not in cp.stderr
            nxt = "info: clean error (nothing readable)"
    else:
        nxt = f"record finished before the kill (exit {rc})" if rc is not None else "killed before the file was opened"
    record("record SIGKILL", left, nxt)
    # disk full: a clean error, the capture readable up to its last complete chunk
    with small_disk(tmp_path / "small", "3072k") as fsize:
        cp = kinlab(
            [
                "record",
                tmp_path / "small" / "R",
                "--device",
                "sim:seconds=2,background=0",
                "--no-status",
                "--compression",
                "none",
            ],
            fsize=fsize,
        )
        assert cp.returncode == 2 and "kinlab: error:" in cp.stderr and "Traceback" not in cp.stderr, cp.stderr[-800:]
        assert "disk full" in cp.stderr or "File too large" in cp.stderr, cp.stderr[-800:]
        left = listing(tmp_path / "small")
        info = kinlab(["info", tmp_path / "small" / "R", "--json"])
    assert info.returncode == 0 and json.loads(info.stdout)["complete"] is False
    record(
        "record disk full" + (" (RLIMIT_FSIZE)" if fsize else " (tmpfs 3 MB)"),
        left,
        "info: NOT complete; readable up to the last complete chunk",
    )


def test_postproc_faults(trial: dict, tmp_path: Path) -> None:
    raw, cal = trial["raw"], trial["cal"]
    gt_tmp = ".groundtruth.mcap."
    # SIGKILL at a random point: no groundtruth.mcap (or a complete one if it finished); track refuses
    s = link_session(raw, tmp_path / "killed", ["capture.mcap", "mocap.trc"])
    rc, _ = killed(
        ["postproc", s, "--calibration", cal, "--no-refine"], float(RNG.uniform(0.5, max(1.0, trial["postproc_s"])))
    )
    left = listing(s)
    if rc is None:
        assert "groundtruth.mcap" not in left or (s / "groundtruth.mcap").stat().st_size > 0
        cp = kinlab(["track", s, "--calibration", cal, "--no-video", "--max-frames", "3"])
        if "groundtruth.mcap" not in left:
            assert cp.returncode == 2 and "Traceback" not in cp.stderr, cp.stderr
            assert "ground truth" in cp.stderr or "subject.yaml" in cp.stderr, cp.stderr
            nxt = "track: refused (" + ("no subject.yaml" if "subject.yaml" in cp.stderr else "no ground truth") + ")"
        else:
            assert cp.returncode == 0 and "WARNING" not in cp.stderr  # complete: renamed only when done
            nxt = "track: accepted a COMPLETE groundtruth.mcap (killed after the rename)"
        # the next postproc redoes it (no --force needed when none was committed) and removes stale temps
        if "groundtruth.mcap" not in left:
            cp = kinlab(["postproc", s, "--calibration", cal, "--no-refine"])
            assert cp.returncode == 0, cp.stderr[-1000:]
            assert not [q for q in listing(s) if gt_tmp in q]
            nxt += "; postproc re-run: complete, stale temp removed"
    else:
        nxt = f"postproc finished before the kill (exit {rc})"
    record("postproc SIGKILL", left, nxt)

    # disk full while writing: clean error, no groundtruth.mcap, no temp
    with small_disk(tmp_path / "full", "96k") as fsize:
        s = link_session(raw, tmp_path / "full" / "s", ["capture.mcap", "mocap.trc"])
        cp = kinlab(["postproc", s, "--calibration", cal, "--no-refine"], fsize=fsize)
        left = listing(s)
    assert cp.returncode == 2 and "kinlab: error:" in cp.stderr and "Traceback" not in cp.stderr, cp.stderr[-1500:]
    assert "groundtruth.mcap" not in left and not [q for q in left if q.endswith(".tmp")], left
    record(
        "postproc disk full" + (" (RLIMIT_FSIZE)" if fsize else " (tmpfs 96 kB)"),
        left,
        "clean error naming the file; track would refuse (no groundtruth.mcap)",
    )

    # read-only session folder: refused before any work, nothing written
    with small_disk(tmp_path / "ro", "1024k"):
        s = link_session(raw, tmp_path / "ro", ["capture.mcap", "mocap.trc"])
        with read_only(s):
            t0 = time.perf_counter()
            cp = kinlab(["postproc", s, "--calibration", cal, "--no-refine"])
            took = time.perf_counter() - t0
            left = listing(s)
    assert cp.returncode == 2 and "kinlab: error:" in cp.stderr and "Traceback" not in cp.stderr, cp.stderr[-1500:]
    assert left == ["capture.mcap", "mocap.trc"]
    record("postproc read-only folder", left, f"clean error before the work ({took:.1f} s)")

    # an existing output without --force: refused, the output untouched
    d = trial["done"]
    before = _digest(d / "groundtruth.mcap")
    cp = kinlab(["postproc", d, "--calibration", cal, "--no-refine"])
    assert cp.returncode == 2 and "already exists" in cp.stderr and "--force" in cp.stderr
    assert _digest(d / "groundtruth.mcap") == before
    record("postproc existing groundtruth.mcap, no --force", listing(d), "refused (exit 2), file unchanged")


def test_track_faults(trial: dict, tmp_path: Path) -> None:
    d, cal = trial["done"], trial["cal"]
    names = ["capture.mcap", "groundtruth.mcap", "subject.yaml"]
    # SIGKILL at a random point: no tracking.mcap (it is renamed last); evaluate refuses
    s = link_session(d, tmp_path / "killed", names)
    rc, _ = killed(
        ["track", s, "--calibration", cal, "--no-video"], float(RNG.uniform(0.5, max(1.0, trial["postproc_s"])))
    )
    left = listing(s)
    cp = kinlab(["evaluate", s])
    if "tracking.mcap" not in left:
        assert cp.returncode == 2 and "tracking.mcap" in cp.stderr and "Traceback" not in cp.stderr, cp.stderr
        nxt = "evaluate: refused (no tracking.mcap)"
    else:
        assert cp.returncode == 0 and "WARNING" not in cp.stderr
        nxt = f"track finished (exit {rc}); evaluate: scored the complete file"
    record("track SIGKILL", left, nxt)

    # disk full: clean error, no tracking.mcap, no temp
    with small_disk(tmp_path / "full", "24k") as fsize:
        s = link_session(d, tmp_path / "full" / "s", names)
        cp = kinlab(["track", s, "--calibration", cal, "--no-video"], fsize=fsize)
        left = listing(s)
    assert cp.returncode == 2 and "kinlab: error:" in cp.stderr and "Traceback" not in cp.stderr, cp.stderr[-1500:]
    assert "tracking.mcap" not in left and not [q for q in left if q.endswith(".tmp")], left
    record(
        "track disk full" + (" (RLIMIT_FSIZE)" if fsize else " (tmpfs 24 kB)"),
        left,
        "clean error naming the file; evaluate would refuse (no tracking.mcap)",
    )

    # read-only session folder
    with small_disk(tmp_path / "ro", "1024k"):
        s = link_session(d, tmp_path / "ro", names)
        with read_only(s):
            cp = kinlab(["track", s, "--calibration", cal, "--no-video"])
            left = listing(s)
    assert cp.returncode == 2 and "kinlab: error:" in cp.stderr and "Traceback" not in cp.stderr, cp.stderr[-1500:]
    assert left == sorted(names)
    record("track read-only folder", left, "clean error, nothing written")

    # existing output without --force
    s = link_session(d, tmp_path / "twice", names)
    (s / "tracking.mcap").write_bytes(b"an earlier tracking.mcap")
    cp = kinlab(["track", s, "--calibration", cal, "--no-video"])
    assert cp.returncode == 2 and "--force" in cp.stderr
    assert (s / "tracking.mcap").read_bytes() == b"an earlier tracking.mcap"
    record("track existing tracking.mcap, no --force", listing(s), "refused (exit 2), file unchanged")


def test_incomplete_inputs_are_loud(trial: dict, tmp_path: Path) -> None:
    """A crashed capture (cut at 55 %: about half the depth frames) post-processed and tracked, and a cut groundtruth.mcap tracked: each stage
    goes on with what is readable but warns naming the file and how much is missing, and records it."""
    raw, cal = trial["raw"], trial["cal"]
    s = link_session(raw, tmp_path / "crashed", ["mocap.trc"])
    data = (raw / "capture.mcap").read_bytes()
    (s / "capture.mcap").write_bytes(data[: int(len(data) * 0.55)])
    cp = kinlab(["postproc", s, "--calibration", cal, "--no-refine"])
    assert cp.returncode == 0, cp.stderr[-1500:]
    assert "WARNING" in cp.stderr and str(s / "capture.mcap") in cp.stderr and "incomplete" in cp.stderr
    assert "Kinect frames of the trial are missing" in cp.stderr, cp.stderr
    q = json.loads((s / "report" / "quality.json").read_text())
    assert str(s / "capture.mcap") in q["incomplete_inputs"]
    cp = kinlab(["track", s, "--calibration", cal, "--no-video", "--max-frames", "3", "--json"])
    assert cp.returncode == 0, cp.stderr[-1500:]
    assert cp.stderr.count("WARNING") >= 2 and "groundtruth.mcap was built from incomplete input" in cp.stderr
    m = json.loads((s / "report" / "metrics.json").read_text())
    assert set(m["incomplete_inputs"]) == {str(s / "capture.mcap"), str(s / "groundtruth.mcap")}
    # a cut ground truth (its metadata says how many frames it had)
    d = trial["done"]
    g = link_session(d, tmp_path / "cutgt", ["capture.mcap", "subject.yaml"])
    gt = (d / "groundtruth.mcap").read_bytes()
    (g / "groundtruth.mcap").write_bytes(gt[: int(len(gt) * 0.9)])
    cp = kinlab(["track", g, "--calibration", cal, "--no-video", "--max-frames", "3", "--json"])
    assert "WARNING" in cp.stderr and str(g / "groundtruth.mcap") in cp.stderr and "Traceback" not in cp.stderr
    assert " of " in cp.stderr and "/groundtruth/joints" in cp.stderr, cp.stderr
    if cp.returncode == 0:
        assert (
            str(g / "groundtruth.mcap") in json.loads((g / "report" / "metrics.json").read_text())["incomplete_inputs"]
        )
    record(
        "crashed capture -> postproc, track",
        listing(s),
        "loud warnings naming the file and the loss; recorded in quality.json, groundtruth.mcap metadata, metrics.json",
    )
