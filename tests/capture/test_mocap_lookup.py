"""The one rule for a session's MOCAP export (capture/mocapfile/lookup.py), used by calibration and postproc."""

from __future__ import annotations

import pytest

from capture.errors import MocapFileError
from capture.mocapfile.lookup import find_session_mocap


@pytest.mark.parametrize(
    "names, pick",
    [
        (["mocap.trc"], "mocap.trc"),
        (["mocap.c3d"], "mocap.c3d"),
        (["mocap.c3d", "other.trc", "mocap.csv"], "mocap.c3d"),
    ],
)
def test_the_only_export_is_used(tmp_path, names, pick):
    for n in names:
        (tmp_path / n).write_bytes(b"x")
    assert find_session_mocap(tmp_path) == tmp_path / pick


def test_none_names_the_folder_and_the_option(tmp_path):
    (tmp_path / "mocap.trc").mkdir()  # a folder is not an export
    with pytest.raises(MocapFileError, match=r"no mocap\.trc or mocap\.c3d .* --mocap FILE") as e:
        find_session_mocap(tmp_path)
    assert str(tmp_path) in str(e.value)


def test_both_is_refused_not_guessed(tmp_path):
    for n in ("mocap.trc", "mocap.c3d"):
        (tmp_path / n).write_bytes(b"x")
    with pytest.raises(MocapFileError, match=r"both mocap\.trc and mocap\.c3d .* does not guess .* --mocap FILE"):
        find_session_mocap(tmp_path)


def test_calibration_and_postproc_use_the_same_rule(tmp_path):
    from calibration.errors import InputError
    from calibration.mocapfile import find_mocap as calib_find
    from postproc.errors import PostprocError
    from postproc.groundtruth import find_mocap as post_find

    (tmp_path / "mocap.c3d").write_bytes(b"x")
    assert calib_find(tmp_path) == post_find(tmp_path) == tmp_path / "mocap.c3d"
    (tmp_path / "mocap.trc").write_bytes(b"x")
    with pytest.raises(InputError, match="both"):
        calib_find(tmp_path)
    with pytest.raises(PostprocError, match="both"):
        post_find(tmp_path)
