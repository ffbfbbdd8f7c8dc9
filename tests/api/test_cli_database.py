"""The commands name the database they use, and only `teachd serve` (or `--create`) makes a new SQLite file."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import httpx
import pytest

from clients.testing import free_port, teachd_command


def teachd(*args: str, cwd=None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("TEACHD_") or k == "TEACHD_EXECUTABLE"}
    return subprocess.run([*teachd_command(), *args], capture_output=True, text=True, timeout=120, check=False,
                          cwd=cwd, env=env)


@pytest.mark.parametrize("command", [["keys", "create", "--tenant", "lab"], ["keys", "list"],
                                     ["keys", "revoke", "abc"], ["replay", "--all"], ["migrate"]])
def test_a_command_refuses_a_missing_sqlite_file_and_names_it(tmp_path, command):
    done = teachd(*command, "--db", "sqlite:///lab/teachd.db", cwd=tmp_path)  # relative: named absolute
    path = tmp_path / "lab" / "teachd.db"
    assert done.returncode == 2, done.stderr
    assert f"no database at {path}" in done.stderr and "teachd serve" in done.stderr and "--create" in done.stderr
    assert not path.exists() and done.stdout == ""


def test_keys_create_with_create_makes_the_file_and_says_so_then_names_it(tmp_path):
    path = tmp_path / "teachd.db"
    made = teachd("keys", "create", "--tenant", "lab", "--create", "--db", f"sqlite:///{path}")
    assert made.returncode == 0 and f"created new database at {path}" in made.stderr, made.stderr
    assert made.stdout.strip().startswith("tdk_") and path.exists()
    listed = teachd("keys", "list", "--db", f"sqlite:///{path}")
    assert listed.returncode == 0 and f"database {path}" in listed.stderr and "lab" in listed.stdout
    again = teachd("migrate", "--db", f"sqlite:///{path}")
    assert again.returncode == 0 and "created" not in again.stderr


def _serve_log(path, workdir) -> str:
    port = free_port()
    log = workdir / f"serve-{port}.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([*teachd_command(), "serve", "--dev", "--port", str(port), "--db", f"sqlite:///{path}"],
                                stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)
        else:
            raise AssertionError(log.read_text())
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
    return log.read_text()


def test_serve_creates_a_new_database_and_says_where_then_names_it(tmp_path):
    path = tmp_path / "new.db"
    first = _serve_log(path, tmp_path)
    assert f"created new database at {path}" in first
    second = _serve_log(path, tmp_path)
    assert f"database {path}" in second and "created new database" not in second
