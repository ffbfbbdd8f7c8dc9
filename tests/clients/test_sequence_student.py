"""Must-show 2: the Figure 3.7 grid through the daemon gives the in-process benchmark's decisions exactly.

A subset of the grid (five teachers, two N, two eps, two repeats, a cap that
keeps it short) runs twice: in-process (``sim.bench.sequence.run_teacher``,
one batch per teacher) and through a real daemon (``teachd bench sequence
--via-http``: every run a student, PUT with ``seed = run_seed``, blocks of 3
trials POSTed concurrently); POMCP (200 simulations) and pomcp-robust (a small
belief) run the same way, one repeat. Identical means: the same interactions to
proficiency and capped flags per cell, and the same level at every
interaction of every run (the in-process levels are recorded by wrapping the
benchmark's students).
"""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

import sim.bench.sequence as bench
from clients.sequence_student.driver import cells, grid_runs, run_runs
from server.cli import main as teachd
from sim.sequence import SequenceStudents

testing = pytest.importorskip("clients.testing")

TEACHERS = ["incremental", "adaptive", "incremental-beta", "matiisen-online", "random"]
LEVELS, EPS, REPEATS, CAP = [3, 5], [-1.0, 1.0], 2, 60
POMCP = {"simulations": 200}
ROBUST = {"particles": 200, "lookahead_samples": 100}  # the recommended teacher: its per-level offsets too


def in_process(monkeypatch, teachers=TEACHERS, params=None, repeats=None
               ) -> tuple[list[dict], dict[tuple[str, int], list[int]]]:
    """run_teacher for each teacher, and the level every run was given at every interaction (by seed)."""
    levels: dict[tuple[str, int], list[int]] = {}
    current = {"teacher": None}

    class Recording(SequenceStudents):  # the real class, not an earlier call's recording one
        def train(self, at):
            for seed, level in zip(self.seeds.tolist(), np.asarray(at).tolist(), strict=True):
                levels.setdefault((current["teacher"], seed), []).append(int(level))
            return super().train(at)

    monkeypatch.setattr(bench, "SequenceStudents", Recording)
    out = []
    for name in teachers:
        current["teacher"] = name
        run_cells = bench.run_teacher(name, LEVELS, EPS, repeats or (1 if params else REPEATS), cap=CAP,
                                      teacher_params=params)
        out += [c.as_dict() for c in run_cells]
    return out, levels


@pytest.mark.timeout(300)
def test_via_http_equals_in_process(tmp_path, monkeypatch, capsys):
    expected_cells, expected_levels = in_process(monkeypatch)
    pomcp_cells, pomcp_levels = in_process(monkeypatch, ["pomcp"], POMCP)
    robust_cells, robust_levels = in_process(monkeypatch, ["pomcp-robust"], ROBUST)
    monkeypatch.undo()
    with testing.local_server() as (url, key):
        out = tmp_path / "http.json"
        assert teachd(["bench", "sequence", "--via-http", url, "--key", key, "--teachers", ",".join(TEACHERS),
                       "--levels", ",".join(map(str, LEVELS)), "--eps=" + ",".join(map(str, EPS)),
                       "--repeats", str(REPEATS), "--cap", str(CAP), "--quiet", "--out", str(out)]) == 0
        # POMCP too (not in Figure 3.7): its particle belief goes through the daemon's stored state each step.
        runs = grid_runs(["pomcp"], LEVELS, EPS, 1, cap=CAP, teacher_params=POMCP)
        pomcp = asyncio.run(run_runs(url, key, runs, concurrency=4)).results
        # pomcp-robust: each student alone in the daemon, its N = 3 runs padded to N = 5 in the batch in-process.
        runs = grid_runs(["pomcp-robust"], LEVELS, EPS, 1, cap=CAP, teacher_params=ROBUST)
        robust = asyncio.run(run_runs(url, key, runs, concurrency=4)).results
    assert [c.as_dict() for c in cells(pomcp)] == pomcp_cells
    assert all(r.levels == pomcp_levels[("pomcp", r.run.seed)] for r in pomcp)
    assert [c.as_dict() for c in cells(robust)] == robust_cells
    assert all(r.levels == robust_levels[("pomcp-robust", r.run.seed)] for r in robust)
    doc = json.loads(out.read_text())
    assert doc["results"] == expected_cells
    assert len(doc["trajectories"]) == len(TEACHERS) * len(LEVELS) * len(EPS) * REPEATS
    for student_id, levels in doc["trajectories"].items():
        _, name, n, ie, r = student_id.rsplit(".", 4)
        seed = bench.run_seed(int(n[1:]), int(ie[1:]), int(r[1:]))
        assert levels == expected_levels[(name, seed)], student_id
    assert doc["http"]["interactions"] > 100 and doc["http"]["interactions_per_s"] > 0
    assert "interactions/s" in capsys.readouterr().err
