"""The quickstarts run (issue 14 §3): the code blocks of README.md and docs/quickstart/*.md against a real daemon.

A block marked ``<!-- quickstart: run -->`` (the HTML comment on the line before its fence) is run: a page's ``sh``
blocks in order as one bash script, its ``python`` blocks as one program, each with ``$TEACHD_URL`` and
``$TEACHD_KEY`` set to a ``local_server()``'s, as the pages tell the reader to set them. What cannot run here is
checked for what it sends: the MATLAB page's JSON (its ``sprintf`` templates, filled the way MATLAB fills them,
validated by the API's own models and posted), and the pyControl and Autopilot pages' classes, run on a stand-in
for the one base class each imports from its framework (their HTTP goes to the real daemon).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import types
from collections import namedtuple
from pathlib import Path

import pytest

from clients.http import TeachdClient
from clients.testing import local_server
from server.api.schemas.students import StudentCreate
from server.api.schemas.trials import TrialBatch

ROOT = Path(__file__).resolve().parents[1]
PAGES = ROOT / "docs" / "quickstart"
BLOCK = re.compile(r"<!-- quickstart: (?P<mark>[\w-]+) -->\n```(?P<lang>\w+)\n(?P<code>.*?)\n```", re.S)


def blocks(path: Path, mark: str, lang: str) -> list[str]:
    found = [m["code"] for m in BLOCK.finditer(path.read_text()) if m["mark"] == mark and m["lang"] == lang]
    assert found, f"{path.name} has no {lang} block marked {mark}"
    return found


@pytest.fixture(scope="module")
def server():
    with local_server() as s:
        yield s


@pytest.fixture
def client(server):
    with TeachdClient(server.url, server.key) as c:
        yield c


def run(server, argv: list[str], timeout_s: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "TEACHD_URL": server.url, "TEACHD_KEY": server.key,
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(argv, env=env, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    assert done.returncode == 0, f"exit {done.returncode}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


def run_shell(server, page: Path) -> str:
    return run(server, ["bash", "-c", "\n".join(blocks(page, "run", "sh"))]).stdout


def run_python(server, page: Path, timeout_s: float = 120) -> str:
    return run(server, [sys.executable, "-c", "\n\n".join(blocks(page, "run", "python"))], timeout_s).stdout


def answers(stdout: str) -> list[dict]:
    """The JSON documents a shell script printed, one a line (curl's answers)."""
    return [json.loads(line) for line in stdout.splitlines() if line.startswith("{")]


def test_every_quickstart_page_is_checked():
    pages = {p.name for p in PAGES.glob("*.md")}
    assert pages == {"curl.md", "python.md", "matlab.md", "pycontrol.md", "autopilot.md", "sb3.md"}
    for page in PAGES.glob("*.md"):
        assert BLOCK.search(page.read_text()), f"{page.name}: no block is marked to be run or checked"


def test_the_readme_hello_world_runs(server, client):
    out = answers(run_shell(server, ROOT / "README.md"))
    created, posted, assignment = out
    assert created["student_id"] == "mouse-1" and created["assignment"]["level"] == 1
    assert posted["accepted"] == 1 and posted["counted"] == 1
    assert assignment["level"] == posted["assignment"]["level"]
    assert client.get_student("mouse-1").trial_count == 1


def test_the_curl_quickstart_runs(server, client):
    out = answers(run_shell(server, PAGES / "curl.md"))
    created, *posts, assignment, override, decisions, refused = out
    assert created["assignment"]["params"] == {"contrast": 1.0}
    assert [p["accepted"] for p in posts] == [1, 1, 1] and posts[-1]["decisions"]
    assert assignment["level"] == posts[-1]["assignment"]["level"]
    assert assignment["params"] == created["curriculum"]["params"][assignment["level"] - 1]
    assert (override["decision"], override["level"], override["params"]) == ("override", 2, {"contrast": 0.5})
    assert [d["action"] for d in decisions["items"]][-1] == "override"
    assert refused["status"] == 422 and "body.trials.0.level" in refused["detail"]
    assert client.get_student("mouse-7").trial_count == 3  # the refused post wrote nothing


def test_the_python_quickstart_runs(server, client):
    out = run_python(server, PAGES / "python.md")
    assert "trials stored: 60" in out
    assert client.get_student("mouse-8").trial_count == 60
    decisions = list(client.iter_decisions("mouse-8"))
    assert len(decisions) > 1 and f"next: {decisions[-1].level}" in out


def test_the_sb3_quickstart_trains_under_a_minute(server, client):
    for module in ("torch", "stable_baselines3", "gymnasium"):
        pytest.importorskip(module, reason=f"the rl extra is not installed ({module} missing)")
    out = run(server, [sys.executable, "-c", f"import torch; torch.set_num_threads(1)\n"
                       f"{blocks(PAGES / 'sb3.md', 'run', 'python')[0]}"], timeout_s=90).stdout
    student = client.get_student("ppo-quickstart")
    assert student.trial_count > 20 and f"after {student.trial_count} episodes" in out
    assert student.teacher["name"] == "adaptive"


# -- MATLAB: the JSON its templates make -----------------------------------------------------------------------------
def matlab_chars(code: str, name: str) -> str:
    """The character vector ``name = ['...' ... '...'];`` in MATLAB code: its quoted pieces, joined."""
    match = re.search(rf"^\s*{name} = \[(.*?)\];", code, re.S | re.M)
    assert match, f"no {name} = [...]; in the MATLAB code"
    return "".join(s.replace("''", "'") for s in re.findall(r"'((?:[^']|'')*)'", match[1]))


def test_the_matlab_quickstart_sends_what_the_api_takes(server):
    import httpx

    from server.api.schemas.assignment import AssignmentPublic

    code = blocks(PAGES / "matlab.md", "matlab", "matlab")[0]
    assert "weboptions('MediaType', 'application/json', 'HeaderFields', {'Authorization', ['Bearer ' key]}" in code
    assert set(re.findall(r"reply\.assignment\.(\w+)", code)) <= set(AssignmentPublic.model_fields)
    student = matlab_chars(code, "student")
    StudentCreate.model_validate_json(student)
    template = matlab_chars(code, "trialFormat")
    call = re.search(r"sprintf\(trialFormat, ([^;]*)\);", code)
    assert call and len(call[1].split(",")) == len(re.findall(r"%[-\d.]*[sdf]", template))
    headers = {"Authorization": f"Bearer {server.key}", "Content-Type": "application/json"}
    with httpx.Client(base_url=server.url, headers=headers, timeout=30) as http:
        reply = http.put("/v1/students/bpod-mouse", content=student)
        assert reply.status_code == 201, reply.text
        assignment = reply.json()["assignment"]
        for trial in range(1, 31):
            outcome, rt = ("success", "0.412") if trial % 5 else ("omission", "null")
            # What sprintf(trialFormat, subject, session, currentTrial, level, seq, outcome, started, ended, rt, ...)
            # makes.
            body = template % ("bpod-mouse", "20260105-100000", trial, assignment["level"], assignment["seq"], outcome,
                               "2026-01-05T10:00:00.125+01:00", "2026-01-05T10:00:04.250+01:00", rt, "bpod-1")
            TrialBatch.model_validate_json(body)
            reply = http.post("/v1/students/bpod-mouse/trials", content=body)
            assert reply.status_code == 200, reply.text
            assert reply.json()["accepted"] == 1
            assignment = reply.json()["assignment"]
            assert assignment["params"]["contrast"] == json.loads(student)["curriculum"]["params"][
                assignment["level"] - 1]["contrast"]
        assert assignment["level"] > 1  # 24 successes in 30 trials: the teacher moved on
        stored = http.get("/v1/students/bpod-mouse/trials", params={"limit": 100}).json()["items"]
    assert [t["response_time_s"] for t in stored[:5]] == [0.412] * 4 + [None]
    assert stored[0]["started_at"] == "2026-01-05T09:00:00.125000Z"


# -- pyControl and Autopilot: their classes on a stand-in for the framework's base class -------------------------------
def load(page: str, mark: str, monkeypatch, stand_ins: dict[str, dict]) -> types.ModuleType:
    for name, attrs in stand_ins.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    module = types.ModuleType(f"quickstart_{mark}")
    exec(compile(blocks(PAGES / page, mark, "python")[0], page, "exec"), module.__dict__)
    return module


class PyControlApi:
    """What of pyControl's ``source.gui.api.Api`` the class uses: ``set_variable`` and ``print_message``."""

    def set_variable(self, name, value):
        self.__dict__.setdefault("variables", {})[name] = value

    def print_message(self, msg):
        self.__dict__.setdefault("messages", []).append(msg)


Print = namedtuple("Print", "data time")


def test_the_pycontrol_api_class_reports_trials_and_sets_the_level(server, client, monkeypatch):
    import time

    monkeypatch.setenv("TEACHD_URL", server.url)
    monkeypatch.setenv("TEACHD_KEY", server.key)
    monkeypatch.setenv("TEACHD_SUBJECT", "pyc-mouse")
    stand_ins = {"source": {}, "source.gui": {}, "source.gui.api": {"Api": PyControlApi}}
    module = load("pycontrol.md", "pycontrol", monkeypatch, stand_ins)
    answers = []
    real = module.teachd
    module.teachd = lambda *args: answers.append(real(*args)) or answers[-1]  # the real call, remembered
    api = module.Teachd()
    api.run_start()
    assert api.variables == {"level": 1, "contrast": 1.0}
    quiet = {"states": [], "events": [], "vars": [], "analog": [], "prints": []}
    for i in range(30):
        level = api.variables["level"]
        api.process_data_user({**quiet, "prints": [Print(f"trial level={level} outcome=success", 1000 * i)]})
        deadline = time.monotonic() + 10
        while not (len(answers) == i + 2 and api.latest == answers[-1]["assignment"]):
            assert time.monotonic() < deadline, "the trial was not posted"
            time.sleep(0.01)
        api.process_data_user(quiet)  # the GUI hands data on every state change: the next trial's start, say
    api.run_stop()
    final = client.get_assignment("pyc-mouse")
    assert final.level > 1 and api.variables == {"level": final.level, "contrast": final.params["contrast"]}
    trials = list(client.iter_trials("pyc-mouse"))
    assert len(trials) == 30 and all(t.verdict == "counted" for t in trials)
    assert trials[0].params == {"board_time_ms": 0} and not getattr(api, "messages", [])


def test_the_autopilot_hook_graduates_when_teachd_moves_on(server, client, monkeypatch):
    import logging

    monkeypatch.setenv("TEACHD_URL", server.url)
    monkeypatch.setenv("TEACHD_KEY", server.key)
    graduation = type("Graduation", (), {"logger": logging.getLogger("autopilot-stand-in")})
    stand_ins = {"autopilot": {}, "autopilot.tasks": {}, "autopilot.tasks.graduation": {"Graduation": graduation}}
    module = load("autopilot.md", "autopilot", monkeypatch, stand_ins)
    step = module.TeachdGraduation(student_id="ap-mouse", step_level=1)
    assert step.level == 1
    graduated_at = next(i for i in range(200) if step.update({"correct": 1, "trial_num": i, "session": 1}))
    assert client.get_assignment("ap-mouse").level == 2
    assert client.get_student("ap-mouse").trial_count == graduated_at + 1
    # The next step's hook: the same student (the same body again is a no-op), from level 2.
    step = module.TeachdGraduation(student_id="ap-mouse", step_level=2)
    assert step.level == 2 and not step.update({"correct": 0, "trial_num": 0, "session": 2})


def test_the_pycontrol_class_starts_without_the_daemon_and_reports_once_it_answers(server, client, monkeypatch):
    import time

    monkeypatch.setenv("TEACHD_URL", "http://127.0.0.1:9")  # nothing listens: the daemon is down at the start
    monkeypatch.setenv("TEACHD_KEY", server.key)
    monkeypatch.setenv("TEACHD_SUBJECT", "pyc-down")
    module = load("pycontrol.md", "pycontrol", monkeypatch, {"source": {}, "source.gui": {},
                                                              "source.gui.api": {"Api": PyControlApi}})
    api = module.Teachd()
    api.run_start()  # does not raise: the task runs its own level
    assert any("not reached at session start" in m for m in api.messages)
    quiet = {"states": [], "events": [], "vars": [], "analog": [], "prints": []}
    for i in range(3):
        api.process_data_user({**quiet, "prints": [Print("trial level=1 outcome=success", 1000 * i)]})
    module.TEACHD_URL = server.url  # the daemon is back
    deadline = time.monotonic() + 60
    while _trials(client, "pyc-down") < 3:
        assert time.monotonic() < deadline, "the trials were not reported"
        time.sleep(0.2)
    api.run_stop()
    assert [t.verdict for t in client.iter_trials("pyc-down")] == ["counted"] * 3


def _trials(client, student_id: str) -> int:
    """The student's trials stored (0 while it does not exist)."""
    from clients.http.errors import NotFound

    try:
        return client.get_student(student_id).trial_count
    except NotFound:
        return 0
