"""TRC / C3D readers on every real file, round trips, and bad input through the CLI."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from postproc_helpers import run_cli

from capture.errors import UnitsError
from capture.mocapfile import read_mocap, write_mocap
from capture.mocapfile.c3d import preflight, read_points_raw
from capture.mocapfile.markers import MarkerData

# (file, frames, rate, markers, first frame, fraction of samples missing) — pinned from the files
# and their provenance notes in tests/data/SOURCES.md and the c3d READMEs there.
REAL = [
    ("c3d/motion_analysis_evart_gaps.c3d", 243, 60.0, 22, 1, 0.1266),
    ("c3d/motion_analysis_jump.c3d", 264, 120.0, 51, 1, 0.0),
    ("c3d/qualisys_200hz_fullbody.c3d", 340, 200.0, 55, 705, 0.0),
    ("trc/subject01_walk1.trc", 151, 60.0, 41, 1, 0.0),
    ("trc/DM_ngait_og1_new.trc", 381, 120.0, 68, 1, 0.2353),
]


@pytest.mark.parametrize("rel,frames,rate,markers,first,missing", REAL)
def test_real_files_read(
    test_data: Path, rel: str, frames: int, rate: float, markers: int, first: int, missing: float
) -> None:
    d = read_mocap(test_data / rel)
    assert (d.n_frames, d.rate_hz, d.n_markers, d.first_frame) == (frames, rate, markers, first)
    assert abs((1 - d.valid().mean()) - missing) < 5e-4
    assert d.positions.dtype == np.float64 and d.positions.shape == (frames, markers, 3)
    # physical sanity: a body in mm inside a lab, markers move < 10 m/s between frames
    p = d.positions
    assert np.nanmax(np.abs(p)) < 10000
    step = np.linalg.norm(np.diff(p, axis=0), axis=2) * rate
    assert np.nanmedian(step) < 3000


def test_dm_trc_zero_markers_are_missing(test_data: Path) -> None:
    d = read_mocap(test_data / "trc/DM_ngait_og1_new.trc")
    never = [n for k, n in enumerate(d.labels) if not d.valid()[:, k].any()]
    # SOURCES.md says "18 markers all zero (never seen)"; counted per marker it is 15 never seen
    # (17 missing in frame 1): pinned from the file, the provenance note is off by three
    assert int((~d.valid()[0]).sum()) == 17
    assert len(never) == 15 and "RankleMedial" in never and "Oglobal" in never


def test_ezc3d_and_raw_reader_agree(test_data: Path) -> None:
    """Independent path: kinlab's raw point reader equals ezc3d where ezc3d's layout is right."""
    import ezc3d

    for rel in ("c3d/motion_analysis_jump.c3d", "c3d/qualisys_200hz_fullbody.c3d"):
        f = test_data / rel
        raw = read_points_raw(f, preflight(f))
        c = ezc3d.c3d(str(f))
        ez = np.transpose(c["data"]["points"][:3], (2, 1, 0))
        assert np.allclose(raw, ez, equal_nan=True, atol=1e-6)


def test_evart_layout_mismatch_detected_and_data_smooth(test_data: Path) -> None:
    d = read_mocap(test_data / "c3d/motion_analysis_evart_gaps.c3d")
    assert any("raw reader" in n for n in d.notes)
    step = np.linalg.norm(np.diff(d.positions, axis=0), axis=2)
    assert np.nanmax(step) < 100  # 60 Hz walking: < 6 m/s; ezc3d's misaligned read jumps by metres
    # every marker has gaps (README)
    assert all((~d.valid()[:, k]).any() for k in range(d.n_markers))


@pytest.mark.parametrize("ext", ["trc", "c3d"])
def test_round_trip(tmp_path: Path, test_data: Path, ext: str) -> None:
    d = read_mocap(test_data / "c3d/qualisys_200hz_fullbody.c3d")
    p = d.positions.copy()
    p[10:20, 3] = np.nan
    d = d.with_positions(p)
    out = tmp_path / f"x.{ext}"
    write_mocap(d, out)
    e = read_mocap(out)
    assert d.equals(e, atol=1e-4)
    assert e.first_frame == 705 and e.up_axis == d.up_axis


def test_marker_data_record_validates() -> None:
    with pytest.raises(ValueError):
        MarkerData(positions=np.zeros((3, 2, 3)), labels=("a",), rate_hz=100.0)
    with pytest.raises(ValueError):
        MarkerData(positions=np.zeros((3, 1, 3)), labels=("a",), rate_hz=0.0)


# ---------------------------------------------------------------- bad input, via the CLI


def test_cli_info_ok(test_data: Path) -> None:
    code, out, err = run_cli(["mocap", "info", str(test_data / "trc/subject01_walk1.trc"), "--json"])
    assert code == 0, err
    assert '"frames": 151' in out and '"markers": 41' in out


def test_malformed_c3d_read_by_the_header(test_data: Path) -> None:
    """Phoenix's DANCE.C3D (POINT:DATA_START 0, POINT:FRAMES 500 for 499 frames, a float ANALOG:OFFSET that
    ezc3d refuses): the header locates the 499 x 40 point block, so it is read — with a warning for each
    contradiction — and the points are a smooth body motion (README: X is vertical)."""
    f = test_data / "c3d/malformed_phoenix_dance.c3d"
    code, out, err = run_cli(["mocap", "info", str(f), "--json"])
    assert code == 0, err
    assert "Traceback" not in err
    warns = [ln for ln in err.splitlines() if ln.startswith("kinlab: warning:")]
    assert any("POINT:DATA_START is 0" in w and "block 8" in w and "contradicts itself" in w for w in warns), err
    assert any("POINT:FRAMES says 500" in w for w in warns), err
    assert any("ezc3d" in w and "OFFSET" in w for w in warns), err
    d = read_mocap(f, warn=False)
    assert (d.n_frames, d.n_markers) == (499, 40) and d.up_axis == "+X"
    step = np.linalg.norm(np.diff(d.positions, axis=0), axis=2)
    assert np.nanmax(np.abs(d.positions)) < 3000 and np.nanmedian(step) < 20  # mm per frame at 65 Hz


def test_truncated_c3d(test_data: Path) -> None:
    f = test_data / "c3d/truncated_optotrak.c3d"
    code, out, err = run_cli(["mocap", "info", str(f)])
    assert code == 2
    assert str(f) in err and "truncated" in err and "1149" in err and "29 complete frames" in err


def _trc_copy(test_data: Path, tmp_path: Path, edit) -> Path:
    lines = (test_data / "trc/subject01_walk1.trc").read_text().splitlines()
    lines = edit(lines)
    out = tmp_path / "edited.trc"
    out.write_text("\n".join(lines) + "\n")
    return out


def test_trc_unknown_units(test_data: Path, tmp_path: Path) -> None:
    def edit(lines: list[str]) -> list[str]:
        lines[2] = lines[2].replace("\tmm\t", "\tfurlong\t")
        return lines

    f = _trc_copy(test_data, tmp_path, edit)
    with pytest.raises(UnitsError):
        read_mocap(f)
    code, _, err = run_cli(["mocap", "info", str(f)])
    assert code == 2 and "furlong" in err and str(f) in err


def test_trc_in_metres_is_converted(test_data: Path, tmp_path: Path) -> None:
    ref = read_mocap(test_data / "trc/subject01_walk1.trc")

    def edit(lines: list[str]) -> list[str]:
        lines[2] = lines[2].replace("\tmm\t", "\tm\t")
        for i in range(6, len(lines)):
            parts = lines[i].split("\t")
            lines[i] = "\t".join(parts[:2] + [f"{float(v) / 1000:.9f}" if v.strip() else "" for v in parts[2:]])
        return lines

    d = read_mocap(_trc_copy(test_data, tmp_path, edit))
    assert d.source_units == "m"
    assert np.allclose(d.positions, ref.positions, atol=1e-3, equal_nan=True)


def test_trc_truncated(test_data: Path, tmp_path: Path) -> None:
    f = _trc_copy(test_data, tmp_path, lambda lines: lines[:60])
    code, _, err = run_cli(["mocap", "info", str(f)])
    assert code == 2 and "truncated" in err and "151" in err and str(f) in err


def test_trc_non_numeric(test_data: Path, tmp_path: Path) -> None:
    def edit(lines: list[str]) -> list[str]:
        parts = lines[20].split("\t")
        parts[5] = "12,5"  # marker 2 (L.ASIS) X
        lines[20] = "\t".join(parts)
        return lines

    f = _trc_copy(test_data, tmp_path, edit)
    code, _, err = run_cli(["mocap", "info", str(f)])
    assert code == 2 and "line 21" in err and "L.ASIS" in err


def test_unknown_extension_and_not_c3d(tmp_path: Path) -> None:
    f = tmp_path / "x.mat"
    f.write_bytes(b"123")
    code, _, err = run_cli(["mocap", "info", str(f)])
    assert code == 2 and ".mat" in err
    g = tmp_path / "x.c3d"
    g.write_bytes(bytes(2048))
    code, _, err = run_cli(["mocap", "info", str(g)])
    assert code == 2 and "not a C3D file" in err


def test_c3d_unknown_units(tmp_path: Path) -> None:
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("a", "b")
    c.add_parameter("POINT", "UNITS", ["ft"])
    c["data"]["points"] = np.ones((4, 2, 10))
    f = tmp_path / "ft.c3d"
    c.write(str(f))
    code, _, err = run_cli(["mocap", "info", str(f)])
    assert code == 2 and "'ft'" in err and "POINT:UNITS" in err


def test_corrupted_c3d_never_crashes(test_data: Path, tmp_path: Path) -> None:
    """Fault injection: random corruptions of header / parameter bytes end in a clean error, never a crash.

    Run in a subprocess so that a segfault in the C3D library fails this test instead of killing pytest.
    """
    src = test_data / "c3d/motion_analysis_jump.c3d"
    script = textwrap.dedent(f"""
        import numpy as np, sys
        from pathlib import Path
        from capture.mocapfile import read_mocap
        from capture.errors import CaptureError
        rng = np.random.default_rng(7)
        raw = bytearray(Path({str(src)!r}).read_bytes())
        pblock = raw[0]
        lo, hi = 0, (pblock - 1) * 512 + 3 * 512
        ok = err = 0
        for i in range(150):
            b = bytearray(raw)
            for j in rng.integers(lo, hi, size=int(rng.integers(1, 6))):
                b[j] = int(rng.integers(0, 256))
            f = Path({str(tmp_path)!r}) / f"c{{i}}.c3d"
            f.write_bytes(bytes(b))
            print(i, flush=True)
            try:
                read_mocap(f)
                ok += 1
            except CaptureError as e:
                assert str(f) in str(e), e
                err += 1
        print("done", ok, err)
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, f"rc={r.returncode} last case: {r.stdout.splitlines()[-1:]} {r.stderr[-2000:]}"
    assert "done" in r.stdout
