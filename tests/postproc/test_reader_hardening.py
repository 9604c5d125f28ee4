"""Vendor-file readers on damaged and self-contradicting files, through the CLI (issue 11).

Each damaged file is an edited copy of a carried real file (tests/data) made in tmp_path:
a wrong unit, an impossible frame rate or coordinate is refused naming the line/frame, marker and
what to do; files that other readers accept (empty tab columns in a TRC header, a C3D whose
POINT:DATA_START disagrees with the header's data pointer) are read, with a warning where the
file contradicts itself.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from postproc_helpers import run_cli

from capture.mocapfile import read_mocap

TRC = "trc/subject01_walk1.trc"
C3D = "c3d/motion_analysis_jump.c3d"


def _error_line(code: int, err: str) -> str:
    assert code == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert len(lines) == 1, err
    return lines[0]


def _trc_edit(test_data: Path, tmp_path: Path, edit, name: str = "edited.trc") -> Path:
    lines = (test_data / TRC).read_text().split("\n")
    out = tmp_path / name
    out.write_text("\n".join(edit(lines)))
    return out


def _set_field(lines: list[str], row: int, col: int, value: str) -> list[str]:
    parts = lines[row].split("\t")
    parts[col] = value
    lines[row] = "\t".join(parts)
    return lines


def test_trc_mm_numbers_declared_metres_refused(test_data: Path, tmp_path: Path) -> None:
    """The probe's case: Units 'm' on a file in mm post-processed to an empty ground truth with exit 0."""
    f = _trc_edit(test_data, tmp_path, lambda ls: _set_field(ls, 2, 4, "m"))
    line = _error_line(*run_cli(["mocap", "info", str(f)])[::2])
    assert str(f) in line and "Units says 'm'" in line and "probably in mm" in line and "fix" in line


@pytest.mark.parametrize("rate", ["inf", "1e308", "nan", "-60", "0.001"])
def test_trc_impossible_rate_refused(test_data: Path, tmp_path: Path, rate: str) -> None:
    f = _trc_edit(test_data, tmp_path, lambda ls: _set_field(ls, 2, 0, rate))
    line = _error_line(*run_cli(["mocap", "info", str(f)])[::2])
    assert str(f) in line and "DataRate" in line and ("re-export" in line or "header says" in line)


@pytest.mark.parametrize("value", ["inf", "-inf", "1e308", "-2.5e6"])
def test_trc_damaged_coordinate_refused(test_data: Path, tmp_path: Path, value: str) -> None:
    # data line 11 of the file (index 10), field 5 = marker 2 (L.ASIS) X
    f = _trc_edit(test_data, tmp_path, lambda ls: _set_field(ls, 10, 5, value))
    line = _error_line(*run_cli(["mocap", "info", str(f)])[::2])
    assert str(f) in line and "line 11" in line and "marker 'L.ASIS' X" in line and "leave the sample empty" in line


def test_trc_nan_coordinate_reads_as_missing(test_data: Path, tmp_path: Path) -> None:
    """'nan' (as some writers put it) is a missing sample, like an empty field: documented in docs/postproc.md."""
    ref = read_mocap(test_data / TRC)
    d = read_mocap(_trc_edit(test_data, tmp_path, lambda ls: _set_field(ls, 10, 5, "nan")))
    assert np.isnan(d.positions[4, 1]).all()
    assert int((~d.valid()).sum()) == int((~ref.valid()).sum()) + 1


@pytest.mark.parametrize("which", [(1,), (2,), (1, 2)])
def test_trc_header_with_empty_tab_columns_is_read(test_data: Path, tmp_path: Path, which: tuple[int, ...]) -> None:
    """Header fields separated by empty tab columns (as some OpenSim example files are written)."""

    def edit(lines: list[str]) -> list[str]:
        for i in which:
            lines[i] = "\t\t".join(lines[i].split("\t"))
        return lines

    f = _trc_edit(test_data, tmp_path, edit)
    code, out, err = run_cli(["mocap", "info", str(f), "--json"])
    assert code == 0, err
    ref = read_mocap(test_data / TRC)
    d = read_mocap(f)
    assert d.equals(ref) and d.rate_hz == 60.0 and d.source_units == "mm"


# --- C3D -------------------------------------------------------------------------------------------


def _param_data_offset(b: bytes, group: str, name: str) -> int:
    """Byte offset of the data of parameter GROUP:NAME in a little-endian (Intel/DEC) C3D."""
    off = (b[0] - 1) * 512 + 4
    groups: dict[int, str] = {}
    entries = []
    while True:
        nchar, gid = abs(struct.unpack("b", b[off : off + 1])[0]), struct.unpack("b", b[off + 1 : off + 2])[0]
        if nchar == 0:
            break
        nm = b[off + 2 : off + 2 + nchar].decode().upper()
        p = off + 2 + nchar
        nxt = struct.unpack("<h", b[p : p + 2])[0]
        if gid < 0:
            groups[-gid] = nm
        else:
            entries.append((gid, nm, p + 2))
        if nxt == 0:
            break
        off = p + nxt
    for gid, nm, body in entries:
        if groups.get(gid) == group and nm == name:
            return body + 2 + b[body + 1]
    raise AssertionError(f"{group}:{name} not found")


def test_c3d_data_start_disagreeing_with_header_is_read_with_warning(test_data: Path, tmp_path: Path) -> None:
    """ezc3d follows the header's data pointer (word 9); kinlab does too, and warns."""
    b = bytearray((test_data / C3D).read_bytes())
    off = _param_data_offset(bytes(b), "POINT", "DATA_START")
    assert struct.unpack("<h", b[off : off + 2])[0] == 13
    b[off : off + 2] = struct.pack("<h", 40)  # inside the file, but not where the data are
    f = tmp_path / "ds.c3d"
    f.write_bytes(bytes(b))
    code, out, err = run_cli(["mocap", "info", str(f), "--json"])
    assert code == 0, err
    warn = [ln for ln in err.splitlines() if ln.startswith("kinlab: warning:")]
    assert any(
        str(f) in w and "POINT:DATA_START is 40" in w and "block 13" in w and "contradicts itself" in w for w in warn
    ), err
    assert read_mocap(f, warn=False).equals(read_mocap(test_data / C3D, warn=False))


def test_c3d_data_that_cannot_be_located_refused(test_data: Path, tmp_path: Path) -> None:
    b = bytearray((test_data / C3D).read_bytes())
    off = _param_data_offset(bytes(b), "POINT", "DATA_START")
    b[off : off + 2] = struct.pack("<h", 0)
    b[16:18] = struct.pack("<H", 9000)  # header word 9: past the end of the file
    f = tmp_path / "lost.c3d"
    f.write_bytes(bytes(b))
    line = _error_line(*run_cli(["mocap", "info", str(f)])[::2])
    assert str(f) in line and "POINT:DATA_START is 0" in line and "block 9000" in line and "cannot be located" in line


def _float_c3d(path: Path, xyz: np.ndarray, units: str = "mm") -> Path:
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(f"M{k}" for k in range(xyz.shape[1]))
    c.add_parameter("POINT", "UNITS", [units])
    p = np.ones((4, xyz.shape[1], xyz.shape[0]))
    p[:3] = np.transpose(xyz, (2, 1, 0))
    c["data"]["points"] = p
    c.write(str(path))
    return path


def _body(rng: np.random.Generator, T: int = 40) -> np.ndarray:
    return np.array([0.0, 0.0, 1000.0]) + rng.normal(0, 300, size=(1, 6, 3)) + rng.normal(0, 2, size=(T, 6, 3))


def test_c3d_damaged_coordinate_refused(tmp_path: Path, rng: np.random.Generator) -> None:
    xyz = _body(rng)
    xyz[7, 2, 1] = 1e30
    f = _float_c3d(tmp_path / "big.c3d", xyz)
    line = _error_line(*run_cli(["mocap", "info", str(f)])[::2])
    assert str(f) in line and "frame 8: marker 'M2' Y" in line


def test_c3d_mm_numbers_declared_metres_refused(tmp_path: Path, rng: np.random.Generator) -> None:
    f = _float_c3d(tmp_path / "m.c3d", _body(rng), units="m")
    line = _error_line(*run_cli(["mocap", "info", str(f)])[::2])
    assert str(f) in line and "POINT:UNITS" in line and "says 'm'" in line and "probably in mm" in line
    ok = _float_c3d(tmp_path / "ok.c3d", _body(rng) / 1000.0, units="m")  # real metres: read, in mm
    assert 200 < np.nanmax(np.abs(read_mocap(ok).positions)) < 5000


# --- through kinlab postproc -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def trc_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from postproc_synth import make_session

    d = tmp_path_factory.mktemp("hard") / "S1_M01_T1"
    make_session(d, np.random.default_rng(5), duration_s=2.0, ext="trc")
    return d


def _session_copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / src.name
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("groundtruth.mcap", "subject.yaml", "report"))
    return dst


def test_postproc_refuses_mm_trc_declared_metres(trc_session: Path, tmp_path: Path) -> None:
    d = _session_copy(trc_session, tmp_path)
    f = d / "mocap.trc"
    lines = f.read_text().split("\n")
    f.write_text("\n".join(_set_field(lines, 2, 4, "m")))
    line = _error_line(*run_cli(["postproc", str(d), "--calibration", str(d / "calibration.yaml")])[::2])
    assert str(f) in line and "Units says 'm'" in line
    assert not (d / "groundtruth.mcap").exists()


def _calib_edit(d: Path, edit) -> Path:
    import yaml

    doc = yaml.safe_load((d / "calibration.yaml").read_text())
    edit(doc)
    out = d / "edited_calibration.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def _set(path: tuple, value):
    def edit(doc):
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value

    return edit


@pytest.mark.parametrize(
    "path,value,named",
    [
        (("T_world_camera", "matrix", 0, 3), float("nan"), "T_world_camera.matrix row 1 column 4 is nan"),
        (("T_world_camera", "matrix", 1, 3), 1e308, "T_world_camera.matrix translation"),
        (("T_world_camera", "matrix", 3), [0.0, 0.0, 1.0, 1.0], "T_world_camera.matrix row 4"),
        (("T_world_camera", "matrix", 0, 0), float("inf"), "T_world_camera.matrix row 1 column 1 is inf"),
        (("camera_matrix", "data", 0), float("nan"), "camera_matrix.data[0] (fx) is nan"),
        (("camera_matrix", "data", 0), 1e308, "camera_matrix fx is 1e+308"),
        (("camera_matrix", "data", 2), float("inf"), "camera_matrix.data[2] (cx) is inf"),
        (("distortion_coefficients", "data", 0), float("nan"), "distortion_coefficients.data[0] (k1) is nan"),
    ],
)
def test_postproc_refuses_damaged_calibration(
    trc_session: Path,
    tmp_path: Path,
    path: tuple,
    value: object,
    named: str,
) -> None:
    d = _session_copy(trc_session, tmp_path)
    cal = _calib_edit(d, _set(path, value))
    line = _error_line(*run_cli(["postproc", str(d), "--calibration", str(cal)])[::2])
    assert str(cal) in line and named in line and "restore the file" in line
    assert not (d / "groundtruth.mcap").exists()


def test_postproc_refuses_translation_disagreeing_with_matrix(trc_session: Path, tmp_path: Path) -> None:
    """calibration.yaml's translation_mm (written beside the matrix) edited: the file contradicts itself."""
    d = _session_copy(trc_session, tmp_path)

    def edit(doc):
        M = np.asarray(doc["T_world_camera"]["matrix"])
        doc["T_world_camera"]["translation_mm"] = [float("nan"), float(M[1, 3]), float(M[2, 3])]

    cal = _calib_edit(d, edit)
    line = _error_line(*run_cli(["postproc", str(d), "--calibration", str(cal)])[::2])
    assert str(cal) in line and "translation_mm" in line and "contradicts itself" in line


def test_postproc_refuses_calibration_not_utf8(trc_session: Path, tmp_path: Path) -> None:
    d = _session_copy(trc_session, tmp_path)
    raw = (d / "calibration.yaml").read_bytes()
    cut = raw.index(b"\n", raw.index(b"camera_matrix")) + 1
    cal = d / "latin1.yaml"
    cal.write_bytes(raw[:cut] + b"# \xe9t\xe9\n" + raw[cut:])
    line = _error_line(*run_cli(["postproc", str(d), "--calibration", str(cal)])[::2])
    n = raw[:cut].count(b"\n") + 1
    assert str(cal) in line and f"line {n}: byte 0xe9 is not UTF-8" in line and "save it as UTF-8" in line


# --- the tracker's subject file (written by postproc, read by `kinlab track`) ---------------------


def _subject_file(d: Path, edit=None, raw_tail: bytes = b"") -> Path:
    import yaml

    from tracker.skeleton import default_dims

    doc = default_dims().to_yaml_doc()
    if edit:
        edit(doc)
    p = d / "bad_subject.yaml"
    p.write_bytes(yaml.safe_dump(doc).encode() + raw_tail)
    return p


@pytest.mark.parametrize("value", ["abc", float("nan"), -5.0, 1e308])
def test_track_refuses_bad_bone_length(trc_session: Path, tmp_path: Path, value: object) -> None:
    """A bone length 'abc' in subject.yaml was a ValueError traceback."""
    d = _session_copy(trc_session, tmp_path)
    subj = _subject_file(d, lambda doc: doc["bones"]["RS-RE"].__setitem__("length", value))
    line = _error_line(
        *run_cli(["track", str(d), "--calibration", str(d / "calibration.yaml"), "--subject", str(subj)])[::2]
    )
    assert str(subj) in line and "bones.RS-RE.length" in line and "kinlab postproc" in line


def test_track_refuses_subject_file_not_utf8(trc_session: Path, tmp_path: Path) -> None:
    d = _session_copy(trc_session, tmp_path)
    subj = _subject_file(d, raw_tail=b"# \xff\n")
    line = _error_line(
        *run_cli(["track", str(d), "--calibration", str(d / "calibration.yaml"), "--subject", str(subj)])[::2]
    )
    assert str(subj) in line and "not UTF-8" in line


def test_c3d_missing_analog_parameters_do_not_reach_ezc3d(test_data: Path, tmp_path: Path) -> None:
    """Found by bench/fuzz_text.py: 4 zero bytes at the ANALOG:BITS entry end the parameter chain early;
    ezc3d then segfaults on the analog block. kinlab reads the points by the header (they are intact) and
    warns. Run in a subprocess: a regression would kill the interpreter."""
    import subprocess
    import sys

    b = bytearray((test_data / C3D).read_bytes())
    off = _param_data_offset(bytes(b), "ANALOG", "BITS")
    entry = off - 2 - 2 - len("BITS") - 2  # data <- type, ndim (no dims) <- next <- name <- nchar, gid
    assert b[entry + 2 : entry + 6] == b"BITS"
    b[entry : entry + 4] = bytes(4)
    f = tmp_path / "chain.c3d"
    f.write_bytes(bytes(b))
    cp = subprocess.run(
        [sys.executable, "-m", "kinlab", "mocap", "info", str(f), "--json"], capture_output=True, text=True, timeout=120
    )
    assert cp.returncode == 0, cp.stderr
    assert "ANALOG:SCALE" in cp.stderr and "raw reader" in cp.stderr and "kinlab: warning:" in cp.stderr
    assert read_mocap(f, warn=False).equals(read_mocap(test_data / C3D, warn=False))
