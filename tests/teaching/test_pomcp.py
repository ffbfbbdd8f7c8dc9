"""POMCP teacher and oracle (issue 3): state, determinism, config, robustness, and that it teaches."""

import base64
import json
import subprocess
import sys

import numpy as np
import pytest

from server.teaching import learner_model as lm
from server.teaching import rng
from server.teaching.planning import belief_kernels
from server.teaching.planning import pomcp_kernels as kernels
from server.teaching.state import StateFormatError
from server.teaching.teachers import make_teacher
from sim import oracle  # noqa: F401  (registers "oracle")
from sim.bench.sequence import run_teacher
from sim.sequence import SequenceStudents

FAST = {"simulations": 200, "particles": 200}


def drive(t, seed, blocks, n=5, eps=-1.0, roundtrip=False):
    student = SequenceStudents(np.array([eps]), n, np.array([seed]))
    state = t.init(n, seed)
    decisions = []
    for _ in range(blocks):
        out = student.train(np.array([t.level(state)]))[0]
        d, state = t.step(state, out.tolist())
        if roundtrip:
            state = json.loads(json.dumps(state))
        decisions.append((d.action, d.level, d.estimate["values"]["increment"]))
    return decisions, state


def test_state_is_the_belief_as_float32_and_round_trips_through_json():
    t = make_teacher("pomcp", FAST)
    live, live_state = drive(t, seed=4, blocks=12)
    stored, stored_state = drive(t, seed=4, blocks=12, roundtrip=True)
    assert live == stored
    assert json.dumps(live_state, sort_keys=True) == json.dumps(stored_state, sort_keys=True)
    fields = stored_state["fields"]
    assert fields["belief_format"] == 1
    for k, shape in (("q", [200, 5]), ("eps", [200]), ("lr", [200])):
        assert fields[k]["dtype"] == "float32" and fields[k]["shape"] == shape


def test_same_seed_and_simulation_count_give_the_same_decisions():
    a, sa = drive(make_teacher("pomcp", FAST), seed=7, blocks=10)
    b, sb = drive(make_teacher("pomcp", FAST), seed=7, blocks=10)
    _, sc = drive(make_teacher("pomcp", FAST), seed=8, blocks=10)
    assert a == b and sa == sb
    assert sc["fields"]["eps"] != sa["fields"]["eps"]


@pytest.mark.parametrize("params, field", [
    ({"simulations": 0}, "simulations"),
    ({"gamma": 1.5}, "gamma"),
    ({"observation": "pixels"}, "observation"),
    ({"eps_prior": (2.0, -2.0)}, "eps_prior"),
    ({"lr_prior": (0.0, 2.0)}, "lr_prior"),
    ({"time_budget_ms": -1}, "time_budget_ms"),
    ({"simulation": 10}, "simulation"),
])
def test_bad_config_is_refused_naming_the_field(params, field):
    with pytest.raises(ValueError, match=field):
        make_teacher("pomcp", params)


@pytest.mark.parametrize("observation", ["transcript", "binned"])
def test_a_decision_after_an_unexpected_observation_succeeds(observation):
    t = make_teacher("pomcp", {**FAST, "observation": observation})
    state = t.init(10, 3)
    # Twenty successes on the first block: longer than any simulated block.
    d, state = t.step(state, [1] * 20)
    assert 1 <= d.level <= 10
    # A failure where every particle succeeds with probability 1: all weights are 0.
    state["fields"]["q"] = _full(200, 10, 1e4)
    d, state = t.step(state, [0, 0, 0])
    assert 1 <= d.level <= 10
    assert state["fields"]["degenerate"] == 1
    d, state = t.step(state, [1, 0, 1])
    assert 1 <= d.level <= 10


def _full(m, n, value):
    raw = np.full((m, n), value, dtype="<f4").tobytes()
    return {"dtype": "float32", "shape": [m, n], "b64": base64.b64encode(raw).decode("ascii")}


def test_an_unknown_belief_format_is_refused():
    t = make_teacher("pomcp", FAST)
    state = t.init(5, 0)
    state["fields"]["belief_format"] = 99
    with pytest.raises(StateFormatError):
        t.step(state, [1, 1, 1])


def test_time_budget_stops_the_search():
    t = make_teacher("pomcp", {"simulations": 1_000_000, "time_budget_ms": 5, "particles": 100})
    d, _ = t.step(t.init(10, 0), [0, 0, 0])
    assert 0 < d.estimate["simulations"] < 1_000_000


def test_belief_update_on_successes_is_the_learner_update():
    """Conditioned on success every step moves, so the update is deterministic: compare with learner_model."""
    m, n = 4, 6
    q = np.linspace(0, 3, m * n).reshape(m, n).astype(np.float32)
    eps = np.array([-1.0, 0.0, 0.5, 2.0], dtype=np.float32)
    lr = np.full(m, 0.1, dtype=np.float32)
    out = (np.empty_like(q), np.empty_like(eps), np.empty_like(lr), np.empty_like(lr), np.empty_like(q))
    level = 4
    belief_kernels.belief_update(q, eps, lr, np.zeros(m), np.zeros((m, n)), n, level, np.ones(3, dtype=np.int8), 0.0,
                                 0.0, 0.0, 0.0, 1.0, 0.0, 10.0, np.array([1], dtype=np.uint64), *out)
    _, expect = lm.run_block(q.astype(np.float64), eps.astype(np.float64)[:, None], np.full(m, level),
                             np.zeros((m, 3, n)))
    # Equal weights are not guaranteed (different likelihoods), so compare each output to its source row.
    for j in range(m):
        src = int(np.argmin(np.abs(eps - out[1][j])))
        np.testing.assert_allclose(out[0][j], expect[src], rtol=1e-5)


def test_episode_success_rate_matches_the_learner():
    """The one-uniform halting draw gives the learner's success probability prod sigma(q + eps)."""
    n, eps = 4, 0.3
    q0 = np.array([1.0, 0.5, 2.0, 0.0])
    hits = 0
    st = np.array([rng.key(5, 1).item()], dtype=np.uint64)
    trials = 20000
    for _ in range(trials):
        q = q0.copy()
        p = 1 / (1 + np.exp(-(q + eps)))
        hits += kernels._block(q, p, eps, np.zeros(n), 0.1, n, 1, 10.0, 0.0, st)
    expect = float(lm.success_prob(q0, eps, n))
    assert abs(hits / trials - expect) < 4 * np.sqrt(expect * (1 - expect) / trials)


def test_pomcp_trains_students():
    """Seeded: every run trained, far below the cap (reference Fig 3.7 at N=3: about 18 / 8 for eps = -1 / 1)."""
    cells = run_teacher("pomcp", [3], [-1.0, 1.0], repeats=4, teacher_params={"simulations": 1000})
    for cell in cells:
        assert not any(cell.capped)
        assert np.mean(cell.interactions) <= (40 if cell.eps < 0 else 15), cell


def test_oracle_sees_the_true_state_and_trains_students():
    cells = run_teacher("oracle", [3], [-1.0], repeats=4, teacher_params={"simulations": 1000})
    assert not any(cells[0].capped) and np.mean(cells[0].interactions) <= 40
    t = make_teacher("oracle", {"simulations": 50})
    students = SequenceStudents(np.array([0.5]), 4, np.array([1]))
    state = t.init_batch(np.array([4]), np.array([1]))
    out = students.train(state["level"])
    state = t.observe_students(state, students.q, students.eps, students.lr)
    np.testing.assert_allclose(state["q"][0, 0], students.q[0], rtol=1e-6)
    d, state = t.step_batch(state, out)
    assert not state["truth"][0]
    true_success = float(np.exp(students.log_success(np.array([1]))[0]))
    assert d.estimate["success"][0] == pytest.approx(true_success, rel=1e-5)


def test_the_daemon_side_never_imports_sim():
    code = ("import sys, server.teaching.teachers; "
            "assert not any(m == 'sim' or m.startswith('sim.') for m in sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_latency_bench_reports_the_documented_fields(tmp_path):
    from server.cli import main
    out = tmp_path / "lat.json"
    assert main(["bench", "latency", "--teacher", "pomcp", "--levels", "3", "--eps", "0", "--simulations", "50",
                 "--decisions", "5", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    for k in ("teacher", "N", "simulations", "decisions", "p50_ms", "p99_ms", "max_ms"):
        assert k in doc
    assert doc["teacher"] == "pomcp" and doc["N"] == 3 and doc["simulations"] == 50
    assert 1 <= doc["decisions"] <= 5 and doc["p50_ms"] <= doc["p99_ms"] <= doc["max_ms"]
