"""`kinlab track --ik` / `--elbow`: the extensions are opt-in and reach the filter's configuration."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import sessions  # noqa: E402

from kinlab.__main__ import main  # noqa: E402


def test_elbow_flag_and_default(tmp_path, capsys):
    s = sessions.make(tmp_path / "S1_M07_T1", T=4)
    main(["track", str(s), "--particles", "60", "--no-video", "--json"])
    doc = json.loads((s / "report/metrics.json").read_text())
    # the default: the thesis configuration + re-initialisation
    assert doc["config"]["elbow_alt"] is False and doc["config"]["ik_share"] == 0 and doc["reach_gate"] is False
    assert doc["config"]["reinit_after"] == 5 and doc["config"]["velocity"] is False
    assert doc["out_of_view_frames"] == [] and doc["status_counts"]["partly out of view"] == 0
    main(["track", str(s), "--particles", "60", "--no-video", "--json", "--ik", "--elbow", "--force"])
    doc = json.loads((s / "report/metrics.json").read_text())
    assert doc["config"]["elbow_alt"] is True and doc["config"]["ik_share"] == 0.15 and doc["reach_gate"] is True
    main(["track", str(s), "--particles", "60", "--no-video", "--json", "--thesis", "--force"])
    doc = json.loads((s / "report/metrics.json").read_text())
    assert doc["config"]["reinit_after"] == 0 and doc["config"]["ik_share"] == 0 and doc["reach_gate"] is False
    capsys.readouterr()
