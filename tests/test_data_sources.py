"""tests/data: every carried file is listed in tests/data/SOURCES.md with its size and sha256."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

DATA = Path(__file__).resolve().parent / "data"
ROW = re.compile(r"^\| `(?P<file>[^`]+)` \|.*\| (?P<bytes>\d+) \| `(?P<sha>[0-9a-f]{64})` \|$")


def _listed() -> dict[str, tuple[int, str]]:
    rows = {}
    for line in (DATA / "SOURCES.md").read_text(encoding="utf-8").splitlines():
        m = ROW.match(line)
        if m:
            rows[m["file"]] = (int(m["bytes"]), m["sha"])
    return rows


def test_every_carried_file_is_listed_with_its_checksum():
    listed = _listed()
    present = {
        p.relative_to(DATA).as_posix()
        for p in DATA.rglob("*")
        if p.is_file() and p.name != "SOURCES.md" and "__pycache__" not in p.parts
    }
    assert present - listed.keys() == set(), "files in tests/data without a SOURCES.md row (origin, licence, sha256)"
    assert listed.keys() - present == set(), "SOURCES.md rows without a file in tests/data"
    for rel, (size, sha) in sorted(listed.items()):
        b = (DATA / rel).read_bytes()
        assert (len(b), hashlib.sha256(b).hexdigest()) == (size, sha), (
            f"tests/data/{rel} differs from its SOURCES.md row"
        )


def test_no_uncarriable_data_in_the_repository():
    import importlib.util

    spec = importlib.util.spec_from_file_location("_root_conftest", DATA.parent / "conftest.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    UNCARRIED = mod.UNCARRIED
    assert {"oni/empty_no_frames.oni", "utd_mhad/"} <= UNCARRIED.keys()
    for rel in UNCARRIED:
        assert not (DATA / rel).exists(), f"tests/data/{rel} may not be redistributed: {UNCARRIED[rel]}"


def test_uncarried_data_skips_with_the_licence_reason_and_fails_under_ci(tmp_path):
    """The one test on uncarried data, run without the lab's folder: skipped (a user's clone),
    failed under CI=true (CI has ../shared beside the clone, so its absence is an error)."""
    import os
    import subprocess
    import sys

    repo = DATA.parents[1]
    sel = [
        "tests/capture/test_openni_device.py::test_openni_bad_input_clear_error_no_session_left",
        "-k",
        "empty_no_frames",
        "-q",
        "-rs",
        "-p",
        "no:cacheprovider",
    ]
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "KINLAB_REQUIRE_SHARED_DATA")}
    env["KINLAB_SHARED_DATA"] = str(tmp_path / "absent")
    user = subprocess.run(
        [sys.executable, "-m", "pytest", *sel], cwd=repo, env=env, capture_output=True, text=True, timeout=300
    )
    assert user.returncode == 0 and "1 skipped" in user.stdout, user.stdout + user.stderr
    assert "no licence stated" in user.stdout
    ci = subprocess.run(
        [sys.executable, "-m", "pytest", *sel],
        cwd=repo,
        env={**env, "CI": "true"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ci.returncode == 1 and "1 failed" in ci.stdout and "CI expects the real data folder" in ci.stdout, ci.stdout
