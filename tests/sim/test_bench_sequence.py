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
from sim.bench.report import against_oracle
from sim.bench.sequence import run_teacher, shared_runs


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
        assert set(r) == {"teacher", "N", "eps", "interactions", "capped", "base_seeds"}
        assert len(r["interactions"]) == len(r["capped"]) == 3
        assert r["base_seeds"] == [0, 0, 0]
        assert all(1 <= x <= 300 for x in r["interactions"])
    assert plot.stat().st_size > 10_000


def test_several_seed_sets_run_the_grid_once_on_each_and_say_each_ratio_to_the_oracle(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(["bench", "sequence", "--teachers", "adaptive,oracle", "--levels", "3", "--eps", "1,2",
               "--repeats", "2", "--base-seed", "0,100", "--out", str(out), "--quiet", "--workers", "1"])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["config"]["base_seeds"] == [0, 100]
    by_cell = {(r["teacher"], r["eps"]): r for r in doc["results"]}
    assert len(by_cell) == 4
    for base in (0, 100):  # each set's runs are that set's grid, run alone
        for c in run_teacher("adaptive", [3], [1, 2], 2, base_seed=base):
            cell = by_cell["adaptive", c.eps]
            runs = zip(cell["interactions"], cell["base_seeds"], strict=True)
            assert [x for x, b in runs if b == base] == c.interactions
    assert by_cell["adaptive", 1.0]["base_seeds"] == [0, 0, 100, 100]
    pooled = [np.mean(by_cell["adaptive", e]["interactions"]) / np.mean(by_cell["oracle", e]["interactions"])
              for e in (1.0, 2.0)]
    text = capsys.readouterr().out
    assert f"| adaptive | pooled (2 sets) | {np.exp(np.mean(np.log(pooled))):.3f} (2 cells) |" in text
    assert "| adaptive | 100 |" in text


def test_seed_sets_that_share_runs_are_refused(tmp_path, capsys):
    assert shared_runs([0, 100, 200], 10) is None
    assert shared_runs([7, 0, 100], 10) == (0, 7)
    out = tmp_path / "r.json"
    rc = main(["bench", "sequence", "--teachers", "adaptive", "--levels", "3", "--eps", "1", "--repeats", "10",
               "--base-seed", "0,3", "--out", str(out), "--quiet"])
    assert rc == 2
    assert "share runs" in capsys.readouterr().err
    assert not out.exists()


def test_the_ratio_to_the_oracle_is_a_geometric_mean_over_cells_with_the_worst_named():
    cell = {"N": 3, "capped": [False, False], "base_seeds": [0, 0]}
    results = [{**cell, "teacher": "t", "eps": 1.0, "interactions": [2, 4]},  # 3 over 2: 1.5
               {**cell, "teacher": "t", "eps": 2.0, "interactions": [2, 2]},  # 2 over 3
               {**cell, "teacher": "oracle", "eps": 1.0, "interactions": [2, 2]},
               {**cell, "teacher": "oracle", "eps": 2.0, "interactions": [3, 3]}]
    assert "| t | 0 | 1.000 (2 cells) | 1.50 (N = 3, ε = 1) |" in against_oracle(results)
    assert against_oracle([r for r in results if r["teacher"] == "t"]) == ""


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


def test_the_daemon_grid_refuses_other_seed_sets_before_it_calls_the_daemon(capsys):
    rc = main(["bench", "sequence", "--via-http", "http://127.0.0.1:9", "--teachers", "adaptive", "--levels", "3",
               "--eps", "1", "--repeats", "2", "--base-seed", "100", "--quiet"])
    assert rc == 2
    assert "--base-seed 0" in capsys.readouterr().err
