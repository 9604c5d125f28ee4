"""The architecture's import rule (shared/ARCHITECTURE.md): rooms import only to their left.

labsim → capture → calibration → postproc → tracker → station, dataset; the table of
ARCHITECTURE.md says exactly which room may import which. capture may import labsim only
in its simulation adapters (the modules that make the virtual Kinect and MOCAP look like
devices); the tracker never imports labsim; no room imports the ``kinlab`` dispatcher.
Every ``import``/``from … import`` of a module's syntax tree counts, also those inside
functions, and ``importlib.import_module("…")`` with a literal name.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROOMS = ("labsim", "capture", "calibration", "postproc", "tracker", "station", "dataset", "kinlab")
MAY_IMPORT = {
    "labsim": set(),
    "capture": {"labsim"},  # only in SIM_ADAPTERS
    "calibration": {"capture"},
    "postproc": {"capture", "calibration"},
    "tracker": {"capture", "calibration"},
    "station": {"capture", "calibration", "tracker"},
    "dataset": {"labsim", "capture", "calibration", "postproc", "tracker", "station"},
    "kinlab": {"labsim", "capture", "calibration", "postproc", "tracker", "station", "dataset"},
}
#: capture modules that adapt the virtual lab to capture's device / session interfaces
SIM_ADAPTERS = {"capture/simsession.py", "capture/devices/sim.py", "capture/cli_sim.py"}


def imported_rooms(source: str) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in ``source`` naming one of ROOMS."""
    out = []
    for node in ast.walk(ast.parse(source)):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and (
                (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                or (isinstance(node.func, ast.Name) and node.func.id in ("import_module", "__import__"))
            )
        ):
            names = [node.args[0].value]
        out += [(node.lineno, n.split(".")[0]) for n in names if n.split(".")[0] in ROOMS]
    return out


def violations(repo: Path) -> list[str]:
    bad = []
    for room in ROOMS:
        for p in sorted((repo / room).rglob("*.py")) if (repo / room).is_dir() else []:
            rel = p.relative_to(repo).as_posix()
            for line, other in imported_rooms(p.read_text(encoding="utf-8")):
                if other == room:
                    continue
                if other not in MAY_IMPORT[room]:
                    bad.append(f"{rel}:{line}: {room} imports {other} (a room to its right, or not in its row)")
                elif room == "capture" and other == "labsim" and rel not in SIM_ADAPTERS:
                    bad.append(f"{rel}:{line}: capture imports labsim outside its simulation adapters")
    return bad


def test_rooms_import_only_to_their_left():
    bad = violations(REPO)
    assert not bad, "import rule of shared/ARCHITECTURE.md broken:\n" + "\n".join(bad)


def test_sim_adapters_exist():
    # the allow-list names real files, so a renamed adapter does not leave a stale exemption
    assert all((REPO / p).is_file() for p in SIM_ADAPTERS)


def test_detector_catches_violations(tmp_path):
    files = {
        "labsim/a.py": "import numpy\nfrom capture import topics\n",  # labsim -> capture
        "capture/devices/sim.py": "from labsim.world import TrialWorld\n",  # adapter: fine
        "capture/recorder.py": "def f():\n    import labsim.kinect\n",  # lazy, not an adapter
        "calibration/b.py": "from . import errors\nfrom postproc.x import y\n",  # relative fine; postproc not
        "postproc/c.py": "import importlib\nm = importlib.import_module('tracker.pf')\n",
        "tracker/d.py": "import labsim\nfrom calibration.camera import project_points\n",
        "station/e.py": "from tracker import runner\nimport kinlab.app\n",
        "dataset/f.py": "from station import protocol\nfrom postproc import groundtruth\n",
    }
    for rel, src in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(src)
    found = [v.split(": ", 1)[0] for v in violations(tmp_path)]
    assert found == [
        "labsim/a.py:2",
        "capture/recorder.py:2",
        "calibration/b.py:2",
        "postproc/c.py:2",
        "tracker/d.py:1",
        "station/e.py:2",
    ]
