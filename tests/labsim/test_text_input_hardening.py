"""Damaged text inputs of the virtual lab through `kinlab sim trial` (issue 11): a subject YAML that
is not UTF-8 or has impossible values, an AMC value `nan` (was `ValueError: Points cannot contain NaN`)."""

import shutil

import pytest

from kinlab.__main__ import main


def _run(capsys, args):
    with pytest.raises(SystemExit) as e:
        main(["sim", "trial", *args])
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("kinlab: error:")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("value", ["nan", "inf", "1e308", "-1e7"])
def test_amc_non_finite_value(capsys, tmp_path, test_data, value):
    for f in ("35.asf", "35_01.amc"):
        shutil.copy(test_data / "cmu" / f, tmp_path / f)
    amc = tmp_path / "35_01.amc"
    lines = amc.read_text().splitlines()
    ln = next(i for i, line in enumerate(lines, 1) if line.startswith("lfemur"))
    lines[ln - 1] = f"lfemur 1.0 {value} 2.0"
    amc.write_text("\n".join(lines) + "\n")
    err = _run(capsys, [str(tmp_path / "o"), "--motion", f"amc:{tmp_path / '35.asf'}:{amc}"])
    assert f"35_01.amc:{ln}: value '{value}' is not a finite number" in err and "restore it" in err


@pytest.mark.parametrize(
    "body,named",
    [
        (b"name: P\nsex: male\nheight_m: 1.8\n# \xff\xfe\n", "not UTF-8 text"),
        (b"name: P\nsex: male\nheight_m: .nan\n", "height_m must be within"),
        (b"name: P\nsex: male\nheight_m: 1.8\nlengths: {thigh: 7.0}\n", "thigh must be a length"),
        (b"name: P\nsex: male\nheight_m: 1.8\nshirt_rgb: [1, 2, 1e308]\n", "bad value"),
        (b"name: P\nsex: male\nheight_m: 1.8\nshirt_rgb: [1, 2, 300]\n", "shirt_rgb must be three integers"),
    ],
)
def test_bad_subject_yaml_values(capsys, tmp_path, body, named):
    p = tmp_path / "p.yaml"
    p.write_bytes(body)
    err = _run(capsys, [str(tmp_path / "o"), "--subject", str(p)])
    assert "p.yaml" in err and named in err


@pytest.mark.parametrize(
    "line,key", [(b"girth: abc\n", "girth"), (b"speed: null\n", "speed"), (b"lengths: {shank: '0.4'}\n", "shank")]
)
def test_subject_yaml_non_number_named(capsys, tmp_path, line, key):
    """Found by bench/fuzz_text.py: a string where a number belongs said only "'<=' not supported ..."."""
    p = tmp_path / "p.yaml"
    p.write_bytes(b"name: P\nsex: male\nheight_m: 1.8\n" + line)
    err = _run(capsys, [str(tmp_path / "o"), "--subject", str(p)])
    assert "p.yaml" in err and f"{key} must be a number" in err


@pytest.mark.parametrize(
    "drop,named",
    [("thorax lowerneck", "lowerneck, upperneck, head"), ("rwrist rhand", "rhand, rfingers, rthumb")],
)
def test_asf_hierarchy_line_missing(capsys, tmp_path, test_data, drop, named):
    """Found by bench/fuzz_text.py: a dropped :hierarchy line left bones without a parent
    (`KeyError: 'lowerneck'` in retargeting); now the bones that hang from nothing are named."""
    for f in ("35.asf", "35_01.amc"):
        shutil.copy(test_data / "cmu" / f, tmp_path / f)
    asf = tmp_path / "35.asf"
    asf.write_text("\n".join(ln for ln in asf.read_text().splitlines() if not ln.strip().startswith(drop)) + "\n")
    err = _run(capsys, [str(tmp_path / "o"), "--motion", f"amc:{asf}:{tmp_path / '35_01.amc'}", "--seconds", "0.05"])
    assert "35.asf" in err and named in err and "not connected to root" in err


@pytest.mark.parametrize(
    "old,new,named",
    [
        ("axis 0 0 -20   XYZ", "axis 0 0 -2\t0   XYZ", "'axis' needs three angles and an order like XYZ, got 5"),
        ("axis 0 0 -20   XYZ", "axis 0 0 -20   XQZ", "axis order 'XQZ' is not a permutation of XYZ"),
    ],
)
def test_asf_axis_line_damaged(capsys, tmp_path, test_data, old, new, named):
    """Found by bench/fuzz_text.py: a tab splitting a number of an 'axis' line shifted '-90' into the Euler
    order (`KeyError: '-'`, after three wrong angles were taken)."""
    for f in ("35.asf", "35_01.amc"):
        shutil.copy(test_data / "cmu" / f, tmp_path / f)
    asf = tmp_path / "35.asf"
    text = asf.read_text()
    assert old in text
    asf.write_text(text.replace(old, new, 1))
    err = _run(capsys, [str(tmp_path / "o"), "--motion", f"amc:{asf}:{tmp_path / '35_01.amc'}", "--seconds", "0.05"])
    assert "35.asf:" in err and named in err
