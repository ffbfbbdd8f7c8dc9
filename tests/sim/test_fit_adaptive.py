"""teachd fit-adaptive on a tiny family: it runs, never gets worse, and writes params the teachers accept."""

import json

from server.cli import main
from server.teaching.teachers import make_teacher
from sim.fit_adaptive import CONTINUOUS_ACTIONS, DISCRETE_ACTIONS, Family, fit, initial_params


def test_fit_never_returns_a_worse_tree_and_its_params_are_valid():
    family = Family(levels=[3], eps=[-1.0], repeats=3, cap=100)
    doc = fit(family, rounds=1, de_maxiter=2, de_popsize=3, workers=1)
    assert doc["objective"] <= doc["start"]["objective"]
    assert doc["teacher"]["name"] == "adaptive"
    make_teacher("adaptive", doc["teacher"]["params"])  # the daemon accepts exactly this
    assert [h["step"] for h in doc["history"]][:3] == ["start", "round 1: splits", "round 1: leaves"]


def test_search_spaces():
    assert len(DISCRETE_ACTIONS) == 3 and len(CONTINUOUS_ACTIONS) == 9
    make_teacher("adaptive-cont", initial_params("adaptive-cont"))
    make_teacher("adaptive-cont", {**initial_params("adaptive-cont"), "leaves": [CONTINUOUS_ACTIONS[8]] * 4})


def test_cli_writes_the_result(tmp_path):
    out = tmp_path / "tree.json"
    assert main(["fit-adaptive", "--levels", "3", "--eps", "0", "--repeats", "2", "--cap", "60",
                 "--rounds", "1", "--de-maxiter", "1", "--de-popsize", "2", "--workers", "1",
                 "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) >= {"teacher", "objective", "start", "held_out", "history", "wall_s"}


def test_fit_runs_on_a_ray_cluster_and_agrees_with_the_local_pool():
    """The same search distributed by Ray (a local single-node cluster) gives the same tree."""
    import pytest

    pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'teachd[ray]')")
    family = Family(levels=[3], eps=[-1.0], repeats=2, cap=60)
    local = fit(family, rounds=1, de_maxiter=1, de_popsize=2, workers=1)
    on_ray = fit(family, rounds=1, de_maxiter=1, de_popsize=2, ray_address="local")
    assert on_ray["teacher"] == local["teacher"]
    assert on_ray["objective"] == local["objective"]
