"""The simulated animal: rig-style records, sessions, lapses, forgetting, determinism."""

import json

import numpy as np

from server.cli import main
from sim.animal import SimulatedAnimal


def test_records_look_like_a_rigs_and_sessions_roll_over():
    a = SimulatedAnimal("m1", eps=1.0, n_levels=3, seed=1, trials_per_session=5)
    records = [a.trial(2) for _ in range(12)]
    assert [r["trial_index"] for r in records] == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0, 1]
    assert len({r["session_id"] for r in records}) == 3
    for r in records:
        assert set(r) >= {"subject_id", "session_id", "trial_index", "outcome", "start_time", "stop_time",
                          "level", "response_time", "stimulus", "rig_id"}
        assert r["outcome"] in {"success", "failure", "omission"}
        assert r["level"] == 2
    assert len({(r["session_id"], r["trial_index"]) for r in records}) == 12  # stable, unique trial ids


def test_the_same_seed_is_the_same_animal():
    a = [SimulatedAnimal("m", -1.0, 4, seed=3).trial(1)["outcome"] for _ in range(1)]
    b = [SimulatedAnimal("m", -1.0, 4, seed=3).trial(1)["outcome"] for _ in range(1)]
    assert a == b
    x, y = SimulatedAnimal("m", -1.0, 4, seed=3), SimulatedAnimal("m", -1.0, 4, seed=3)
    assert [x.trial(2)["outcome"] for _ in range(50)] == [y.trial(2)["outcome"] for _ in range(50)]


def test_lapses_and_omissions_happen_at_their_rates():
    a = SimulatedAnimal("m", eps=5.0, n_levels=1, seed=0, lapse_rate=0.2, lapse_success=0.0,
                        omission_rate=0.1, trials_per_session=10_000)
    outcomes = [a.trial(1)["outcome"] for _ in range(2000)]
    # An expert (eps = 5) fails only on lapses (20%) and omits on 10%: 2000 trials, sd ~ 9 and 7 trials.
    assert abs(outcomes.count("omission") / 2000 - 0.1) < 0.02
    expected_failures = 0.2 + 0.7 * (1 - 1 / (1 + np.exp(-5.0)))  # lapses always fail here; experts rarely
    assert abs(outcomes.count("failure") / 2000 - expected_failures) < 0.03


def test_forgetting_between_sessions():
    a = SimulatedAnimal("m", eps=0.0, n_levels=2, seed=0, trials_per_session=50, forgetting=0.5,
                        lapse_rate=0.0, omission_rate=0.0)
    for _ in range(49):
        a.trial(2)
    before = a.q.copy()
    a.trial(2)  # the 50th trial ends the session: values halve overnight
    assert a.session == 1
    assert np.all(a.q <= before * 0.5 + 1.5)  # the last trial's update is at most lr * R
    assert a.q.sum() < before.sum()


def test_cli_appends_jsonl_and_follows_the_level_file(tmp_path):
    out, level = tmp_path / "trials.jsonl", tmp_path / "level.txt"
    level.write_text("3\n")
    assert main(["animal", "--levels", "4", "--trials", "7", "--out", str(out),
                 "--level-file", str(level)]) == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(rows) == 7 and all(r["level"] == 3 for r in rows)
