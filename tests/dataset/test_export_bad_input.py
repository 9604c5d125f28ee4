"""``kinlab dataset export`` / ``verify`` on small real sessions (capture's SessionWriter): the planted-name
leak test over every metadata field, and each bad input of issue 14 through the CLI."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import yaml
from dataset_helpers import calibration_yaml, run_cli, tiny_session
from export_helpers import PLANTED, PLANTED_HOST, framed_session, release_strings, report

from dataset import deident, faceblur
from dataset.keyfile import PseudonymKey

# every metadata record and field a kinlab session carries (capture's recorder: a virtual-lab trial's
# capture.mcap, read back), plus the free-text fields a lab may add
SESSION_FIELDS = {
    "session": [
        "motion",
        "trial",
        "operator",
        "device",
        "device_serial",
        "host",
        "software_version",
        "started_at",
        "clock",
        "board_id",
        "notes",
    ],
    "device": [
        "spec",
        "uri",
        "vendor",
        "name",
        "serial",
        "width",
        "height",
        "fps",
        "K",
        "D",
        "depth_registration",
        "frame_sync",
        "virtual_lab",
    ],
    "mocap": ["spec", "link", "mocap_rate_hz"],
    "recorder": ["buffer_mb", "policy", "compression", "chunk_size", "background_s", "seconds"],
    "recording": [
        "stop_reason",
        "stop_text",
        "ended_at",
        "duration_s",
        "sync_events",
        "pairing",
        "peak_buffer_mb",
        "color.first_index",
        "depth.delivered",
    ],
    "lab_notes": ["comment", "room"],
}


def _key(path: Path, subjects: dict, names=()) -> Path:
    path.write_text(yaml.safe_dump({"subjects": subjects, "names": list(names)}))
    return path


def test_key_and_change_records_round_trip() -> None:
    k = PseudonymKey("k.yaml", (("S1", "P031"), ("S2", "P418")), ("Jane Doe",))
    assert PseudonymKey.from_dict(json.loads(json.dumps(k.to_dict())), "k.yaml") == k
    c = deident.Change("P031_M2_T1/capture.mcap", "metadata session", "operator", "removed", "operator name")
    assert deident.Change.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    b = faceblur.Box(16, 32, 64, 96)
    assert faceblur.Box.from_list(json.loads(json.dumps(b.to_list()))) == b


def test_pixelate_is_what_is_blurred_checks() -> None:
    rng = np.random.default_rng(3)
    img = rng.integers(0, 255, (480, 640, 3)).astype(np.uint8)
    box = faceblur.Box(304, 96, 400, 208)
    assert not faceblur.is_blurred(img, box)
    faceblur.pixelate(img, box)
    assert faceblur.is_blurred(img, box)
    assert not faceblur.is_blurred(img, faceblur.Box(288, 96, 400, 208))  # one grid column more: noise
    m = faceblur.blurred_mask(img)
    assert m[96:208, 304:400].all() and m.sum() == 96 * 112


def _planted_dataset(tmp: Path) -> tuple[Path, Path]:
    """A dataset whose session has the planted name in every metadata field (the subject id is the
    planted name too, known to the key), in event / sync texts, and an attachment."""
    meta: dict[str, dict] = {}
    for rec, keys in SESSION_FIELDS.items():
        meta[rec] = {k: f"{PLANTED} {PLANTED_HOST} /home/{PLANTED_HOST}/x" for k in keys}
    meta["session"].update(subject=PLANTED, motion="M2", trial=1)
    root = tmp / "ds"
    framed_session(root / "A_trial", PLANTED, meta=meta)
    calibration_yaml(root / "calibration" / "calibration.yaml")
    (root / "overrides.yaml").write_text("calibration:\n  A_trial: calibration/calibration.yaml\n")
    key = _key(tmp / "key.yaml", {PLANTED: "P001"}, names=[PLANTED_HOST])
    return root, key


def test_planted_name_leaks_nowhere(tmp_path: Path) -> None:
    root, key = _planted_dataset(tmp_path)
    out = tmp_path / "rel"
    code, so, err = run_cli(["dataset", "export", str(root), str(out), "--key", str(key), "--select", "all"])
    assert code == 0, err[-3000:]
    strings = release_strings(out)
    assert len(strings) > 20
    for where, s in strings:
        for bad in (PLANTED, PLANTED.split()[0], PLANTED_HOST, "/home/"):
            assert bad.lower() not in s.lower(), f"{bad!r} leaked in {where}: {s[:200]!r}"
    rep = report(out)
    ch = {(c["where"], c["field"]): c for t in rep["per_trial"] for c in t["changes"]}
    for rec, keys in SESSION_FIELDS.items():
        for k in keys:
            if (rec, k) in (("session", "motion"), ("session", "trial")):
                continue  # kept valid: the catalog needs them
            assert (f"metadata {rec}", k) in ch, f"{rec}.{k} not listed in the export report"
    assert ch[("metadata session", "subject")]["action"] == "rewritten"
    assert ch[("metadata session", "operator")]["reason"] == "operator name"
    assert ch[("metadata session", "host")]["reason"] == "host name"
    assert ch[("metadata device", "serial")]["reason"] == "device serial"
    assert ch[("metadata session", "notes")]["reason"] == "free-text notes"
    assert any(c["where"] == "attachment" for c in ch.values())
    assert any("/kinlab/events" in c["where"] and c["field"] == "text" for c in ch.values())
    assert any("/mocap/sync" in c["where"] and c["field"] == "text" for c in ch.values())
    # the release still says who (by pseudonym) and what
    from capture.sessionreader import SessionReader

    with SessionReader(out / "P001_M2_T1") as r:
        assert r.metadata["session"]["subject"] == "P001" and r.metadata["session"]["motion"] == "M2"
        assert [e.code for e in r.events()] == ["trial_start"] and r.drops()[0].reason == "late"
    code, so, err = run_cli(["dataset", "verify", str(out), "--key", str(key)])
    assert code == 0, so + err
    # a calibration, but no head position: every colour frame is dropped, listed
    t = rep["per_trial"][0]
    assert t["colour"]["published"] == 0 and sum(t["colour"]["dropped"].values()) == 4
    assert "the trial has neither groundtruth.mcap nor tracking.mcap" in json.dumps(t["dropped_colour_frames"])


def test_verify_finds_a_planted_name_and_a_deny_listed_field(tmp_path: Path) -> None:
    """Fault injection: a release edited after the export (a name and an operator field added)."""
    from capture.sessionreader import SessionReader
    from capture.sessionwriter import SessionWriter
    from dataset.export import _write_sums

    root, key = _planted_dataset(tmp_path)
    out = tmp_path / "rel"
    assert run_cli(["dataset", "export", str(root), str(out), "--key", str(key), "--select", "all"])[0] == 0
    cap = out / "P001_M2_T1" / "capture.mcap"
    bad = tmp_path / "bad.mcap"
    with SessionReader(cap) as r, SessionWriter(bad, fsync=False) as w:
        w.add_metadata("session", {**r.metadata["session"], "operator": "x", "comment": f"by {PLANTED}"})
        for m in r.iter_messages():
            w.write(m.topic, m.typename, m.msg, log_time_ns=m.log_time_ns, sequence=m.sequence)
    shutil.move(bad, cap)
    _write_sums(out)  # checksums re-made: only the content checks can see it
    code, so, _ = run_cli(["dataset", "verify", str(out), "--key", str(key)])
    assert code == 1
    assert "metadata session.operator is on the deny list" in so
    assert "a name from the key file" in so and "metadata session.comment" in so


def test_out_exists_force_only_into_an_empty_folder(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    framed_session(root / "S1_M02_T1", "S1")
    key = _key(tmp_path / "key.yaml", {"S1": "P031"})
    out = tmp_path / "rel"
    out.mkdir()
    (out / "old.txt").write_text("x")
    code, _, err = run_cli(["dataset", "export", str(root), str(out), "--key", str(key), "--select", "all"])
    assert code == 2 and f"{out} already exists" in err and "--force" in err and "Traceback" not in err
    code, _, err = run_cli(["dataset", "export", str(root), str(out), "--key", str(key), "--force", "--select", "all"])
    assert code == 2 and "only into an empty folder" in err and "old.txt" in err
    assert (out / "old.txt").read_text() == "x"  # untouched
    (out / "old.txt").unlink()
    code, so, err = run_cli(["dataset", "export", str(root), str(out), "--key", str(key), "--force", "--select", "all"])
    assert code == 0, err
    assert (out / "P031_M2_T1" / "capture.mcap").is_file() and (out / "SHA256SUMS").is_file()
    # no calibration in this dataset: the trial is listed, its colour dropped
    t = report(out)["per_trial"][0]
    assert t["calibration"] == "" and "no calibration" in t["calibration_note"]
    assert t["colour"]["dropped"] == {"no calibration: the head cannot be placed in the image": 4}
    assert "no calibration assigned" in so + err
    assert run_cli(["dataset", "verify", str(out), "--key", str(key)])[0] == 0


def test_key_file_missing_or_ambiguous(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    tiny_session(root / "S1_M02_T1", subject="S1")
    tiny_session(root / "S2_M02_T1", subject="S2")
    out = tmp_path / "rel"
    code, _, err = run_cli(
        ["dataset", "export", str(root), str(out), "--key", str(tmp_path / "nokey.yaml"), "--select", "all"]
    )
    assert code == 2 and "nokey.yaml not found" in err and "--add-to-key" in err and not out.exists()
    two = _key(tmp_path / "two.yaml", {"S1": "P1", "S2": "P1"})
    code, _, err = run_cli(["dataset", "export", str(root), str(out), "--key", str(two), "--select", "all"])
    assert code == 2 and "'S1' and 'S2' both map to pseudonym 'P1'" in err and not out.exists()
    part = _key(tmp_path / "part.yaml", {"S1": "P1"})
    code, _, err = run_cli(["dataset", "export", str(root), str(out), "--key", str(part), "--select", "all"])
    assert code == 2 and "subject 'S2' has no pseudonym" in err and not out.exists()
    self_ = _key(tmp_path / "self.yaml", {"S1": "S2", "S2": "P2"})
    code, _, err = run_cli(["dataset", "export", str(root), str(out), "--key", str(self_), "--select", "all"])
    assert code == 2 and "is also a subject id" in err
    # --add-to-key makes the key (stable: a second run keeps the pseudonyms)
    new = tmp_path / "new.yaml"
    code, _, err = run_cli(
        ["dataset", "export", str(root), str(out), "--key", str(new), "--add-to-key", "--select", "all"]
    )
    assert code == 0, err
    k1 = yaml.safe_load(new.read_text())["subjects"]
    assert set(k1) == {"S1", "S2"} and len(set(k1.values())) == 2
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(f"{k1[s]}_M2_T1" for s in ("S1", "S2"))
    code, _, err = run_cli(
        ["dataset", "export", str(root), str(tmp_path / "rel2"), "--key", str(new), "--add-to-key", "--select", "all"]
    )
    assert code == 0 and yaml.safe_load(new.read_text())["subjects"] == k1
    # the key never goes into the release
    code, _, err = run_cli(
        ["dataset", "export", str(root), str(tmp_path / "r3"), "--key", str(tmp_path / "r3" / "k.yaml")]
    )
    assert code == 2 and "must stay with the lab" in err


def test_bad_options_and_not_a_release(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    framed_session(root / "S1_M02_T1", "S1", frames=1)
    key = _key(tmp_path / "key.yaml", {"S1": "P031"})
    for args, msg in (
        (["--colour", "sepia"], "--colour 'sepia'"),
        (["--select", "worst"], "--select 'worst'"),
        (["--licence", str(tmp_path / "nolicence.txt")], "nolicence.txt: no such file"),
    ):
        code, _, err = run_cli(["dataset", "export", str(root), str(tmp_path / "rel"), "--key", str(key), *args])
        assert code == 2 and msg in err and "Traceback" not in err, err
    code, _, err = run_cli(["dataset", "export", str(root), str(root / "release"), "--key", str(key)])
    assert code == 2 and "lies inside the dataset root" in err and not (root / "release").exists()
    code, _, err = run_cli(["dataset", "verify", str(tmp_path / "nothing")])
    assert code == 2 and "no such folder" in err
    code, _, err = run_cli(["dataset", "verify", str(root)])
    assert code == 2 and "not a release made by `kinlab dataset export`" in err


def test_no_allowed_field_is_on_the_deny_list() -> None:
    """What the export keeps, verify must accept (the two lists are independent: checked here)."""
    for rec, keys in deident.ALLOW.items():
        for k in keys:
            assert not deident.DENY_KEYS.search(k), f"{rec}.{k}"
    for bad in ("operator", "host", "device_serial", "notes", "mocap_file", "subject_file", "uri", "board_file"):
        assert deident.DENY_KEYS.search(bad), bad
