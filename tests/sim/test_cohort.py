"""Cohorts and learned priors (issue 16): the population, the cohort loop, replay of a student with a prior.

Small and fast: a tiny search budget (the numbers are not the benchmark's,
docs/benchmarks.md has those). Statistical checks on the population fix its
seed; a share over n = 400 draws has sd <= 0.025, the tolerances are 4 of it.
"""

import json
import math

import numpy as np
import pytest

from server.cli import main
from sim.cohort import Cohort, Job, run_cohort, teach_in_process, teacher_params
from sim.zoo.population import LINE_A, PARAMS, POPULATIONS, population
from sim.zoo.run import engine_for, teach

TINY = {"simulations": 50, "particles": 64}


def test_a_population_draws_each_student_as_a_pure_function_of_its_index():
    line = POPULATIONS["line"]
    draws = [line.draw(i)[1] for i in range(400)]
    assert line.draw(17) == line.draw(17) and line.student_seed(17) == line.student_seed(17)
    assert len({line.student_seed(i) for i in range(400)}) == 400
    eps = np.array([d["eps"] for d in draws])
    log_lr = np.log([d["lr"] for d in draws])
    assert eps.mean() == pytest.approx(-1.5, abs=0.08) and eps.std() == pytest.approx(0.4, abs=0.06)
    assert np.exp(np.median(log_lr)) == pytest.approx(0.08, rel=0.08)
    assert np.mean([d["lapse"] for d in draws]) == pytest.approx(0.05, abs=0.01)
    student = line.student(17, 5)
    assert (student.lapse_rate, student.seed) == (line.draw(17)[1]["lapse"], line.student_seed(17))
    two = POPULATIONS["two-lines"]
    assert np.mean([two.draw(i)[0] for i in range(400)]) == pytest.approx(0.5, abs=0.1)


@pytest.mark.parametrize("direction", ["slow", "fast"])
def test_an_outlier_is_three_sds_out_of_the_first_line(direction):
    p, _ = POPULATIONS["line"].outlier(0, 5, direction)
    z = []
    for name in PARAMS:
        mean, sd = getattr(LINE_A, name)
        x = p[name] if name == "eps" else math.log(p[name] / (1 - p[name]))
        z.append((x - mean) / sd)
    assert math.sqrt(sum(v * v for v in z)) == pytest.approx(3.0)
    assert (z[0] < 0) == (direction == "slow")
    with pytest.raises(ValueError, match="slow, fast"):
        POPULATIONS["line"].outlier(0, 5, "sideways")
    with pytest.raises(ValueError, match="known: line"):
        population("no-such")


def test_a_cohort_of_a_teacher_without_a_belief_is_refused_before_any_work():
    with pytest.raises(ValueError, match="use pomcp-robust or pomcp"):
        run_cohort(Cohort(teacher="adaptive", students=2), workers=1)
    with pytest.raises(ValueError, match="lapse_zero"):  # a flat prior the fit cannot divide out
        run_cohort(Cohort(students=2, teacher_params={"lapse_zero": 0.5}), workers=1)


@pytest.fixture(scope="module")
def cohort_run():
    cohort = Cohort(students=4, refit_every=2, teacher_params=TINY, outliers=1, levels=3, cap=600)
    return cohort, run_cohort(cohort, workers=1, keep=[2, 3])


def test_a_cohort_refits_as_students_finish_and_starts_each_from_the_newest_prior(cohort_run):
    cohort, doc = cohort_run
    rows = doc["students"]
    assert [r["prior"]["fit"] for r in rows] == [None, None, 0, 0]
    # before the first refit the prior arm is the flat arm: the same runs
    assert [r["prior"]["trials"] for r in rows[:2]] == [r["flat"]["trials"] for r in rows[:2]]
    assert len(doc["priors"]) == 2  # after student 2, and the last after student 4 (the outliers')
    assert [(o["direction"], o["repeat"]) for o in doc["outliers"]] == [("slow", 0), ("fast", 0)]
    (c,) = doc["priors"][0]["components"]
    assert doc["priors"][0]["params"] == ["eps", "lr", "lapse"] and min(c["sd"]) >= cohort.fit.min_sd - 1e-12
    json.dumps({k: v for k, v in doc.items() if k != "kept"})  # the document is JSON


def test_a_student_with_a_prior_replays_to_its_decisions_and_snapshot_after_a_later_refit(cohort_run):
    cohort, doc = cohort_run
    taught, fit = doc["kept"][2]
    assert fit == 0 and len(doc["priors"]) > fit + 1  # a later refit happened after it was taught
    prior = doc["priors"][fit]
    student, seed = Job(cohort, prior, index=2).student()
    engine = engine_for(cohort.teacher, cohort.levels, student, seed, teacher_params(cohort, prior))
    assert engine.config.teacher.params["prior"] == prior  # the prior is the student's config, fixed
    decisions, _, state = engine.replay(taught.observations)
    assert decisions == taught.decisions and len(decisions) > 3
    assert json.dumps(state, sort_keys=True) == json.dumps(taught.state, sort_keys=True)
    # the same transcript under the flat prior is another student's teaching
    flat = engine_for(cohort.teacher, cohort.levels, student, seed, teacher_params(cohort, None))
    assert flat.replay(taught.observations)[2]["teacher"] != taught.state["teacher"]


def test_teaching_in_process_is_deterministic(cohort_run):
    cohort, doc = cohort_run
    again = teach_in_process(Job(cohort, doc["priors"][0], index=2))
    assert (again.trials, again.decisions) == (doc["kept"][2][0].trials, doc["kept"][2][0].decisions)


def test_teachd_bench_cohort_prints_the_measures_and_writes_json(tmp_path, capsys):
    out = tmp_path / "cohort.json"
    rc = main(["bench", "cohort", "--students", "3", "--refit-every", "2", "--outliers", "1", "--levels", "3",
               "--teacher-params", json.dumps(TINY), "--workers", "1", "--quiet", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "outlier slow: prior / flat" in text and "decisions equal, snapshot equal" in text
    doc = json.loads(out.read_text())
    assert len(doc["students"]) == 3 and all(r["same_decisions"] and r["same_snapshot"] for r in doc["replay"])
    assert doc["config"]["teacher"] == "pomcp-robust"
    more = tmp_path / "outliers.json"
    rc = main(["bench", "cohort", "--outliers-under", str(out), "--first-outlier", "1", "--outliers", "1",
               "--broad", "0.05", "--levels", "3", "--teacher-params", json.dumps(TINY), "--workers", "1",
               "--out", str(more)])
    assert rc == 0
    again = json.loads(more.read_text())
    assert again["config"]["prior"] == {**doc["priors"][-1], "broad": 0.05}  # the last prior, its share replaced
    assert [(o["direction"], o["repeat"]) for o in again["outliers"]] == [("slow", 1), ("fast", 1)]


def test_the_oracle_arm_teaches_the_same_students_reading_their_true_state():
    cohort = Cohort(students=3, refit_every=2, teacher_params=TINY, outliers=1, levels=3, cap=600)
    doc = run_cohort(cohort, workers=1, oracle=True)
    rows = doc["students"]
    assert all(set(r) >= {"flat", "prior", "oracle"} for r in rows)
    # the oracle's run is the engine's "oracle" teacher fed the student's true state, whatever `how` is
    student, seed = Job(cohort, None, index=1).student()
    direct = teach(engine_for("oracle", cohort.levels, student, seed, {}), student, cohort.cap, oracle=True)
    assert rows[1]["oracle"]["trials"] == direct.trials
    # without the true state the same teacher is another run: the oracle arm did read it
    student, seed = Job(cohort, None, index=1).student()
    blind = teach(engine_for("oracle", cohort.levels, student, seed, {}), student, cohort.cap)
    assert blind.decisions != direct.decisions
    assert "oracle" not in run_cohort(Cohort(students=1, teacher_params=TINY, outliers=0, levels=3, cap=600),
                                      workers=1)["students"][0]


def test_the_steady_line_is_the_line_without_its_lapses():
    line, steady = POPULATIONS["line"], POPULATIONS["line-steady"]
    for i in (0, 7, 33):
        (_, a), (_, b) = line.draw(i), steady.draw(i)
        assert (a["eps"], a["lr"]) == (b["eps"], b["lr"]) and a["lapse"] > 0.01 and b["lapse"] < 1e-8
        assert line.student_seed(i) == steady.student_seed(i)
