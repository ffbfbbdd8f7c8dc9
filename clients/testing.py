"""A real teachd for other people's tests, without Docker: ``local_server()``.

    from clients.testing import local_server

    with local_server() as (url, key):
        ...  # a `teachd serve` process on a free loopback port, a temporary SQLite file, a key

It starts the ``teachd`` command (a separate process, reached over HTTP only),
waits until ``/readyz`` answers, yields a ``LocalServer`` (which unpacks as
``(url, key)``), and on exit stops the process (SIGTERM, then SIGKILL after a
grace period) and deletes the temporary directory. ``kill()`` and ``restart()``
let a test crash it and bring it back on the same database and port.

The pytest fixtures ``teachd_server`` and ``teachd_client`` (``clients.pytest_plugin``)
are registered as a pytest plugin by the package's entry points.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import httpx


def teachd_command() -> list[str]:
    """How to run ``teachd``.

    $TEACHD_EXECUTABLE, the script beside this Python, on PATH, or ``-m server.cli``.
    """
    if os.environ.get("TEACHD_EXECUTABLE"):
        return shlex.split(os.environ["TEACHD_EXECUTABLE"])
    beside = Path(sys.executable).with_name("teachd")
    if beside.exists():
        return [str(beside)]
    found = shutil.which("teachd")
    if found:
        return [found]
    return [sys.executable, "-m", "server.cli"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class LocalServer:
    url: str
    key: str
    db_url: str
    port: int
    workdir: Path
    args: list[str]
    env: dict[str, str]
    startup_timeout_s: float
    process: subprocess.Popen | None = field(default=None, repr=False)
    log_path: Path | None = None

    def __iter__(self):  # ``with local_server() as (url, key)``
        yield self.url
        yield self.key

    def create_key(self, tenant: str, label: str | None = None, scope: str | None = None) -> str:
        """A key for a tenant (created if new) on this server's database; ``scope``: read, write or admin
        (the default)."""
        return _new_key(self.db_url, tenant, label, self.env, scope)

    def start(self) -> None:
        if self.process is not None and self.process.poll() is None:
            raise RuntimeError("the server is already running")
        self.log_path = self.workdir / f"serve-{int(time.time() * 1000)}.log"
        with open(self.log_path, "wb") as log:  # the child keeps its own descriptor
            self.process = subprocess.Popen(
                [*teachd_command(), "serve", "--host", "127.0.0.1", "--port", str(self.port),
                 "--db", self.db_url, *self.args], stdout=log, stderr=subprocess.STDOUT, env=self.env)
        self._wait_ready()

    def stop(self, grace_s: float = 10.0) -> None:
        """SIGTERM (uvicorn finishes the requests in flight), then SIGKILL after ``grace_s``."""
        if self.process is None or self.process.poll() is not None:
            return
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(grace_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(5)

    def kill(self) -> None:
        """SIGKILL: no shutdown at all, as a crash."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait(10)

    def restart(self) -> None:
        self.stop()
        self.start()

    def log_tail(self, lines: int = 40) -> str:
        if self.log_path is None or not self.log_path.exists():
            return ""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.startup_timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"teachd serve exited with status {self.process.returncode} before it was "
                                   f"ready:\n{self.log_tail()}")
            try:
                if httpx.get(f"{self.url}/readyz", timeout=1.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.05)
        self.kill()
        raise RuntimeError(f"teachd serve was not ready within {self.startup_timeout_s:.0f} s:\n"
                           f"{self.log_tail()}")


def _check_free(port: int) -> None:
    """A port asked for is checked before the server starts: another server already on it would answer the
    readiness probe in the new one's place."""
    if not 1 <= port <= 65535:
        raise ValueError(f"port {port} is not a TCP port (1 to 65535)")
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn: a port left in TIME_WAIT is free
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            raise RuntimeError(f"port {port} is taken on 127.0.0.1: stop what uses it, or leave port out for a "
                               "free one") from None


def _run_teachd(args: Sequence[str], env: dict[str, str]) -> str:
    done = subprocess.run([*teachd_command(), *args], capture_output=True, text=True, env=env, timeout=120,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"teachd {' '.join(args[:2])} failed ({done.returncode}): {done.stderr.strip()}")
    return done.stdout


def _new_key(db_url: str, tenant: str, label: str | None, env: dict[str, str], scope: str | None = None,
             create: bool = False) -> str:
    """A key made by ``teachd keys create``; ``admin`` unless ``scope`` says otherwise (a test drives every route:
    the command's own default, ``write``, is for a rig's or a trainer's key)."""
    args = ["keys", "create", "--tenant", tenant, "--db", db_url, *(["--create"] if create else []),
            "--scope", scope or "admin"]
    if label:
        args += ["--label", label]
    return _run_teachd(args, env).strip().splitlines()[-1]


@contextmanager
def local_server(*, db_url: str | None = None, tenant: str = "test", workers: int = 1, dev: bool = False,
                 extra_args: Sequence[str] = (), env: dict[str, str] | None = None,
                 startup_timeout_s: float = 60.0, port: int | None = None) -> Iterator[LocalServer]:
    """A running ``teachd serve`` on loopback; see the module docstring.

    ``db_url``: another database (a PostgreSQL test database, say; it is
    migrated first). ``dev``: serve without keys (the key yielded is then "").
    ``port``: this port (a ``RuntimeError`` saying so if it is taken) instead of a free one.
    """
    if port is not None:
        _check_free(port)
    workdir = Path(tempfile.mkdtemp(prefix="teachd-local-"))
    full_env = {k: v for k, v in os.environ.items()
                if not k.startswith("TEACHD_") or k == "TEACHD_EXECUTABLE"}
    full_env.update(env or {})
    db = db_url or f"sqlite:///{workdir / 'teachd.db'}"
    server: LocalServer | None = None
    try:
        if not db.startswith("sqlite") or dev:  # `keys create --create` sets up a new SQLite file itself
            _run_teachd(["migrate", "--create", "--db", db], full_env)
        key = "" if dev else _new_key(db, tenant, "local_server", full_env, create=True)
        args = [*(["--dev"] if dev else []), "--workers", str(workers), *extra_args]
        for attempt in range(3):  # a free port can be taken between probing and binding
            chosen = port or free_port()
            server = LocalServer(url=f"http://127.0.0.1:{chosen}", key=key, db_url=db, port=chosen,
                                 workdir=workdir, args=args, env=full_env,
                                 startup_timeout_s=startup_timeout_s)
            try:
                server.start()
                break
            except RuntimeError as exc:
                taken = "address already in use" in server.log_tail().lower()
                if port is not None and taken:
                    raise RuntimeError(f"port {port} is taken on 127.0.0.1: stop what uses it, or leave port "
                                       "out for a free one") from exc
                if attempt == 2 or not taken:
                    raise
        yield server
    finally:
        if server is not None:
            server.stop()
        shutil.rmtree(workdir, ignore_errors=True)
