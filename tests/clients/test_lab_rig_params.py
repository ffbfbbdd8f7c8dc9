"""The rig client hands the rig each level's task parameters with the level (issue 14 §8), against a real daemon:
``Rig.report``'s answer, the JSON outputs and ``--level-command``'s ``{params}`` and ``$TEACHD_PARAMS``."""

from __future__ import annotations

import json
import sys
import uuid

import pytest

from clients.lab_rig import Rig, Spool, SubjectConfig
from clients.lab_rig import daemon as rig_daemon
from clients.testing import local_server
from server.cli import main as teachd

LEVEL_PARAMS = [{"contrast": 1.0, "reward_ul": 3.0}, {"contrast": 0.5, "reward_ul": 2.5},
                {"contrast": 0.25, "reward_ul": 2.0}]


@pytest.fixture(scope="module")
def server():
    with local_server() as s:
        yield s


def record(i: int, level: int, subject: str) -> dict:
    return {"subject_id": subject, "session_id": "2026-01-05", "trial_index": i, "outcome": "success",
            "level": level}


def test_report_answers_with_the_levels_params(server, tmp_path):
    subject = f"m-{uuid.uuid4().hex[:6]}"
    config = SubjectConfig.discrete(3, teacher="fixed", params={"schedule": [[1, 3], [2, 3], [3, None]]},
                                    level_params=LEVEL_PARAMS, applies="next_session")
    with Rig(rig_daemon.make_client(server.url, server.key), Spool(tmp_path / "spool.sqlite"), config) as rig:
        first = rig.start(subject)
        assert (first.level, first.params, first.applies) == (1, LEVEL_PARAMS[0], "next_session")
        seen = []
        level = first.level
        for i in range(9):
            a = rig.report(record(i, level, subject))
            assert a.params == LEVEL_PARAMS[a.level - 1] and not a.stale
            seen.append(a.level)
            level = a.level
        assert seen == [1, 1, 2, 2, 2, 3, 3, 3, 3]
        # The spool keeps the answer with its params (what a rig gets while the daemon is unreachable).
        assert rig.current(subject).params == LEVEL_PARAMS[2]


def test_cli_hands_the_params_to_the_level_command_and_the_json_file(server, tmp_path, monkeypatch):
    import io

    subject = f"c-{uuid.uuid4().hex[:6]}"
    rows = "".join(json.dumps(record(i, 1, subject)) + "\n" for i in range(3))
    monkeypatch.setattr(sys, "stdin", io.StringIO(rows))
    out = tmp_path / "params.jsonl"
    script = ("import os, sys; open(sys.argv[1], 'a').write(sys.argv[2] + ' ' + os.environ['TEACHD_PARAMS'] + ' ' "
              "+ os.environ['TEACHD_APPLIES'] + '\\n')")
    command = f"{sys.executable} -c \"{script}\" {out} {{params}}"
    level_file = tmp_path / "level.json"
    code = teachd(["rig", "-", "--url", server.url, "--key", server.key, "--spool", str(tmp_path / "s.sqlite"),
                   "--levels", "3", "--level-params", json.dumps(LEVEL_PARAMS), "--teacher", "fixed",
                   "--teacher-params", json.dumps({"schedule": [[1, 3], [2, None]]}), "--decide-every", "1",
                   "--level-command", command, "--level-file", str(level_file), "--json", "--subject", subject])
    assert code == 0
    lines = out.read_text().splitlines()
    # The first level at registration, then the answer to the trials (the third ends level 1's three).
    as_sent = [line.split(" ") for line in lines]
    assert json.loads(as_sent[0][0]) == LEVEL_PARAMS[0] and json.loads(as_sent[-1][0]) == LEVEL_PARAMS[1]
    assert all(env == arg and applies == "next_trial" for arg, env, applies in as_sent)
    assert json.loads(level_file.read_text())["params"] == LEVEL_PARAMS[1]
