"""The Figure 3.7 benchmark: its output format and the thesis's findings on fixed seeds.

The findings are deterministic given the seeds (run_seed); the statistical
tolerance is in the claims themselves: "trains every cell" means no run of 10
capped, "fails" means all 10 capped, "trails" compares means of 10 runs.
"""

import json

import numpy as np
import pytest

from server.cli import main
from sim.bench.reference import compare
from sim.bench.sequence import run_teacher


def test_cli_writes_the_documented_json(tmp_path):
    out = tmp_path / "r.json"
    plot = tmp_path / "r.png"
    rc = main(["bench", "sequence", "--teachers", "adaptive,final", "--levels", "3", "--eps", "0,1",
               "--repeats", "3", "--out", str(out), "--plot", str(plot), "--quiet", "--workers", "1"])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert isinstance(doc["wall_s"], float)
    assert len(doc["results"]) == 4
    for r in doc["results"]:
        assert set(r) == {"teacher", "N", "eps", "interactions", "capped"}
        assert len(r["interactions"]) == len(r["capped"]) == 3
        assert all(1 <= x <= 300 for x in r["interactions"])
    assert plot.stat().st_size > 10_000


def _means(name, levels, eps):
    cells = run_teacher(name, levels, eps, 10)
    return {(c.N, c.eps): (np.mean(c.interactions), sum(c.capped)) for c in cells}


def test_adaptive_trains_every_cell_and_incremental_fails_at_low_eps():
    adaptive = _means("adaptive", [3, 5, 10], [-2, -1, 0, 1, 2])
    assert all(capped == 0 for _, capped in adaptive.values())
    incremental = _means("incremental", [10], [-2])
    assert incremental[(10, -2.0)][1] == 10


@pytest.mark.parametrize("name",
                         ["matiisen-online", "matiisen-naive", "matiisen-window", "matiisen-sampling"])
def test_every_matiisen_teacher_trails_adaptive_at_low_eps(name):
    adaptive = _means("adaptive", [3, 5, 10], [-2, -1])
    other = _means(name, [3, 5, 10], [-2, -1])
    for cell, (m, _) in adaptive.items():
        assert other[cell][0] > m, (cell, other[cell][0], m)


def test_agreement_with_the_reference_rerun():
    results = [c.as_dict() for name in ["adaptive", "incremental", "incremental-beta", "random", "final"]
               for c in run_teacher(name, [3, 5, 10], [-2, -1, 0, 1, 2], 10)]
    text, ok = compare(results)
    assert ok, text


def test_continuous_adaptive_trains_every_cell_and_agrees_with_the_reference():
    """Figure 5.3 (spec 7.3 continuous table), 10 repeats on the fixed seeds."""
    results = [c.as_dict() for name in ["adaptive-cont", "incremental-cont"]
               for c in run_teacher(name, [3, 5, 10], [-2, -1, 0, 1, 2], 10)]
    assert not any(any(r["capped"]) for r in results if r["teacher"] == "adaptive-cont")
    text, ok = compare(results)
    assert ok, text
    assert text.count("| yes |") == 30
