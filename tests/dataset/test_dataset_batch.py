"""``kinlab dataset run`` on a real dask.distributed LocalCluster (loopback only) over a small simulated
dataset: outputs equal the one-session CLI's bit for bit, a second run does nothing, a SIGKILLed run
resumes to the same outputs, a corrupted MOCAP file fails alone, a dying worker is retried once then
failed, a full disk stops the batch cleanly. Also select and report on the same dataset.

Three ``kinlab sim trial``s of 1 s (M02 twice, M16 once with its MOCAP file truncated); the calibration
is an ideal one from the first trial's truth (the calibration room tests calibration itself).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from dataset_helpers import KINLAB, REPO, calibration_yaml, copy_outputs, run_cli, run_sub, sim_trial

GOOD = ("S1_M02_T1", "S1_M02_T2")
BAD = "S1_M16_T1"
CAL = "calibration/calibration.yaml"
MCAP_OUT = (
    "groundtruth.mcap",
    "subject.yaml",
    "tracking.mcap",
    "report/marker_availability.png",
    "report/jae.png",
    "report/ae.png",
)
TIMING_KEYS = {"timings", "fps", "fps_cpu", "detect_ms", "filter_ms"}
# the module fixture (3 simulated trials, a killed and a resumed batch) takes ~1 min on an idle 2-core
# machine and many more when it is shared: the default 300 s limit would count all of it against one test
pytestmark = pytest.mark.timeout(2400)  # the fixture may wait 1000 s for each of its two batches


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if k not in TIMING_KEYS}
    if isinstance(d, list):
        return [_strip(v) for v in d]
    return d


def _start(args: list[str]) -> subprocess.Popen:
    """``kinlab ARGS`` in a process group of its own (to be killed whole), stderr read by the test."""
    return subprocess.Popen(
        KINLAB + args, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


@pytest.fixture(scope="module")
def ds(tmp_path_factory: pytest.TempPathFactory, sim_s1_m02_t1: Path) -> dict:
    """The dataset, after a batch that was SIGKILLed (whole process group) once its first stage had
    finished, then run again to the end."""
    root = tmp_path_factory.mktemp("dsroot") / "ds"
    root.mkdir()
    shutil.copytree(sim_s1_m02_t1, root / GOOD[0])  # sim_trial(root, GOOD[0], "M02", 1), made once (conftest.py)
    sim_trial(root, GOOD[1], "M02", 2)
    bad = sim_trial(root, BAD, "M16", 1)
    calibration_yaml(root / CAL, truth_json=root / GOOD[0] / "truth" / "truth.json")
    trc = (bad / "mocap.trc").read_bytes()
    (bad / "mocap.trc").write_bytes(trc[: len(trc) // 2 - 7])  # cut in the middle of a line
    proc = _start(["dataset", "run", str(root), "--workers", "2", "--no-video"])
    try:
        _wait(
            lambda: any((root / s / ".kinlab" / "postproc.json").exists() for s in GOOD),
            1000,
            "a first finished stage",
            proc,
        )
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
        proc.stderr.close()
    killed = {}
    for s in GOOD:
        for g in ("postproc", "track"):
            rec = root / s / ".kinlab" / f"{g}.json"
            killed[(s, g)] = json.loads(rec.read_text()) if rec.exists() else None
    killed_status = _status(root)
    # ~1 min on an idle 2-core machine; 400 s was too short at load 33-39 (TimeoutExpired, every test an error)
    p = run_sub(["dataset", "run", str(root), "--workers", "2", "--no-video"], timeout=1000)
    return {"root": root, "first": p, "killed": killed, "killed_status": killed_status}


def _wait(cond, timeout: float, what: str, proc: subprocess.Popen | None = None):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = cond()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the run ended before {what}: {proc.stderr.read()[-3000:] if proc.stderr else ''}")
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _status(root: Path) -> dict:
    code, out, err = run_cli(["dataset", "status", str(root), "--json"])
    assert code == 0, err
    return {s["path"]: s for s in json.loads(out)["sessions"]}


def test_corrupt_mocap_fails_alone(ds: dict) -> None:
    p = ds["first"]
    assert p.returncode == 1, p.stderr[-3000:]
    assert "session(s) not finished" in p.stderr and BAD in p.stderr and "mocap.trc" in p.stderr
    assert "Traceback" not in p.stderr
    st = _status(ds["root"])
    for s in GOOD:
        assert st[s]["stages"]["postproc"]["state"] == "done" and st[s]["stages"]["track"]["state"] == "done"
    assert st[BAD]["stages"]["postproc"]["state"] == "failed"
    assert "mocap.trc" in st[BAD]["stages"]["postproc"]["reason"]
    assert st[BAD]["stages"]["track"]["state"] == "blocked"
    assert not (ds["root"] / BAD / ".kinlab" / "postproc.json").exists()


@pytest.mark.parametrize("s", GOOD)
def test_batch_outputs_equal_one_session_cli(ds: dict, tmp_path: Path, s: str) -> None:
    root = ds["root"]
    sdir = root / s
    rec = json.loads((sdir / ".kinlab" / "postproc.json").read_text())
    assert rec["command"] == f"kinlab postproc {sdir} --calibration {root / CAL}"
    batch = tmp_path / "batch"
    copy_outputs(sdir, batch, list(MCAP_OUT) + ["report/quality.json", "report/metrics.json"])
    for n in MCAP_OUT + ("report/quality.json", "report/metrics.json"):
        (sdir / n).unlink()
    # the batch runs BLAS single-threaded (one core per worker); so does the reference here: with several BLAS
    # threads, postproc's refinement σ in quality.json differs in its 16th digit (summation order)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        code, _, err = run_cli(["postproc", str(sdir), "--calibration", str(root / CAL), "--json"])
        assert code == 0, err
        code, _, err = run_cli(["track", str(sdir), "--calibration", str(root / CAL), "--no-video", "--json"])
        assert code == 0, err
    for n in MCAP_OUT:
        assert (sdir / n).read_bytes() == (batch / n).read_bytes(), n
    for n in ("report/quality.json", "report/metrics.json"):
        assert _strip(json.loads((sdir / n).read_text())) == _strip(json.loads((batch / n).read_text())), n
    # outputs rewritten outside the batch: quality.json's timings differ, so the catalog says postproc is to
    # be redone, naming the file (identical bytes alone would have kept it done); put the batch's back
    st = _status(root)[s]["stages"]
    assert (
        st["postproc"]["state"] == "todo"
        and "quality.json modified after postproc wrote it" in st["postproc"]["reason"]
    ), st
    copy_outputs(batch, sdir, list(MCAP_OUT) + ["report/quality.json", "report/metrics.json"])
    st = _status(root)[s]["stages"]
    assert st["postproc"]["state"] == "done" and st["track"]["state"] == "done", st


def test_second_run_does_nothing(ds: dict) -> None:
    root = ds["root"]
    before = {n: (root / s / n).stat().st_mtime_ns for s in GOOD for n in ("groundtruth.mcap", "tracking.mcap")}
    p = run_sub(["dataset", "run", str(root), "--workers", "2", "--no-video"])
    assert "nothing to do: 4 stage(s) of 3 session(s) are up to date" in p.stderr, p.stderr[-2000:]
    assert "1 failed before on the same inputs" in p.stderr
    assert p.returncode == 1  # the corrupted session is still not finished
    assert before == {n: (root / s / n).stat().st_mtime_ns for s in GOOD for n in ("groundtruth.mcap", "tracking.mcap")}


def test_sigkill_mid_batch_resumes(ds: dict) -> None:
    """Killed mid-batch: what had finished kept its record, nothing else had one; the next run redid only
    the unfinished stages (the finished ones' records are untouched) and finished everything.
    test_batch_outputs_equal_one_session_cli checks the resumed outputs against the one-session CLI."""
    root, killed, kst = ds["root"], ds["killed"], ds["killed_status"]
    assert any(v is not None for v in killed.values())
    assert not all(v is not None for v in killed.values())
    for (s, g), rec in killed.items():
        assert (kst[s]["stages"][g]["state"] == "done") == (rec is not None), (s, g, kst[s]["stages"][g])
        now = json.loads((root / s / ".kinlab" / f"{g}.json").read_text())
        if rec is not None:
            assert now == rec  # not redone
        else:
            assert now["finished"] > max(r["finished"] for r in killed.values() if r is not None)
    st = _status(root)
    for s in GOOD:
        assert st[s]["stages"]["postproc"]["state"] == "done" and st[s]["stages"]["track"]["state"] == "done"


def _clone(src: Path, dst: Path, sessions: tuple[str, ...]) -> Path:
    for s in sessions:
        (dst / s).mkdir(parents=True)
        for n in ("capture.mcap", "mocap.trc"):
            os.link(src / s / n, dst / s / n)
    (dst / "calibration").mkdir()
    shutil.copy2(src / CAL, dst / CAL)
    return dst


def test_worker_death_is_retried_once_then_failed(ds: dict, tmp_path: Path) -> None:
    root = _clone(ds["root"], tmp_path / "wd", GOOD)
    proc = _start(["dataset", "run", str(root), "--stages", "postproc", "--workers", "1"])
    killed: list[int] = []

    def running(s: str):
        try:
            pid = json.loads((root / s / ".kinlab" / "postproc.running.json").read_text())["pid"]
        except (OSError, ValueError, KeyError):
            return None
        return pid if pid not in killed else None

    try:
        for s, times in ((GOOD[0], 1), (GOOD[1], 2)):
            for _ in range(times):
                pid = _wait(lambda: running(s), 240, f"{s} running", proc)
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
        _, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 1, err[-3000:]
    assert "worker died" in err and "retrying once" in err
    assert "worker_died" in err and GOOD[1] in err and "died 2 times" in err
    assert (root / GOOD[0] / ".kinlab" / "postproc.json").exists()  # retried once, then done
    assert not (root / GOOD[1] / ".kinlab" / "postproc.json").exists()


def test_worker_death_in_track_keeps_the_sessions_postproc(ds: dict, tmp_path: Path) -> None:
    """A session's stages run as one task: a worker killed during track (after the same task finished
    postproc) gets the session retried; postproc, already recorded, is not redone, track is."""
    root = _clone(ds["root"], tmp_path / "wdt", GOOD[:1])
    s = GOOD[0]
    proc = _start(["dataset", "run", str(root), "--workers", "1", "--no-video"])

    def running():
        try:
            return json.loads((root / s / ".kinlab" / "track.running.json").read_text())["pid"]
        except (OSError, ValueError, KeyError):
            return None

    try:
        pid = _wait(running, 600, f"{s} track running", proc)
        pp = json.loads((root / s / ".kinlab" / "postproc.json").read_text())
        os.kill(pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err[-3000:]
    said = " ".join(err.split())  # the progress console wraps long lines
    assert "worker died while running postproc+track" in said and "retrying once" in said, err[-3000:]
    assert "postproc: already done" in said  # postproc, on the retry
    assert json.loads((root / s / ".kinlab" / "postproc.json").read_text()) == pp  # not redone
    tr = json.loads((root / s / ".kinlab" / "track.json").read_text())
    assert tr["pid"] != pid and tr["inputs"]["groundtruth.mcap"] == pp["outputs"]["groundtruth.mcap"]


def _limit_file_size() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
    resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))


def test_disk_full_stops_the_batch_cleanly(ds: dict, tmp_path: Path) -> None:
    """The batch's processes may not write files over 150 kB (RLIMIT_FSIZE, like a disk that fills up:
    the write fails with EFBIG); groundtruth.mcap is ~300 kB."""
    root = _clone(ds["root"], tmp_path / "full", GOOD)
    p = subprocess.run(
        KINLAB + ["dataset", "run", str(root), "--stages", "postproc", "--workers", "1"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_limit_file_size,
    )
    assert p.returncode == 1, p.stderr[-3000:]
    assert "disk full" in p.stderr and "STOPPED" in p.stderr and "Traceback" not in p.stderr
    assert "not started: the batch stopped (disk full)" in p.stderr
    for s in GOOD:
        assert not (root / s / ".kinlab" / "postproc.json").exists()
        assert not (root / s / "groundtruth.mcap").exists()
    st = _status(root)
    assert all(st[s]["stages"]["postproc"]["state"] == "todo" for s in GOOD)


def test_local_cluster_listens_on_loopback_only() -> None:
    import psutil

    from dataset.engine import RunOptions, start_client

    user_trim = "MALLOC_TRIM_THRESHOLD_" in os.environ  # before the nannies touch os.environ
    client, cluster = start_client(RunOptions(workers=2))
    try:
        procs = [psutil.Process()] + psutil.Process().children(recursive=True)
        listen = [c for p in procs for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
        assert len(listen) >= 3  # scheduler + 2 workers (+ nannies)
        assert {c.laddr.ip for c in listen} == {"127.0.0.1"}, listen
        assert sum(client.nthreads().values()) == 2 and len(client.nthreads()) == 2
        assert client.run(lambda: os.environ.get("OMP_NUM_THREADS")) and set(
            client.run(lambda: os.environ.get("OMP_NUM_THREADS")).values()
        ) == {"1"}
        if not user_trim:
            # Dask's default (65536) makes every frame-sized array a fresh mmap: stages 1.3x slower
            assert set(client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_")).values()) == {None}
    finally:
        client.close()
        cluster.close()


def test_select_and_report(ds: dict, tmp_path: Path) -> None:
    root = ds["root"]
    code, out, err = run_cli(["dataset", "select", str(root), "--json"])
    assert code == 0, err
    sel = json.loads(out)
    (pick,) = sel["picks"]
    assert (pick["subject"], pick["motion"], pick["trials"]) == ("S1", "M2", 2)
    sc = {c["session"]: c["score"] for c in pick["candidates"]}
    assert pick["session"] == max(sc, key=sc.get) and abs(pick["margin"] - abs(sc[GOOD[0]] - sc[GOOD[1]])) < 1e-9
    assert pick["runner_up"] == min(sc, key=sc.get)
    assert any(e["session"] == BAD and "mocap.trc" in e["reason"] for e in sel["excluded"])
    other = pick["runner_up"]
    code, out, err = run_cli(["dataset", "select", str(root), "--override", f"S1/M02={other}", "--json"])
    assert code == 0, err
    assert json.loads(out)["picks"][0]["session"] == other and json.loads(out)["picks"][0]["how"] == "override"
    code, _, err = run_cli(["dataset", "select", str(root), "--override", f"S1/M16={other}"])
    assert code == 2 and "is S1 M2, not S1/M16" in err
    assert run_cli(["dataset", "select", str(root), "--override", "S1/M2="])[0] == 0
    code, out, err = run_cli(["dataset", "report", str(root), "-o", str(tmp_path / "rep")])
    assert code == 0, err
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "Table 6.3" in page and "6.8" in page  # the thesis' S1 M2 value beside ours
    for f in (
        "jae.png",
        "ae_per_motion.png",
        "mocap_quality.png",
        "table_6_3.csv",
        "trials.csv",
        "missing.csv",
        "calibrations.csv",
    ):
        assert (tmp_path / "rep" / f).stat().st_size > 0, f
    rows = (tmp_path / "rep" / "table_6_3.csv").read_text().splitlines()
    assert rows[0] == "motion,subject,oae_cm,thesis_cm" and rows[1].startswith("M2,S1,") and rows[1].endswith(",6.8")
    assert BAD in page and "failed" in page
