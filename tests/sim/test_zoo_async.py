"""Asynchronous clients in the zoo (``sim.zoo.clients``): every pattern keeps its outcomes, replays exactly, and
decides as the lockstep client at its cadence where rule 7 says it must. Fixed seeds; short runs."""

import json
import math

import pytest

from server.cli import main
from sim.zoo import client_bench
from sim.zoo.clients import CLIENTS, Driven, client_engine, drive, parse_clients
from sim.zoo.families import FAMILIES, family
from sim.zoo.run import engine_for, teach

LEVELS, CAP = 5, 200
POINTS = [(name, p) for name, c in CLIENTS.items() if name != "lockstep" for p in c.points]
FAST_POMCP = {"simulations": 300, "particles": 300}


def _drive(teacher: str, name: str, params: dict, repeat: int = 0, fam: str = "thesis", cap: int = CAP,
           teacher_params: dict | None = None) -> tuple[Driven, object]:
    f = family(fam)
    seed = f.seed(repeat)
    student = f.make(LEVELS, seed)
    engine = client_engine(teacher, LEVELS, student, seed, name, params, teacher_params)
    return drive(engine, student, cap, name, params), engine


def _moves(d: Driven) -> list[tuple]:
    return [(x.action, x.level, x.trial_count) for x in d.decisions]


@pytest.mark.parametrize(("name", "params"), POINTS, ids=[f"{n}-{json.dumps(p)}" for n, p in POINTS])
@pytest.mark.parametrize("teacher", ["adaptive", "incremental", "pomcp-robust"])
def test_every_client_keeps_at_least_99_percent_of_its_outcomes(teacher, name, params):
    tp = FAST_POMCP if teacher == "pomcp-robust" else None
    for repeat in range(2):
        d, _ = _drive(teacher, name, {**params, "tagged": True}, repeat, teacher_params=tp)
        assert d.counted > 0 and d.kept >= 0.99 * d.counted, (d.kept, d.counted)
        assert len(d.observations) == len(d.verdicts) and d.trials <= CAP


def test_untagged_trials_of_an_asynchronous_client_are_lost_off_level():
    """The same clients without rule 7: a trial run under an earlier assignment at its level is off_level."""
    for name, params in [("latency", {"k": 4}), ("batched", {"batch": 32}), ("offline", {}), ("pending", {"delay": 4})]:
        d, _ = _drive("adaptive", name, {**params, "tagged": False})
        assert d.kept < 0.9 * d.counted, name


@pytest.mark.parametrize(("name", "params"), [*POINTS, ("lockstep", {"decide_every": 7})])
def test_a_tagged_run_replays_exactly_given_where_reopened_decisions_were_made(name, params):
    d, engine = _drive("adaptive", name, {**params, "tagged": True}, repeat=1)
    decisions, verdicts, state = engine.replay(d.observations, settles=d.settles)
    assert [x.as_dict() for x in decisions] == [x.as_dict() for x in d.decisions]
    assert verdicts == d.verdicts
    assert state == d.state
    if name in ("latency", "pending"):
        assert d.settles  # the trials run before the client applied a decision reopened it


def test_the_offline_clients_decisions_do_not_depend_on_the_chunk_size():
    runs = [_drive(teacher, "offline", {"session_trials": 40, "chunk": chunk}, cap=300)[0]
            for teacher in ("adaptive",) for chunk in (1, 7, 40)]
    runs += [_drive("pomcp-robust", "offline", {"session_trials": 40, "chunk": chunk}, cap=300,
                    teacher_params=FAST_POMCP)[0] for chunk in (1, 13, 40)]
    for group in (runs[:3], runs[3:]):
        whole = group[-1]
        assert not whole.settles and len(whole.decisions) > 3
        for chunked in group[:-1]:
            assert chunked.trials == whole.trials
            assert [x.as_dict() for x in chunked.decisions] == [x.as_dict() for x in whole.decisions]
            assert chunked.verdicts == whole.verdicts
            # The same state, but for the levels the superseded versions named (a client was told of them).
            assert {**chunked.state, "named": None} == {**whole.state, "named": None}
        assert group[0].settles  # posted a trial at a time, each offline session reopened its decision


def test_the_lockstep_client_is_the_zoos_own_loop():
    f = family("thesis")
    for tagged in (True, False):
        d, _ = _drive("adaptive", "lockstep", {"tagged": tagged}, repeat=2)
        student = f.make(LEVELS, f.seed(2))
        taught = teach(engine_for("adaptive", LEVELS, student, f.seed(2)), student, CAP)
        assert (d.trials, d.capped) == (taught.trials, taught.capped)
        assert [x.as_dict() for x in d.decisions] == [x.as_dict() for x in taught.decisions]


@pytest.mark.parametrize("teacher", ["adaptive", "pomcp-robust"])
def test_batches_of_b_and_pending_decisions_decide_as_lockstep_at_their_cadence(teacher):
    """A batch of B under one assignment is one block of B; a decision that arrives D trials late takes those D
    trials into its block (rule 7's reopening): lockstep at decide_every B, and at 3 + D."""
    tp = FAST_POMCP if teacher == "pomcp-robust" else None
    for name, params, de in [("batched", {"batch": 8}, 8), ("pending", {"delay": 4}, 7)]:
        d, _ = _drive(teacher, name, {**params, "tagged": True}, teacher_params=tp)
        base, _ = _drive(teacher, "lockstep", {"decide_every": de, "tagged": False}, teacher_params=tp)
        assert d.trials == base.trials, name
        n = len(base.decisions)
        assert _moves(d)[:n] == _moves(base), name
        # Where the run ended inside a batch, the batched client posted the trials it had: one more decision.
        assert all(x.trial_count == len(d.observations) for x in d.decisions[n:]), name


def test_latency_applies_each_answer_k_trials_after_it():
    d, _ = _drive("adaptive", "latency", {"k": 2, "tagged": True}, cap=60)
    moved = next(x for x in d.decisions[1:] if x.level != d.decisions[0].level)
    at = moved.trial_count  # trials posted when the moving decision (its last version) was made
    # Its first version was made k = 2 trials earlier and applied k trials after its answer.
    assert all(t.level == d.decisions[0].level for t in d.observations[:at])
    assert d.observations[at].assignment_seq == moved.seq


def test_clients_parse_their_points_and_refuse_what_they_do_not_have():
    assert parse_clients(["latency"]) == [("latency", [{"k": 1}, {"k": 4}, {"k": 8}])]
    assert parse_clients(["offline:chunk=1/10:session_trials=50"]) == [
        ("offline", [{"chunk": 1, "session_trials": 50}, {"chunk": 10, "session_trials": 50}])]
    with pytest.raises(ValueError, match="no parameter"):
        parse_clients(["batched:k=3"])
    with pytest.raises(ValueError, match="unknown client"):
        parse_clients(["sometimes"])
    with pytest.raises(ValueError, match="batch must be"):
        _drive("adaptive", "batched", {"batch": 0})
    assert "thesis" not in FAMILIES  # the default zoo is unchanged


def test_bench_zoo_clients_prints_the_tables_and_writes_the_documented_json(tmp_path, capsys):
    out = tmp_path / "clients.json"
    rc = main(["bench", "zoo", "--clients", "latency:k=1,batched:batch=4", "--teachers", "adaptive",
               "--repeats", "2", "--levels", "3", "--cap", "90", "--workers", "1", "--quiet", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "| thesis | adaptive | latency | k=1 |" in text and "latency ÷ lockstep: geomean" in text
    doc = json.loads(out.read_text())
    assert [(r["client"], r["client_params"]) for r in doc["results"]] == [
        ("lockstep", {"decide_every": 3, "tagged": False}),
        ("latency", {"k": 1, "tagged": True}), ("latency", {"k": 1, "tagged": False}),
        ("lockstep", {"decide_every": 4, "tagged": False}),
        ("batched", {"batch": 4, "tagged": True}), ("batched", {"batch": 4, "tagged": False})]
    for r in doc["results"]:
        assert set(r) == {"teacher", "family", "params", "decide_every", "client", "client_params", "trials",
                          "capped", "kept", "counted"}
        assert len(r["trials"]) == 2 and all(k <= c for k, c in zip(r["kept"], r["counted"], strict=True))
    assert client_bench.log_ratio([([2.0, 2.0], [1.0, 1.0])]) == pytest.approx((0.6931, 0.0), abs=1e-4)
    den = [1.0, 3.0]
    value, se = client_bench.log_ratio([([2.0, 6.0], den), ([4.0, 4.0], den), ([3.0, 1.0], [1.0, 1.0])])
    assert value == pytest.approx((math.log(2) + math.log(2) + math.log(2)) / 3) and se > 0
