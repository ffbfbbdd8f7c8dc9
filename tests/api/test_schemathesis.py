"""Issue 13, must show 3: schemathesis with every check (``st run --checks all``) against a live daemon, on SQLite
and on PostgreSQL, finds nothing.

CI-sized here: every phase (examples, coverage, fuzzing, stateful) with ``EXAMPLES`` cases per operation, and a
fixed seed under CI (a failure there reproduces: ``st replay`` or the same seed). Deeper, the command this runs
with a time budget instead (docs/benchmarks.md, "Reliability"; e.g. ``TEACHD_SCHEMATHESIS_EXAMPLES=200``). The
configuration, and the check it adds to schemathesis's own, are in tests/api/schemathesis.toml.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from server.api.app import create_app
from tests.store.backends import BACKENDS

from .conftest import serve

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = int(os.environ.get("TEACHD_SCHEMATHESIS_EXAMPLES", "10"))
SEED = "20261216"
BODY = {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "adaptive"}}


@pytest.fixture(scope="module", params=BACKENDS)
def live(request):
    with serve(request.param) as server:
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as c:
            for sid in ("a", "m1", "0"):  # real students, so that generated ids sometimes hit one
                assert c.put(f"/v1/students/{sid}", json=BODY).status_code in (200, 201)
        assert httpx.get(f"{server.url}/openapi.json").json() == create_app().openapi()
        yield server


def schemathesis_command(url: str, key: str, report_dir: Path, *more: str) -> list[str]:
    """``st run --checks all`` against ``url``, configured by tests/api/schemathesis.toml (run from the root)."""
    return [sys.executable, "-m", "schemathesis.cli", "--config-file", "tests/api/schemathesis.toml", "--no-color",
            "run", "openapi.yaml", "--url", url, "-H", f"Authorization: Bearer {key}", "--checks", "all",
            "--workers", "1", "--report-dir", str(report_dir), *more]


def test_schemathesis_with_every_check_finds_nothing(live, tmp_path):
    # Under CI the same cases every run; elsewhere they vary, so that every local run explores a little more.
    seed = ["--seed", SEED, "--generation-deterministic"] if os.environ.get("CI") else ["--generation-database",
                                                                                      "none"]
    done = subprocess.run(schemathesis_command(live.url, live.key, tmp_path, "--max-examples", str(EXAMPLES),
                                               *seed),
                          cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stdout[-12_000:] + done.stderr[-4000:]
    ran = re.search(r"(\d+) generated, (\d+) passed", done.stdout)  # every case generated passed every check
    assert ran and int(ran[1]) == int(ran[2]) > 0, done.stdout[-4000:]


def test_archiving_is_a_post_and_keeps_every_read(live):
    """What schemathesis's use-after-free check found (ST301): DELETE archived a student, and every read of it
    went on answering 200, as an archive should but a deleted resource must not. Archiving is an action now."""
    with httpx.Client(base_url=live.url, headers={"Authorization": f"Bearer {live.key}"}, timeout=30) as c:
        sid = f"arch-{os.urandom(4).hex()}"
        assert c.put(f"/v1/students/{sid}", json=BODY).status_code == 201
        trial = {"trial_id": "t0", "level": 1, "outcome": "success"}
        assert c.post(f"/v1/students/{sid}/trials", json={"trials": [trial]}).status_code == 200
        first = c.post(f"/v1/students/{sid}/archive")
        assert first.status_code == 200 and first.json()["archived"]
        again = c.post(f"/v1/students/{sid}/archive")  # idempotent: the same archive
        assert again.status_code == 200 and again.json()["archived_at"] == first.json()["archived_at"]
        for read in ("", "/trials", "/decisions", "/assignment", "/trials?format=jsonl"):
            assert c.get(f"/v1/students/{sid}{read}").status_code == 200, read
        assert c.get(f"/v1/students/{sid}/trials").json()["count"] == 1
        more = {"trials": [{**trial, "trial_id": "t1"}]}
        assert c.post(f"/v1/students/{sid}/trials", json=more).status_code == 409  # it takes no more trials
        gone = c.delete(f"/v1/students/{sid}")
        assert gone.status_code == 405 and "PUT" in gone.headers["allow"] and "DELETE" not in gone.headers["allow"]
