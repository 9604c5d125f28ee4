"""Gap-fill self-test: same gaps for every method, accepted counts, records, the CLI table, real data."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from postproc_helpers import run_cli
from test_gapfill import _hinge

from postproc.markers import MarkerData
from postproc.mocapfile import read_mocap
from postproc.selftest import METHODS, GapResult, SelftestRow, format_table, selftest_gaps, summarize

NAN = float("nan")


def test_records_round_trip() -> None:
    g = GapResult(0.2, 40, "K", 17, 3.0, 1.0, NAN, 1.0, "rigid3+", "rigid3+", 2.0)
    assert GapResult(**dataclasses.asdict(g)).__repr__() == g.__repr__()
    r = SelftestRow(0.2, 40, "rigid", 10, 8, 7, 1.5, 3.0, 50.0, 1.6, "rigid3+ 8")
    assert SelftestRow(**dataclasses.asdict(r)) == r and r.coverage == 0.8


def test_summarize_compares_on_the_common_gaps_and_counts_acceptance() -> None:
    gaps = [
        GapResult(0.5, 50, "A", 0, 4.0, 1.0, 2.0, 1.0, "rigid3+", "rigid3+", 3.0),
        GapResult(0.5, 50, "B", 0, 3.0, 2.0, 6.0, 2.0, "rigid2+1", "rigid2+1", 1.0),
        GapResult(0.5, 50, "C", 0, 5.0, NAN, 9.0, 5.0, "", "spline", 4.0),
    ]  # rigid declined: not in the common set
    rows = {r.method: r for r in summarize(gaps)}
    assert all(r.n_common == 2 and r.n_gaps == 3 for r in rows.values())
    assert rows["rigid"].n_accepted == 2 and rows["spline"].n_accepted == 3
    assert np.isclose(rows["spline"].rmse_mm, np.sqrt((16 + 9) / 2))
    assert np.isclose(rows["rigid"].rmse_mm, np.sqrt((1 + 4) / 2))
    assert np.isclose(rows["rigid"].gain_pct, 100 * (1 - np.sqrt(2.5) / np.sqrt(12.5)))
    assert np.isclose(rows["pattern"].rmse_own_mm, np.sqrt((4 + 36 + 81) / 3))
    assert np.isclose(rows["pca"].rmse_mm, np.sqrt((9 + 1) / 2)) and np.isclose(
        rows["pca"].rmse_own_mm, np.sqrt(26 / 3)
    )
    assert rows["rigid"].kinds == "rigid3+ 1 rigid2+1 1" or rows["rigid"].kinds == "rigid2+1 1 rigid3+ 1"
    assert "spline 1" in rows["auto"].kinds


def test_selftest_on_a_synthetic_hinge(rng: np.random.Generator) -> None:
    P, names = _hinge(500)
    d = MarkerData(P + rng.normal(0, 0.3, size=P.shape), tuple(names), 100.0, 1)
    gaps = selftest_gaps(d, rng, gaps_s=(0.1, 0.5), n_gaps=12)
    rows = summarize(gaps)
    for g in (0.1, 0.5):
        rs = {r.method: r for r in rows if r.gap_s == g}
        assert set(rs) == set(METHODS)
        assert len({r.n_common for r in rs.values()}) == 1  # one comparison set for all methods
        common = [x for x in gaps if x.gap_s == g and all(np.isfinite(x.rmse(m)) for m in METHODS)]
        for m in METHODS:
            assert np.isclose(rs[m].rmse_mm, np.sqrt(np.mean([x.rmse(m) ** 2 for x in common])))
    # 0.5 s gaps cut 12 at once into 8 markers: donors are often cut too (rigid declines), and a pair whose
    # second donor sits across the knee misses once (pooled RMSE is dominated by it); the policy avoids it
    r5 = {r.method: r for r in rows if r.gap_s == 0.5}
    g5 = [x for x in gaps if x.gap_s == 0.5 and np.isfinite(x.rmse_rigid)]
    assert r5["rigid"].coverage >= 2 / 3
    assert np.median([x.rmse_rigid for x in g5]) < 0.3 * np.median([x.rmse_spline for x in g5])
    assert r5["auto"].rmse_own_mm < 0.5 * r5["spline"].rmse_own_mm
    table = format_table(rows, "hinge")
    assert "hinge" in table and all(m in table for m in METHODS) and "accept" in table


def test_cli_selftest_table_and_json(test_data: Path) -> None:
    f = str(test_data / "trc/subject01_walk1.trc")
    code, out, err = run_cli(["mocap", "selftest", f, "--gaps", "4", "--seed", "3"])
    assert code == 0, err
    assert "RMSE" in out and "accept" in out and "gain% vs spline" in out and "0.50" in out
    code, out, err = run_cli(["mocap", "selftest", f, "--gaps", "4", "--seed", "3", "--json"])
    assert code == 0, err
    j = json.loads(out)
    assert {r["method"] for r in j["rows"]} == set(METHODS)
    assert all("n_accepted" in r and "accepted_share" in r for r in j["rows"])
    assert j["gaps"] and {"marker", "kind_rigid", "kind_auto", "rmse_rigid"} <= set(j["gaps"][0])


def test_cli_selftest_bad_input_names_the_parameter(test_data: Path, tmp_path: Path) -> None:
    f = str(test_data / "trc/subject01_walk1.trc")
    code, _, err = run_cli(["mocap", "selftest", f, "--gaps", "0"])
    assert code == 2 and "--gaps" in err and "subject01_walk1.trc" in err and "Traceback" not in err
    code, _, err = run_cli(["mocap", "selftest", str(tmp_path / "nope.c3d")])
    assert code == 2 and "nope.c3d" in err and "Traceback" not in err


def test_qualisys_knee_region_gaps_rigid_beats_spline(test_data: Path) -> None:
    """Real data (the case that fell short before): 0.2 s gaps in the knee/shank markers of the Qualisys
    trial (seed outside the benchmark's); the rigid fill accepts every gap and beats the spline."""
    d = read_mocap(test_data / "c3d/qualisys_200hz_fullbody.c3d")
    knee = [n for n in d.labels if n[2:] in ("FME", "FLE", "TTC", "FAX")]
    rows = {
        r.method: r
        for r in summarize(selftest_gaps(d, np.random.default_rng(7), gaps_s=(0.2,), n_gaps=12, markers=knee))
    }
    assert rows["rigid"].n_gaps >= 8 and rows["rigid"].coverage == 1.0
    assert rows["rigid"].rmse_mm < 0.7 * rows["spline"].rmse_mm
