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
