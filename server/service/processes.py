"""``ChildProcess``: where a compute thread sends teacher work that costs enough to be worth a process.

A planner's decision spends most of its time in numba kernels that release
the GIL, but between kernels (numpy on the belief, Python glue) it holds it,
and a compute thread that holds the GIL keeps the event loop waiting however
low its priority: every request in the process waits behind a POMCP step. In
a child process the work shares no GIL with request handling, and the whole
child runs at the compute priority (nice).

Each compute thread of a ``ComputePool`` owns at most one child, started the
first time that thread is given expensive work, in the background: until the
child has imported the teaching code and said it is ready, the thread runs
the work itself, so no request ever waits for a process to start. The child
keeps its own engines by config hash (an engine holds no student state).

A job is ``fn(engine, *args)``: ``fn`` a module-level function or a method of
``Engine`` (pickled by name), its arguments and result pickled. The child
answers with the result and the CPU seconds the work took there. An exception
raised by the work is re-raised in the thread; a child that dies (killed, out
of memory) fails only the job it was running, with ``ComputeError``, and is
started again for later work.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections import OrderedDict
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

log = logging.getLogger(__name__)
_ENGINES = 256  # per child
_STOP_S = 2.0
_MAIN = "from server.service.processes import main; main()"


class ComputeError(RuntimeError):
    """The child process computing a job stopped before answering."""


class ChildProcess:
    """One child process and the pipe to it; used by one thread at a time (its compute thread).

    The child is a fresh interpreter running ``main``, not a fork (this process runs threads and an event
    loop) nor multiprocessing's spawn (which re-runs the parent's main module).
    """

    def __init__(self, nice: int, name: str):
        self.nice = nice
        self.name = name
        self._process: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self._ready = False

    @property
    def pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    def ready(self) -> bool:
        """Whether the child can take work now; starts it (in the background) when none runs."""
        if self._process is None or self._process.poll() is not None:
            self._start()
            return False
        if not self._ready:
            assert self._conn is not None
            try:
                if self._conn.poll(0):
                    self._ready = self._conn.recv() == "ready"
            except (EOFError, OSError):
                self._discard()
        return self._ready

    def call(self, sha: str, config: Any, fn: Callable[..., Any], args: tuple) -> tuple[Any, float]:
        """(``fn(engine, *args)``, CPU seconds) computed in the child, for the engine of ``config``."""
        assert self._conn is not None and self._ready
        self._conn.send((sha, config, fn, args))  # a pickling error here leaves the child as it was
        try:
            ok, value, cpu = self._conn.recv()
        except (EOFError, OSError):
            code = None
            if self._process is not None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    code = self._process.wait(_STOP_S)  # the pipe closes a moment before the exit status
            self._discard()
            raise ComputeError(f"the compute process stopped (exit code {code}) while computing") from None
        if not ok:
            raise value
        return value, cpu

    def stop(self) -> None:
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._conn.send(None)
        if self._process is not None:
            try:
                self._process.wait(_STOP_S)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait(_STOP_S)
        self._discard()

    def _start(self) -> None:
        self._discard()
        mine, theirs = socket.socketpair()
        with theirs:
            self._process = subprocess.Popen(
                [sys.executable, "-c", _MAIN, str(theirs.fileno()), str(self.nice), self.name],
                pass_fds=[theirs.fileno()], stdin=subprocess.DEVNULL, close_fds=True)
        self._conn = Connection(mine.detach())
        self._conn.send(sys.path)  # so the child finds what this process imports (a job's function)
        log.debug("compute process started", extra={"pid": self._process.pid})

    def _discard(self) -> None:
        if self._conn is not None:
            self._conn.close()
        self._conn, self._ready = None, False
        if self._process is not None and self._process.poll() is not None:
            self._process = None


def _serve(conn: Connection, nice: int) -> None:
    """The child: lower its priority, import the teachers, then compute jobs until told to stop."""
    if nice and hasattr(os, "nice"):
        with contextlib.suppress(OSError):  # not permitted: run at the normal priority
            os.nice(nice)
    sys.path[:] = conn.recv()
    from server.teaching.engine import Engine  # the imports a job would pay for, paid before saying ready
    from server.teaching.planning import pomcp_kernels  # noqa: F401

    engines: OrderedDict[str, Engine] = OrderedDict()
    conn.send("ready")
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        sha, config, fn, args = job
        c0 = time.thread_time()
        try:
            engine = engines.get(sha)
            if engine is None:
                engine = engines[sha] = Engine(config)
                while len(engines) > _ENGINES:
                    engines.popitem(last=False)
            engines.move_to_end(sha)
            answer: tuple[bool, Any, float] = (True, fn(engine, *args), time.thread_time() - c0)
        except Exception as exc:  # noqa: BLE001 - handed to the thread that sent the job
            answer = (False, exc, 0.0)
        try:
            conn.send(answer)
        except Exception as exc:  # noqa: BLE001 - the result or the exception would not pickle
            conn.send((False, ComputeError(f"the compute process could not send its answer back: {exc!r}"), 0.0))


def main() -> None:
    """The child's entry: ``python -c _MAIN FD NICE NAME`` (started by ``ChildProcess``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the whole group: the parent stops us
    _serve(Connection(int(sys.argv[1])), int(sys.argv[2]))
