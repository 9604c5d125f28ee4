"""The dataset catalog: one SQLite file (``ROOT/kinlab.sqlite``, stdlib sqlite3) indexing every session.

It is an index, never the only copy: every fact in it comes from the session folders (capture
metadata, MOCAP files, calibration files, each stage's provenance record ``SESSION/.kinlab/*.json``,
``overrides.yaml``), so deleting it loses nothing and ``kinlab dataset scan`` rebuilds it. Scans are
incremental: a file whose size and mtime are unchanged is not read or hashed again.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from capture.sessionfiles import CAPTURE
from dataset.errors import CatalogError
from dataset.fileinfo import FileSig, signature
from dataset.layout import CATALOG_FILE

SCHEMA = 1  #: catalog schema this kinlab writes and reads

_TABLES = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS files (path TEXT PRIMARY KEY, size INTEGER, mtime_ns INTEGER, sha256 TEXT);
CREATE TABLE IF NOT EXISTS sessions (
  path TEXT PRIMARY KEY, kind TEXT, subject TEXT, motion TEXT, trial INTEGER, started_at TEXT,
  virtual_clock INTEGER, duration_s REAL, depth_frames INTEGER, drops INTEGER, capture_sha256 TEXT,
  calibration TEXT, calibration_reason TEXT, problem TEXT, mocap_file TEXT, mocap_quality REAL,
  percent_measured REAL, percent_filled REAL, oae REAL, facts TEXT, scanned_at REAL);
CREATE TABLE IF NOT EXISTS stages (
  session TEXT, stage TEXT, state TEXT, reason TEXT, version TEXT, finished REAL, frames INTEGER,
  stage_s REAL, summary TEXT, PRIMARY KEY (session, stage));
CREATE TABLE IF NOT EXISTS calibrations (path TEXT PRIMARY KEY, info TEXT);
CREATE TABLE IF NOT EXISTS skipped (path TEXT PRIMARY KEY, reason TEXT);
CREATE TABLE IF NOT EXISTS selection (
  subject TEXT, motion TEXT, session TEXT, score REAL, runner_up TEXT, runner_score REAL, margin REAL,
  source TEXT, candidates TEXT, PRIMARY KEY (subject, motion));
"""


def open_catalog(root: Path) -> sqlite3.Connection:
    """Open (or create) ``root/kinlab.sqlite``; refuses a catalog of a newer schema or a foreign file."""
    from dataset.stages import version

    root = Path(root)
    if not root.is_dir():
        from dataset.errors import DatasetError

        raise DatasetError(f"{root}: not a folder; give the dataset's root folder (the one holding the sessions)")
    p = root / CATALOG_FILE
    try:
        con = sqlite3.connect(p, timeout=30.0)
        con.row_factory = sqlite3.Row
        have = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" in have:
            row = con.execute("SELECT value FROM meta WHERE key='schema'").fetchone()
            sv = int(row[0]) if row else 0
            if sv > SCHEMA:
                w = con.execute("SELECT value FROM meta WHERE key='written_by'").fetchone()
                con.close()
                raise CatalogError(
                    f"{p} was written by kinlab {w[0] if w else '?'} (catalog schema {sv}); this "
                    f"kinlab ({version()}) reads schema {SCHEMA}: upgrade kinlab, or delete {p.name} "
                    "(it is only an index: `kinlab dataset scan` rebuilds it)"
                )
        elif have:
            con.close()
            raise CatalogError(
                f"{p} is an SQLite file but not a kinlab catalog; move it away (kinlab keeps its "
                f"catalog in {CATALOG_FILE})"
            )
        con.executescript(_TABLES)
        con.execute("INSERT OR REPLACE INTO meta VALUES ('schema', ?)", (str(SCHEMA),))
        con.execute("INSERT OR REPLACE INTO meta VALUES ('written_by', ?)", (version(),))
        con.commit()
    except sqlite3.DatabaseError as exc:
        raise CatalogError(
            f"{p}: not a usable catalog ({exc}); delete it — it is only an index, `kinlab dataset scan` rebuilds it"
        ) from None
    return con


@dataclass
class ScanResult:
    """What a scan found (plain dicts, as the catalog rows). sessions: path → row dict with 'stages':
    stage → {state, reason, inputs}; skipped: path → reason; calibrations: path → CalibInfo dict;
    problems: messages (duplicates, calibration assignment errors)."""

    sessions: dict[str, dict] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    calibrations: dict[str, dict] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    hashed_bytes: int = 0
    seconds: float = 0.0

    def todo(self, stages: tuple[str, ...]) -> list[tuple[str, str]]:
        return [
            (s, st)
            for s, row in sorted(self.sessions.items())
            for st in stages
            if row["stages"].get(st, {}).get("state") == "todo"
        ]


class _Cache:
    """The catalog's file signatures (relative path → FileSig), counting bytes hashed anew."""

    def __init__(self, con: sqlite3.Connection, root: Path) -> None:
        self.root = str(root)
        self.sigs = {
            r["path"]: FileSig(r["size"], r["mtime_ns"], r["sha256"]) for r in con.execute("SELECT * FROM files")
        }
        self.seen: dict[str, FileSig] = {}
        self.hashed = 0

    def rel(self, p: str) -> str:
        p = str(p)
        if p.startswith(self.root + "/"):
            return p[len(self.root) + 1 :]
        return os.path.relpath(p, self.root)

    def get(self, p: str) -> FileSig | None:
        return self.sigs.get(self.rel(p))

    def sig(self, p: Path) -> FileSig | None:
        k = self.get(str(p))
        s = signature(p, known=k)
        if s is not None:
            if s is not k:
                self.hashed += s.size
            self.seen[self.rel(str(p))] = s
        return s

    def lookup(self, p: str) -> FileSig | None:
        """For :func:`dataset.stages.evaluate`: a known signature; the result it computes is noted."""
        return self.get(p)


def scan(
    root: Path, con: sqlite3.Connection | None = None, progress: bool = True, say: Callable[[str], None] | None = None
) -> ScanResult:
    """Index ``root`` into its catalog (incremental) and return what was found."""
    from dataset import calibs as cb
    from dataset import stages as stg
    from dataset.errors import DatasetError
    from dataset.facts import SessionFacts, read_facts
    from dataset.layout import discover

    t0 = time.perf_counter()
    root = Path(root).resolve()
    own = con is None
    con = con or open_catalog(root)
    res = ScanResult()
    lay = discover(root)
    cache = _Cache(con, root)
    old = {r["path"]: r for r in con.execute("SELECT path, capture_sha256, facts FROM sessions")}
    facts: dict[str, SessionFacts] = {}
    ver = stg.version()
    for rel, why in lay.skipped:
        res.skipped[rel] = why
    with _progress(progress, len(lay.sessions), "scanning sessions") as tick:
        for rel in lay.sessions:
            sdir = root / rel
            s = cache.sig(sdir / stg.sf.CAPTURE)
            o = old.get(rel)
            f = None
            if s is not None and o is not None and o["capture_sha256"] == s.sha256 and o["facts"]:
                try:
                    f = SessionFacts.from_dict(json.loads(o["facts"]))
                except (ValueError, TypeError):
                    f = None
            if f is None:
                try:
                    f = read_facts(sdir)
                except DatasetError as exc:
                    res.skipped[rel] = str(exc)
                    tick()
                    continue
            facts[rel] = f
            tick()
    for rel in lay.calibrations:
        ci = cb.read_calibration(root, rel)
        res.calibrations[rel] = ci.to_dict()
        if ci.error:
            res.problems.append(ci.error)
    overrides = cb.load_overrides(root)
    trials = {r: f for r, f in facts.items() if f.kind == "trial"}
    assigned = cb.assign(
        {r: (f.started_at, f.virtual_clock) for r, f in trials.items()},
        [cb.CalibInfo.from_dict(d) for d in res.calibrations.values()],
        overrides["calibration"],
        root,
    )
    claims: dict[tuple[str, str, int], list[str]] = {}
    for r, f in trials.items():
        claims.setdefault((f.subject, f.motion, f.trial), []).append(r)
    dup = {}
    for (su, mo, tr), rs in claims.items():
        if len(rs) > 1:
            msg = (
                f"{su} {mo} trial {tr} is claimed by {len(rs)} sessions ({', '.join(rs)}): correct the "
                "subject/motion/trial of all but one (their capture.mcap metadata), or move one out of the dataset"
            )
            res.problems.append(msg)
            for r in rs:
                dup[r] = msg
    with _progress(progress, len(facts), "checking stages") as tick:
        for rel, f in sorted(facts.items()):
            row = {
                "path": rel,
                **f.to_dict(),
                "calibration": "",
                "calibration_reason": "",
                "problem": "",
                "mocap_file": "",
                "mocap_quality": None,
                "percent_measured": None,
                "percent_filled": None,
                "oae": None,
                "stages": {},
            }
            if f.kind == "trial":
                a = assigned[rel]
                row.update(calibration=a.calibration, calibration_reason=a.reason)
                problem = dup.get(rel) or a.error
                if a.error:
                    res.problems.append(a.error)
                row["problem"] = problem
                try:
                    from capture.mocapfile.lookup import find_session_mocap

                    m = find_session_mocap(root / rel)
                    row["mocap_file"] = m.name
                except Exception:  # noqa: BLE001 - reported through the postproc stage's state
                    pass
                up = None
                for st in stg.STAGES:
                    if problem:
                        state = stg.StageState("blocked", problem)
                    else:
                        state = stg.evaluate(root, rel, st, a.calibration, up, cache=cache.lookup, ver=ver)
                        for name, d in state.inputs.items():
                            p = (root / a.calibration) if name == "calibration" else (root / rel / name)
                            cache.seen[cache.rel(str(p))] = FileSig.from_dict(d)
                    row["stages"][st] = {"state": state.state, "reason": state.reason, "inputs": state.inputs}
                    up = state
                _summaries(root / rel, row)
            res.sessions[rel] = row
            tick()
    res.hashed_bytes = cache.hashed
    _store(con, res, cache)
    res.seconds = time.perf_counter() - t0
    if own:
        con.close()
    return res


def _summaries(sdir: Path, row: dict) -> None:
    """MOCAP quality and OAE from the stages' records (only where the stage is done)."""
    from dataset import stages as stg

    for st in stg.STAGES:
        rec = stg.read_record(sdir, st) if row["stages"][st]["state"] == "done" else None
        summ = (rec or {}).get("summary") or {}
        row["stages"][st].update(
            version=(rec or {}).get("version"),
            finished=(rec or {}).get("finished"),
            frames=(rec or {}).get("frames"),
            stage_s=(rec or {}).get("stage_s"),
            summary=summ,
        )
        if st == "postproc":
            row["mocap_quality"] = summ.get("quality_score")
            row["percent_measured"] = summ.get("percent_measured")
            row["percent_filled"] = summ.get("percent_filled")
        elif st == "track":
            row["oae"] = summ.get("oae")


def _store(con: sqlite3.Connection, res: ScanResult, cache: _Cache) -> None:
    now = time.time()
    with con:
        con.execute("DELETE FROM files")
        con.executemany(
            "INSERT INTO files VALUES (?,?,?,?)", [(k, s.size, s.mtime_ns, s.sha256) for k, s in cache.seen.items()]
        )
        con.execute("DELETE FROM sessions")
        con.execute("DELETE FROM stages")
        cols = (
            "path",
            "kind",
            "subject",
            "motion",
            "trial",
            "started_at",
            "virtual_clock",
            "duration_s",
            "depth_frames",
            "drops",
            "capture_sha256",
            "calibration",
            "calibration_reason",
            "problem",
            "mocap_file",
            "mocap_quality",
            "percent_measured",
            "percent_filled",
            "oae",
            "facts",
            "scanned_at",
        )
        rows, srows = [], []
        for rel, r in res.sessions.items():
            cap = cache.seen.get(os.path.join(rel, CAPTURE))
            facts = {
                k: r[k]
                for k in (
                    "kind",
                    "subject",
                    "motion",
                    "trial",
                    "started_at",
                    "virtual_clock",
                    "duration_s",
                    "depth_frames",
                    "drops",
                    "device_serial",
                    "software_version",
                )
            }
            rows.append(
                (
                    rel,
                    r["kind"],
                    r["subject"],
                    r["motion"],
                    r["trial"],
                    r["started_at"],
                    int(r["virtual_clock"]),
                    r["duration_s"],
                    r["depth_frames"],
                    r["drops"],
                    cap.sha256 if cap else None,
                    r["calibration"],
                    r["calibration_reason"],
                    r["problem"],
                    r["mocap_file"],
                    r["mocap_quality"],
                    r["percent_measured"],
                    r["percent_filled"],
                    r["oae"],
                    json.dumps(facts),
                    now,
                )
            )
            for st, d in r["stages"].items():
                srows.append(
                    (
                        rel,
                        st,
                        d["state"],
                        d["reason"],
                        d.get("version"),
                        d.get("finished"),
                        d.get("frames"),
                        d.get("stage_s"),
                        json.dumps(d.get("summary") or {}),
                    )
                )
        con.executemany(f"INSERT INTO sessions ({','.join(cols)}) VALUES ({','.join('?' * len(cols))})", rows)
        con.executemany("INSERT INTO stages VALUES (?,?,?,?,?,?,?,?,?)", srows)
        con.execute("DELETE FROM calibrations")
        con.executemany(
            "INSERT INTO calibrations VALUES (?,?)", [(k, json.dumps(v)) for k, v in res.calibrations.items()]
        )
        con.execute("DELETE FROM skipped")
        con.executemany("INSERT INTO skipped VALUES (?,?)", list(res.skipped.items()))


class _progress:
    """Context manager yielding a tick() callable (rich progress on stderr, or nothing)."""

    def __init__(self, on: bool, total: int, what: str) -> None:
        self.on, self.total, self.what = on and total > 20, total, what
        self.p = None

    def __enter__(self):
        if not self.on:
            return lambda: None
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.p = Progress(
            TextColumn(self.what),
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=True,
        )
        self.p.__enter__()
        task = self.p.add_task(self.what, total=self.total)
        return lambda: self.p.advance(task)

    def __exit__(self, *exc) -> None:
        if self.p is not None:
            self.p.__exit__(*exc)
