"""The student zoo (issue 12 §1): each family behaves as named; the command and its JSON.

Statistical checks fix the seed and state their tolerance: a share p over n
trials has sd sqrt(p (1 - p) / n); the tolerances below are at least 3 sd.
"""

import json

import numpy as np
import pytest

from server.cli import main
from server.teaching import learner_model as lm
from server.teaching import state as state_codec
from server.teaching.config import MAX_DECIDE_EVERY
from server.teaching.records import TrialObservation
from sim.zoo.families import (
    FAMILIES,
    ForgettingStudent,
    HeterogeneousStudent,
    LapsingStudent,
    NonStationaryStudent,
    OmittingStudent,
    ScheduledStudent,
    ZooStudent,
)
from sim.zoo.run import Run, _observed, engine_for, plan, run_one

SURE = 40.0  # a bias so high that sigma(q + eps) is 1 to double precision: the student never fails by itself


def _outcomes(student, level, n):
    return [student.trial(level) for _ in range(n)]


def test_a_lapse_rate_of_0_2_fails_a_fifth_of_trials_at_full_knowledge_and_teaches_nothing():
    student = LapsingStudent(3, seed=7, lapse_rate=0.2, eps=SURE)
    n = 3000
    fails = _outcomes(student, 3, n).count("failure") / n
    assert fails == pytest.approx(0.2, abs=0.025)  # sd 0.0073
    # A lapse runs no episode: the learner trained exactly on the trials that did not lapse.
    assert student.learner.blocks[0] == n - round(fails * n)


def test_a_lapsing_student_is_judged_on_what_it_knows_not_on_its_success_rate():
    student = LapsingStudent(5, seed=1, lapse_rate=0.25)
    student.learner.q[:] = lm.REWARD  # learned to the end: sigma(10 - 1.5) ** 5 > exp(-0.05)
    rate = _outcomes(student, 5, 1000).count("success") / 1000
    assert rate < 0.8 < np.exp(lm.TRAINED_LOG_SUCCESS)
    assert student.knows(5)


def test_proficiency_is_the_first_trial_on_the_final_level_with_true_log_success_above_threshold():
    # Teacher "final" always assigns level N, so the run ends at the first trial after which the
    # student knows N, lapses or not; replaying the same student gives that trial.
    params = {"lapse_rate": 0.2}
    trials, capped = run_one(Run("final", "lapses", FAMILIES["lapses"].params(**params), 0, levels=2, cap=3000))
    twin = FAMILIES["lapses"].make(2, FAMILIES["lapses"].seed(0), params)
    t = 0
    while True:
        t += 1
        twin.trial(2)
        if twin.knows(2):
            break
    assert not capped and trials == t > 1


def test_forgetting_shrinks_what_was_learned_across_a_session_boundary_only():
    forgetful = ForgettingStudent(3, seed=4, eps=3.0, session_trials=10, forgetting=0.4)
    twin = ZooStudent(3, seed=4, eps=3.0)  # same learner, same draws, no forgetting
    for _ in range(9):
        forgetful.trial(3)
        twin.trial(3)
    np.testing.assert_array_equal(forgetful.learner.q, twin.learner.q)
    assert twin.learner.q.sum() > 1.0
    forgetful.trial(3)
    twin.trial(3)
    np.testing.assert_allclose(forgetful.learner.q, 0.6 * twin.learner.q)
    assert forgetful.log_success(3) < twin.log_success(3)


def test_a_long_break_forgets_once_by_its_own_factor():
    student = ForgettingStudent(3, seed=2, eps=3.0, session_trials=4, forgetting=0.0, break_after=5,
                                break_forgetting=0.9)
    twin = ZooStudent(3, seed=2, eps=3.0)
    for _ in range(4):  # a session boundary with no forgetting at trial 4
        student.trial(3)
        twin.trial(3)
    np.testing.assert_array_equal(student.learner.q, twin.learner.q)
    student.trial(3)
    twin.trial(3)
    assert twin.learner.q.sum() > 1.0
    np.testing.assert_allclose(student.learner.q, 0.1 * twin.learner.q)


def test_the_nonstationary_learner_changes_its_rate_after_change_after_trials():
    # Level 1 with a bias that always moves on: every trial succeeds, q += lr (R - q).
    student = NonStationaryStudent(1, seed=0, eps=SURE, lr=0.1, lr_after=0.4, change_after=5)
    _outcomes(student, 1, 5)
    assert student.lr == 0.1
    q5 = student.learner.q[0, 0]
    assert q5 == pytest.approx(lm.REWARD * (1 - 0.9**5))
    student.trial(1)
    assert student.lr == 0.4
    assert student.learner.q[0, 0] == pytest.approx(q5 + 0.4 * (lm.REWARD - q5))


def test_heterogeneous_biases_spread_by_sigma_and_the_hard_step_is_harder_by_its_drop():
    draws = np.concatenate([HeterogeneousStudent(10, seed, eps=-1.0, sigma=1.5).learner.eps[0]
                            for seed in range(40)])
    assert draws.mean() == pytest.approx(-1.0, abs=0.4)  # se 1.5 / sqrt(400) = 0.075
    assert draws.std() == pytest.approx(1.5, abs=0.25)
    hard = HeterogeneousStudent(10, 3, eps=-1.0, sigma=0.0, hard_drop=2.5)
    assert hard.hard_level == 6
    np.testing.assert_allclose(hard.learner.eps[0], [-1.0] * 5 + [-3.5] + [-1.0] * 4)


def test_omissions_and_aborts_come_at_their_rates_teach_nothing_and_count_as_the_config_says():
    student = OmittingStudent(3, seed=5, omission_rate=0.3, abort_rate=0.1)
    outcomes = _outcomes(student, 1, 3000)
    assert outcomes.count("omission") / 3000 == pytest.approx(0.3, abs=0.03)  # sd 0.0084
    assert outcomes.count("abort") / 3000 == pytest.approx(0.1, abs=0.02)  # sd 0.0055
    assert student.learner.blocks[0] == outcomes.count("success") + outcomes.count("failure")
    for counted in (False, True):
        s = OmittingStudent(3, seed=5, counted=counted)
        config = engine_for("adaptive", 3, s, seed=5).config
        assert config.count_omission is counted and config.count_abort is counted


def test_decisions_follow_the_familys_schedule():
    every = ScheduledStudent(5, seed=1, decide_every=1)
    assert engine_for("adaptive", 5, every, seed=1).config.decide_every == 1
    # Block ends the client marks: the teacher decides there and nowhere else.
    student = ScheduledStudent(5, seed=1, block_mean=5)
    engine = engine_for("adaptive", 5, student, seed=1)
    assert engine.config.decide_every == MAX_DECIDE_EVERY
    _, state = engine.start()
    ends = decisions = 0
    for _ in range(2000):
        outcome = student.trial(state["level"])
        end = student.block_end()
        ends += end
        observed = engine.observe(state, [TrialObservation(state["level"], outcome, block_end=end)])
        decisions += len(observed.decisions)
        state = observed.state
    assert decisions == ends
    assert 2000 / ends == pytest.approx(5.0, abs=0.5)  # block lengths uniform on 1..9: sd of the mean 0.13


def test_each_family_runs_at_its_default_and_both_ends_without_duplicates():
    for family in FAMILIES.values():
        points = family.points()
        assert points[0] == family.params()
        assert len(points) == len({json.dumps(p, sort_keys=True) for p in points})
        for name, ends in family.ranges.items():
            assert {p[name] for p in points} >= set(ends)
        family.make(5, family.seed(0), points[-1]).trial(1)  # every point builds and runs a trial
    assert len(FAMILIES["decide-every"].points()) == 2  # its default is one end
    with pytest.raises(ValueError, match="no parameter"):
        FAMILIES["lapses"].params(lr_after=0.1)
    with pytest.raises(ValueError, match="has parameter lr_after"):  # a --set that no chosen family takes
        plan(["adaptive"], ["lapses", "bias"], overrides={"lr_after": 0.1})
    assert {p["eps"] for _, _, p in plan(["adaptive"], ["lapses", "bias"], overrides={"eps": -1.0})} == {-1.0}


def test_the_oracle_decides_on_the_students_true_state_and_only_where_its_model_fits():
    student = FAMILIES["bias"].make(5, 11)
    engine = engine_for("oracle", 5, student, seed=11)
    _, state = engine.start()
    _outcomes(student, 1, 6)
    belief = state_codec.from_json(_observed(engine, state["teacher"], student))
    np.testing.assert_allclose(belief["q"][0, 0], student.learner.q[0], rtol=1e-6)
    assert belief["eps"][0, 0] == pytest.approx(student.learner.eps[0, 0])
    cells = plan(["adaptive", "oracle"], ["bias", "lapses"])
    assert [(t, f) for t, f, _ in cells if t == "oracle"] == [("oracle", "bias")]  # the exact family's default
    assert len(plan(["oracle"], ["bias", "lapses"], oracle="exact")) == len(FAMILIES["bias"].points())
    assert len(plan(["oracle"], ["lapses"], oracle="all")) == len(FAMILIES["lapses"].points())


def test_a_run_is_a_function_of_its_teacher_family_params_and_repeat():
    run = Run("adaptive", "omissions", FAMILIES["omissions"].params(), 1, levels=3, cap=400)
    assert run_one(run) == run_one(run)


def test_bench_zoo_prints_the_table_and_writes_the_documented_json(tmp_path, capsys):
    out = tmp_path / "zoo.json"
    fast = json.dumps({"pomcp": {"simulations": 100, "particles": 100}, "oracle": {"simulations": 100}})
    rc = main(["bench", "zoo", "--teachers", "adaptive,pomcp,oracle", "--families", "rate,lapses",
               "--points", "default", "--repeats", "1", "--levels", "3", "--cap", "30",
               "--teacher-params", fast, "--workers", "1", "--quiet", "--out", str(out)])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert isinstance(doc["wall_s"], float) and doc["cpu_s"] > 0
    assert [(r["teacher"], r["family"]) for r in doc["results"]] == [
        ("adaptive", "rate"), ("pomcp", "rate"), ("oracle", "rate"), ("adaptive", "lapses"), ("pomcp", "lapses")]
    for r in doc["results"]:
        assert set(r) == {"teacher", "family", "params", "trials", "capped"}
        assert r["params"] == FAMILIES[r["family"]].params()
        assert len(r["trials"]) == len(r["capped"]) == 1
        assert 1 <= r["trials"][0] <= 30
        assert r["trials"][0] == 30 or not r["capped"][0]
    text = capsys.readouterr().out
    assert "| family | point | adaptive | pomcp | oracle |" in text
    assert "wall_s" in text
