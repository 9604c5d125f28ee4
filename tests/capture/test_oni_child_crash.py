"""``kinlab record --device openni:FILE.oni`` records in a child process: a native crash of the OpenNI2
runtime there (fault injection: SIGSEGV sent to the child, as the runtime dies on some damaged files,
depending on its thread timing) is a one-line ``kinlab: error:`` naming the file, exit 2, and no
partial session left — never a core dump of kinlab itself."""

from __future__ import annotations

import signal
import time

import psutil
from helpers import oni12, popen_cli  # noqa: F401  (fixture)


def _record_child(parent: psutil.Process, timeout_s: float = 120.0) -> psutil.Process:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        for c in parent.children(recursive=True):
            try:
                if "capture.onichild" in " ".join(c.cmdline()):
                    return c
            except psutil.NoSuchProcess:
                continue
        time.sleep(0.005)
    raise AssertionError("kinlab record started no recording child for the .oni")


def test_runtime_crash_in_the_recording_child_is_a_clean_error(tmp_path, oni12):
    out = tmp_path / "out"
    p = popen_cli(["record", out, "--device", f"openni:{oni12}", "--playback", "real", "--no-status"])
    child = _record_child(psutil.Process(p.pid))
    child.send_signal(signal.SIGSEGV)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert str(oni12) in lines[0] and "OpenNI2 runtime crashed (SIGSEGV)" in lines[0], err
    assert not (out / "capture.mcap").exists()  # no partial capture a later stage could take for a recording
    assert oni12.stat().st_size > 0


def test_child_records_the_same_as_before(tmp_path, oni12):
    """The supervised path records the whole file and relays the recorder's summary line."""
    p = popen_cli(["record", tmp_path / "s", "--device", f"openni:{oni12}", "--playback", "fast", "--no-status"])
    _, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    assert "depth 12 colour 12 frames" in err, err
    assert (tmp_path / "s" / "capture.mcap").is_file()


def test_real_runtime_crash_on_a_damaged_oni_is_contained(tmp_path, oni12):
    """The carried real recording with 4 bytes of its first frame's header overwritten (0x7fffffff at byte
    1363, found by bench/fuzz.py's oni.record target): the real OpenNI2 runtime dies on it with SIGSEGV;
    the user sees one clean error naming the file, exit 2, and no session folder."""
    bad = tmp_path / "damaged.oni"
    b = bytearray(oni12.read_bytes())
    b[1363:1367] = bytes.fromhex("7fffffff")
    bad.write_bytes(bytes(b))
    out = tmp_path / "out"
    p = popen_cli(["record", out, "--device", f"openni:{bad}", "--playback", "fast", "--no-status"])
    _, err = p.communicate(timeout=180)
    assert p.returncode == 2, err  # never a signal, never a core dump of kinlab
    lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert len(lines) == 1 and "Traceback" not in err and str(bad) in lines[0], err
    assert "OpenNI2 runtime crashed (SIGSEGV)" in lines[0], err
    assert not out.exists() and bad.read_bytes() == bytes(b)
