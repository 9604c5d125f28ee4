"""No stage package may open the virtual lab's hidden truth (ARCHITECTURE: truth/ is read only by labsim, tests, bench).

The check scans the stage source trees (capture, calibration, postproc, tracker) for a
path use of ``truth``: ``dir / "truth"``, a string holding ``truth/…``, ``join``/``Path``/``open``
with a ``"truth"`` argument, or the truth file names labsim writes. Mentions in prose
(docstrings with ``truth/`` in backticks, "ground truth", ``groundtruth.mcap``) and the
word as a value (the tracker's ``--init truth`` = initialise from postproc's ground truth) are fine. The only stage code allowed to name the folder is the simulation adapter (a
module importing labsim) handing it to ``labsim``'s ``write_truth(…)``.
"""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
STAGES = ("capture", "calibration", "postproc", "tracker")
PATH_USE = re.compile(
    r"""/\s*["']truth["']"""  # session / "truth"
    r"""|(["'/\\])truth[/\\]"""  # "truth/…", ".../truth/…"
    r"""|(join|Path|open)\([^)]*["']truth["']"""  # os.path.join(d, "truth"), Path(d, "truth")
    r"""|truth\.json|mocap_truth\.npz|kinect_joints\.npz"""
)
SUFFIXES = (".py", ".yaml", ".yml", ".json", ".toml", ".msg", ".sh", ".cfg", ".txt")


def _offending(root: Path) -> list[str]:
    bad = []
    for p in sorted(root.rglob("*")):
        if not (p.is_file() and p.suffix in SUFFIXES):
            continue
        text = p.read_text(errors="replace")
        adapter = re.search(r"^\s*(from|import)\s+labsim", text, re.MULTILINE) is not None
        for i, line in enumerate(text.splitlines(), 1):
            code = line.split("#", 1)[0]
            if PATH_USE.search(code) and not (adapter and "write_truth(" in code):
                bad.append(f"{p.relative_to(root.parent)}:{i}: {line.strip()}")
    return bad


def test_no_stage_reads_truth():
    bad = []
    for s in STAGES:
        if (REPO / s).is_dir():
            bad += _offending(REPO / s)
    assert not bad, "stage code refers to the hidden truth/ folder:\n" + "\n".join(bad)


def test_detector_catches_violations(tmp_path):
    pkg = tmp_path / "stage"
    pkg.mkdir()
    (pkg / "x.py").write_text('data = open(session / "truth" / "poses.npz")\n')
    (pkg / "y.py").write_text('j = json.loads(Path(d, "truth.json").read_text())\n')
    (pkg / "ok.py").write_text(
        '"""Nothing here reads ``truth/``."""\ngt = "groundtruth.mcap"\nT = "/groundtruth/joints"\n'
        'init: str = "truth"\nif opts.init == "truth":\n    pass\n'
    )
    (pkg / "z.py").write_text('p = os.path.join(d, "truth")\nq = "sessions/S1/truth/kinect.npz"\n')
    (pkg / "adapter.py").write_text('from labsim.world import TrialWorld\nw.write_truth(out / "truth")\n')
    (pkg / "bad_adapter.py").write_text('import labsim\nx = np.load(out / "truth" / "a.npz")\n')
    found = _offending(pkg)
    assert [f.split(":")[0] for f in found] == [
        "stage/bad_adapter.py",
        "stage/x.py",
        "stage/y.py",
        "stage/z.py",
        "stage/z.py",
    ]
