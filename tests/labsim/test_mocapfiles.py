"""TRC / C3D writers: read back with ezc3d and the TRC parser; bad input; byte determinism."""

import ezc3d
import numpy as np
import pytest

from labsim.errors import LabsimError
from labsim.mocapfiles import read_trc, write_c3d, write_trc


def _data(rng, T=40, K=4):
    x = rng.normal(size=(T, K, 3)) * 500.0
    x[3:9, 1] = np.nan
    x[0, 3] = np.nan
    return ["RSHF", "RSHB", "LSHF", "Unlabeled01"], x


def test_trc_roundtrip(tmp_path, rng):
    names, x = _data(rng)
    p = tmp_path / "m.trc"
    write_trc(p, names, x, 200.0, first_frame=1)
    d = read_trc(p)
    assert d.names == tuple(names) and d.rate_hz == 200.0 and d.units == "mm"
    assert np.array_equal(np.isnan(d.xyz), np.isnan(x))
    assert np.nanmax(np.abs(d.xyz - x)) < 1e-4
    assert d.frames[0] == 1 and d.frames[-1] == 40
    assert np.allclose(d.times, np.arange(40) / 200.0)


def test_trc_layout_matches_motion_analysis(tmp_path, rng, test_data):
    """Same 5-line header layout as a real Motion Analysis export in tests/data/trc."""
    names, x = _data(rng)
    p = tmp_path / "m.trc"
    write_trc(p, names, x, 200.0)
    ours = p.read_text().split("\n")
    real = (test_data / "trc" / "DM_ngait_og1_new.trc").read_text().split("\n")
    assert ours[0].split("\t")[:3] == real[0].split("\t")[:3]
    assert ours[1] == real[1].rstrip("\r")
    assert ours[3].split("\t")[:2] == real[3].split("\t")[:2]
    assert ours[4].split("\t")[2:5] == ["X1", "Y1", "Z1"] == real[4].split("\t")[2:5]
    assert ours[5].strip() == "" and real[5].strip() == ""
    # and our parser reads the real file
    d = read_trc(test_data / "trc" / "subject01_walk1.trc")
    assert d.xyz.shape == (151, 41, 3)


def test_c3d_roundtrip(tmp_path, rng):
    names, x = _data(rng)
    p = tmp_path / "m.c3d"
    write_c3d(p, names, x, 200.0, first_frame=5)
    c = ezc3d.c3d(str(p))
    assert list(c["parameters"]["POINT"]["LABELS"]["value"]) == names
    assert c["parameters"]["POINT"]["RATE"]["value"][0] == 200.0
    assert c["parameters"]["POINT"]["UNITS"]["value"] == ["mm"]
    assert c["header"]["points"]["first_frame"] + 1 == 5
    pts = np.transpose(c["data"]["points"][:3], (2, 1, 0))
    assert np.array_equal(np.isnan(pts), np.isnan(x))
    assert np.nanmax(np.abs(pts - x)) < 1e-3


def test_byte_identical(tmp_path, rng):
    names, x = _data(rng)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for w, ext in ((write_trc, "trc"), (write_c3d, "c3d")):
        w(tmp_path / "a" / f"m.{ext}", names, x, 200.0)
        w(tmp_path / "b" / f"m.{ext}", names, x, 200.0)
        assert (tmp_path / "a" / f"m.{ext}").read_bytes() == (tmp_path / "b" / f"m.{ext}").read_bytes()


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(rate_hz=-200.0), "rate_hz"),
        (dict(names=["A", "A", "B", "C"]), "unique"),
        (dict(names=["A", "B"]), "marker names"),
        (dict(names=["A", "B\tX", "C", "D"]), "bad marker name"),
    ],
)
def test_bad_input(tmp_path, rng, kw, msg):
    names, x = _data(rng)
    args = dict(names=names, xyz=x, rate_hz=200.0)
    args.update(kw)
    for w in (write_trc, write_c3d):
        with pytest.raises(LabsimError, match=msg):
            w(tmp_path / "x.trc", **args)


def test_read_trc_malformed(tmp_path, rng):
    names, x = _data(rng)
    p = tmp_path / "m.trc"
    write_trc(p, names, x, 200.0)
    lines = p.read_text().split("\n")
    lines[10] = lines[10].replace("\t", "\tabc", 3)
    p.write_text("\n".join(lines))
    with pytest.raises(LabsimError, match=r"m\.trc:11"):
        read_trc(p)
