"""`kinlab track` / `kinlab evaluate` on real (small) session folders, and every bad input via the CLI."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent))
import sessions  # noqa: E402

from kinlab.__main__ import main  # noqa: E402


def _run(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


def _ok(argv, capsys):
    main(argv)
    return capsys.readouterr().out


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    s = sessions.make(tmp_path_factory.mktemp("ok") / "S1_M01_T1", T=12, empty_frames=(6,), gt_nan=((3, 4), (4, 4)))
    # the synthetic arms rise 0.2 rad per frame, too fast for the zero-order dynamics alone
    # (the default, thesis configuration: 8-11 cm); the IK proposals follow them (~5 cm)
    main(["track", str(s), "--particles", "120", "--runs", "2", "--json", "--ik"])
    return s


def test_track_writes_tracking_report_plots_video(tracked):
    s = tracked
    for f in ("tracking.mcap", "report/metrics.json", "report/jae.png", "report/ae.png", "report/overlay.mp4"):
        assert (s / f).is_file() and (s / f).stat().st_size > 0, f
    doc = json.loads((s / "report/metrics.json").read_text())
    assert doc["frames"] == 12
    assert doc["status_counts"]["no body"] == 1 and doc["no_body_frames"] == [106]  # marked, and it went on
    assert doc["oae"] < 0.10
    assert len(doc["oae_runs"]) == 2 and doc["oae_std_over_runs"] is not None
    assert doc["n_gt_missing"] == 2  # the two NaN ground-truth joints are excluded and counted
    assert doc["fps"] > 0


def test_tracking_mcap_holds_joints_detections_skeleton(tracked):
    from capture.sessionreader import SessionReader

    with SessionReader(tracked, "tracking.mcap") as r:
        t = r.topics
        assert t["/tracker/joints"].count == 12 and t["/tracker/detections"].count == 12
        assert t["/tracker/skeleton"].count == 12
        dets = [m.msg for m in r.iter_messages(["/tracker/detections"])]
        assert dets[6].empty and not dets[0].empty
        assert list(dets[0].names) == ["H", "RHd", "LHd", "RFt", "LFt"]
        js = [m.msg for m in r.iter_messages(["/tracker/joints"])]
        assert np.all(np.asarray(js[6].flags) == 2) and np.all(np.asarray(js[0].flags) == 0)
        assert "tracker" in r.metadata


def test_evaluate_table_and_json(tracked, capsys):
    out = _ok(["evaluate", str(tracked)], capsys)
    assert "M1" in out and "S1" in out and "thesis" in out
    doc = json.loads(_ok(["evaluate", str(tracked), "--json"], capsys))
    assert doc["sessions"][0]["motion"] == "M1" and doc["sessions"][0]["n_gt_missing"] == 2
    assert 0 < doc["table_cm"]["M1"]["S1"] < 10


def test_auto_init_without_ground_truth(tmp_path, capsys):
    s = sessions.make(tmp_path / "S2_M01_T1", T=6, groundtruth=False, subj="S2")
    out = _ok(
        [
            "track",
            str(s),
            "--init",
            "auto",
            "--particles",
            "100",
            "--no-video",
            "--calibration",
            str(s / "calibration.yaml"),
        ],
        capsys,
    )
    assert "not scored" in out
    doc = json.loads((s / "report/metrics.json").read_text())
    assert doc["status_counts"]["tracked"] >= 4 and doc["oae"] is None


def test_no_depth(tmp_path, capsys):
    s = sessions.make(tmp_path / "s", T=3, depth=False)
    code, _, err = _run(["track", str(s)], capsys)
    assert code == 2 and "no depth frames" in err and "/kinect/depth/image_raw" in err


def test_no_calibration(tmp_path, capsys):
    s = sessions.make(tmp_path / "s", T=3, calibration=False, groundtruth=False)
    code, _, err = _run(["track", str(s), "--init", "auto"], capsys)
    assert code == 2 and "no calibration" in err and "kinlab calibrate" in err


def test_no_subject_file_says_which_stage(tmp_path, capsys):
    s = sessions.make(tmp_path / "s", T=3, subject=False)
    code, _, err = _run(["track", str(s)], capsys)
    assert code == 2 and "subject.yaml" in err and "kinlab postproc" in err


def test_truth_init_without_ground_truth(tmp_path, capsys):
    s = sessions.make(tmp_path / "s", T=3, groundtruth=False)
    code, _, err = _run(["track", str(s), "--calibration", str(s / "calibration.yaml")], capsys)
    assert code == 2 and "--init truth needs ground truth" in err and "--init auto" in err


def test_truth_init_with_a_cut_ground_truth_says_so(tmp_path, capsys):
    """bench/fuzz_text.py groundtruth.track (seed 3111): a groundtruth.mcap cut before its first joint row was
    called missing ("needs ground truth (groundtruth.mcap)") although the file is there."""
    s = sessions.make(tmp_path / "s", T=3)
    gt = s / "groundtruth.mcap"
    data = gt.read_bytes()
    gt.write_bytes(data[:64])
    code, _, err = _run(["track", str(s), "--calibration", str(s / "calibration.yaml")], capsys)
    assert code == 2 and "Traceback" not in err, err
    assert "groundtruth.mcap holds no readable ground truth (the file is cut or damaged)" in err, err
    assert "kinlab postproc" in err and "--init auto" in err


def test_absurd_bone_length(tmp_path, capsys):
    s = sessions.make(tmp_path / "s", T=3)
    doc = yaml.safe_load((s / "subject.yaml").read_text())
    doc["bones"]["LS-LE"]["length"] = 31.0  # 3.1 cm upper arm (cm typed where mm belongs)
    (s / "subject.yaml").write_text(yaml.safe_dump(doc))
    code, _, err = _run(["track", str(s)], capsys)
    assert code == 2 and "LS-LE" in err and "31 mm" in err and str(s / "subject.yaml") in err


def test_not_a_session_and_bad_options(tmp_path, capsys):
    code, _, err = _run(["track", str(tmp_path)], capsys)
    assert code == 2 and "no capture.mcap" in err
    s = sessions.make(tmp_path / "s", T=3)
    code, _, err = _run(["track", str(s), "--particles", "10,20"], capsys)
    assert code == 2 and "--particles needs 9" in err
    code, _, err = _run(["track", str(s), "--init", "magic"], capsys)
    assert code == 2 and "--init 'magic'" in err
    code, _, err = _run(["track", str(s), "--hands", "forest"], capsys)
    assert code == 2 and "--hands 'forest'" in err and "'shape' or 'scored'" in err
    code, _, err = _run(["evaluate", str(s)], capsys)
    assert code == 2 and "run `kinlab track" in err


def test_track_with_scored_hands(tmp_path, capsys):
    """--hands scored: the tracker takes the detector's scored hands (recorded in the metrics); the
    default is the shape hands."""
    s = sessions.make(tmp_path / "S1_M01_T1", T=4)
    docs = {}
    for hands in ("scored", None):
        out = _ok(
            ["track", str(s), "--particles", "40", "--json", "--no-video", "--force"]
            + (["--hands", hands] if hands else []),
            capsys,
        )
        docs[hands] = json.loads(out)
    assert docs["scored"]["hands"] == "scored" and docs[None]["hands"] == "shape"
    assert docs["scored"]["frames"] == docs[None]["frames"] == 4


def test_existing_tracking_needs_force(tracked, capsys):
    code, _, err = _run(["track", str(tracked)], capsys)
    assert code == 2 and "--force" in err


def _rechunked_gt(tracked: Path, tmp_path: Path) -> tuple[Path, bytes]:
    """A session folder beside ``tracked`` (capture, tracking linked) and its groundtruth.mcap's records
    rewritten in 512-byte chunks by the mcap library (so that damage hits one chunk of many)."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    s = tmp_path / "S1_M01_T1"
    s.mkdir()
    for n in ("capture.mcap", "tracking.mcap"):
        (s / n).symlink_to(tracked / n)
    small = tmp_path / "small.mcap"
    with open(tracked / "groundtruth.mcap", "rb") as fh, open(small, "wb") as out:
        r = make_reader(fh)
        summ = r.get_summary()
        w = Writer(out, chunk_size=512, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="test")
        sid = {i: w.register_schema(sc.name, sc.encoding, sc.data) for i, sc in summ.schemas.items()}
        cid = {
            i: w.register_channel(c.topic, c.message_encoding, sid.get(c.schema_id, 0), dict(c.metadata))
            for i, c in summ.channels.items()
        }
        for m in r.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        for _sc, ch, m in r.iter_messages(log_time_order=False):
            w.add_message(cid[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    return s, small.read_bytes()


def test_evaluate_warns_on_a_cut_groundtruth(tracked, tmp_path, capsys):
    """A groundtruth.mcap cut short (its end lost: no summary) scores fewer samples: `kinlab evaluate` says so
    loudly, naming the file, and records it (was a silent lower n_scored, found by bench/fuzz.py)."""
    s, data = _rechunked_gt(tracked, tmp_path)
    whole = json.loads(_ok(["evaluate", str(tracked), "--json"], capsys))["sessions"][0]
    (s / "groundtruth.mcap").write_bytes(data[: len(data) // 2])
    main(["evaluate", str(s), "--json"])
    out = capsys.readouterr()
    got = json.loads(out.out)["sessions"][0]
    assert got["n_scored"] < whole["n_scored"]  # the cut lost ground truth ...
    assert "kinlab: WARNING: evaluate uses an incomplete input" in out.err and str(s / "groundtruth.mcap") in out.err
    assert str(s / "groundtruth.mcap") in got["incomplete_inputs"]  # ... and says so


def test_evaluate_refuses_a_groundtruth_with_a_wiped_chunk(tracked, tmp_path, capsys):
    """A chunk the (intact) index lists but whose header is zeroed: the mcap library's indexed reader skips
    it without a word, so the scores silently lost its frames (bench/fuzz.py: 'zero 512 bytes'); the session
    reader counts what it read against the index's statistics: damaged, exit 2, `kinlab repair` named."""
    from mcap.reader import make_reader

    s, data = _rechunked_gt(tracked, tmp_path)
    gt = s / "groundtruth.mcap"
    gt.write_bytes(data)
    with open(gt, "rb") as fh:
        last = make_reader(fh).get_summary().chunk_indexes[-1]
    b = bytearray(data)
    b[last.chunk_start_offset : last.chunk_start_offset + 64] = bytes(64)
    gt.write_bytes(bytes(b))
    code, out, err = _run(["evaluate", str(s), "--json"], capsys)
    assert code == 2 and err.startswith("kinlab: error:") and "Traceback" not in err, err
    assert str(gt) in err and "damaged" in err and "kinlab repair" in err
    assert gt.read_bytes() == bytes(b)  # the input is never rewritten
