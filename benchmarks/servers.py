"""Starting and stopping the servers the benchmarks measure (shared by daemon_load, mixed_load, history).

Everything is loopback: ``teachd serve`` on a free port of 127.0.0.1, on a fresh
SQLite file or a fresh schema of a PostgreSQL database that ``Target.stop``
drops again.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

import httpx

from clients.testing import free_port, teachd_command

from . import loadgen

SERVER_CPU, CLIENT_CPU = 0, 1


@dataclass
class Target:
    name: str
    url: str
    key: str | None
    process: subprocess.Popen
    cleanup: list = field(default_factory=list)
    content_type: str = loadgen.JSON
    db_url: str | None = None

    def cpu_s(self) -> float:
        """CPU seconds of the server's main process."""
        return _proc_cpu_s(self.process.pid)

    def tree_cpu_s(self) -> float:
        """CPU seconds of the server's process and its live children (``--workers N`` starts N of them)."""
        total, todo = 0.0, [self.process.pid]
        while todo:
            pid = todo.pop()
            try:
                total += _proc_cpu_s(pid)
                for task in Path(f"/proc/{pid}/task").iterdir():
                    todo.extend(int(c) for c in (task / "children").read_text().split())
            except (OSError, ValueError):
                continue
        return total

    def database_cpu_s(self) -> float | None:
        """CPU seconds of the PostgreSQL backends serving this target now (by the ``application_name`` that
        ``postgres_schema`` gives its URL; read from ``/proc``, so only for a PostgreSQL on this machine);
        None for SQLite or a PostgreSQL elsewhere."""
        if self.db_url is None or not self.db_url.startswith("postgresql"):
            return None
        import psycopg
        from sqlalchemy.engine import make_url

        u = make_url(self.db_url)
        name = u.query.get("application_name")
        with psycopg.connect(host=u.host or "localhost", port=u.port or 5432, user=u.username,
                             password=u.password, dbname=u.database, autocommit=True) as conn:
            pids = [pid for (pid,) in conn.execute("SELECT pid FROM pg_stat_activity WHERE application_name = %s",
                                                   (name,))]
        try:
            return sum(_proc_cpu_s(pid) for pid in pids)
        except OSError:
            return None

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
        for step in self.cleanup:
            step()


def _proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


#: ``pin``'s value for a process free to run on every CPU (a child otherwise inherits its parent's mask).
EVERY_CPU = -1


def pin(pid: int, cpu: int | None) -> None:
    """Pin a process that has just started (one thread yet: the ones it starts inherit the mask) to ``cpu``, or
    free it to run on every CPU (``EVERY_CPU``); None: leave the mask it inherited."""
    if cpu is None or not hasattr(os, "sched_setaffinity"):
        return
    count = os.cpu_count() or 1
    if cpu == EVERY_CPU:
        os.sched_setaffinity(pid, range(count))
    elif count > cpu:
        os.sched_setaffinity(pid, {cpu})


def wait_ready(url: str, process: subprocess.Popen, path: str = "/readyz", timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"server at {url} exited with {process.returncode}")
        try:
            if httpx.get(url + path, timeout=1).status_code in (200, 404, 405):
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"server at {url} not ready in {timeout_s} s")


def teachd_run(args: list[str], env: dict) -> str:
    """Run a ``teachd`` subcommand to completion; its last line of output."""
    done = subprocess.run([*teachd_command(), *args], capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"teachd {args[0]}: {done.stderr}")
    return done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""


def finish(out: str | None, before: dict, table: str, **doc) -> dict:
    """The end of a benchmark run: the raw results (with the machine before and after, and the commit) to
    ``out`` if given, the table and the machine line printed."""
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    full = {"machine_before": before, "machine_after": machine(), "commit": commit, **doc}
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(full, indent=2))
    print(table)
    print(f"\nmachine: {before['cpus']} CPUs ({before['cpu_model']}); commit {commit}; load average before "
          f"{before['loadavg'][0]:.2f}, after {full['machine_after']['loadavg'][0]:.2f}"
          + (f"; raw: {out}" if out else ""))
    return full


def start_backend(backend: str, postgres_url: str | None, workers: int, workdir: Path, db_name: str,
                  settings: dict[str, str] | None = None) -> Target:
    """``teachd serve --workers N``, not pinned, on a fresh SQLite file (``db_name``) or a fresh schema of the
    PostgreSQL database at ``postgres_url`` (dropped when the target stops); ``settings``: TEACHD_* variables
    for the server (this process's own are never passed on)."""
    env, extra = {**bench_env(), **(settings or {})}, ["--workers", str(workers)]
    if backend == "sqlite":
        return start_teachd("sqlite", f"sqlite:///{workdir / db_name}", workdir, env, cpu=None, extra_args=extra)
    if not postgres_url:
        raise SystemExit("--backend postgres needs --postgres URL (or TEACHD_BENCH_POSTGRES_URL)")
    url, drop = postgres_schema(postgres_url)
    try:
        return start_teachd("postgres", url, workdir, env, cleanup=[drop], cpu=None, extra_args=extra)
    except BaseException:
        drop()
        raise


def bench_env() -> dict:
    """This process's environment without the TEACHD_ settings (the servers get only their flags)."""
    return {k: v for k, v in os.environ.items() if not k.startswith("TEACHD_")}


def start_teachd(name: str, db_url: str, workdir: Path, env: dict, cleanup=(), cpu: int | None = SERVER_CPU,
                 extra_args: tuple[str, ...] | list[str] = ()) -> Target:
    """Migrate ``db_url``, make a key, start ``teachd serve`` on it (pinned to ``cpu``, see ``pin``)."""
    teachd_run(["migrate", "--create", "--db", db_url], env)
    key = teachd_run(["keys", "create", "--tenant", "bench", "--db", db_url], env)
    port = free_port()
    log = open(workdir / f"{name}.log", "wb")  # noqa: SIM115 - the child holds it for its lifetime
    command = [*teachd_command(), "serve", "--host", "127.0.0.1", "--port", str(port), "--db", db_url,
               *extra_args]
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)
    pin(proc.pid, cpu)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_ready(url, proc)
    except BaseException:
        target = Target(name, url, key, proc, list(cleanup))
        target.stop()
        raise
    return Target(name, url, key, proc, list(cleanup), db_url=db_url)


def postgres_schema(admin_url: str) -> tuple[str, callable]:
    """A fresh schema of the database at ``admin_url``: (a URL that uses it, a function that drops it). The URL
    names the schema as its connections' ``application_name`` too (``Target.database_cpu_s``)."""
    import psycopg
    from sqlalchemy.engine import make_url

    u = make_url(admin_url)
    schema = f"teachd_bench_{uuid.uuid4().hex[:8]}"
    conninfo = {"host": u.host or "localhost", "port": u.port or 5432, "user": u.username,
                "password": u.password, "dbname": u.database, "autocommit": True}
    with psycopg.connect(**conninfo) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')

    def drop():
        with psycopg.connect(**conninfo) as conn:
            conn.execute(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE')
    sep = "&" if "?" in admin_url else "?"
    return f"{admin_url}{sep}options={quote(f'-csearch_path={schema}')}&application_name={schema}", drop


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpus": os.cpu_count(), "cpu_model": cpu, "python": platform.python_version(),
            "loadavg": os.getloadavg(), "platform": platform.platform()}
