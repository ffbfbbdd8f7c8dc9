"""Where the next level goes: a line on stdout, a file the rig software reads, a command it runs.

A sink gets every fresh assignment (``RigAssignment``) the daemon returns and
must never take the client down: a sink that fails logs why and the client
goes on (the assignment is also kept in the spool, and the next one is sent
again in full).

* ``LineSink``: one line per assignment on a stream: the level alone
  (``"3"``; for a continuous curriculum the difficulty to run, ``"0.42"``),
  or with ``as_json`` the whole assignment as one JSON object.
* ``FileSink``: the file holds the current level (the difficulty for a
  continuous curriculum; or JSON) and nothing else.
  Written atomically (a temporary file in the same directory, fsync'd, then
  renamed over the old one, then the directory fsync'd), so rig software that
  reads it at any moment sees the old level or the new one, never half a
  file. ``{subject}`` in the path gives one file per subject.
* ``CommandSink``: runs a command with ``{level}``, ``{subject}``,
  ``{decision}``, ``{seq}`` and ``{difficulty}`` (empty for a discrete
  curriculum) put into its arguments (no shell: a subject id cannot inject
  anything), with ``TEACHD_LEVEL``, ``TEACHD_DIFFICULTY``, ``TEACHD_SUBJECT``,
  ``TEACHD_DECISION`` and ``TEACHD_ASSIGNMENT`` (JSON) in its environment,
  and a timeout.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shlex
import subprocess
import sys
import tempfile
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RigAssignment:
    """The level to run next for a subject, in the rig's own numbering (``level_offset`` taken off).

    ``stale``: the daemon could not be reached; this is the last assignment it
    gave (or none yet: ``level`` is None). ``after_trial``: the last trial id
    the daemon had acknowledged when it answered. ``difficulty`` and
    ``increment``: a continuous curriculum's difficulty to run (of ``level``,
    the grid index) and the teacher's current increment; None otherwise.
    ``params``: the task parameters of ``level`` when the subject's curriculum
    gives them (its ``params``), for the rig to run the level with; None
    otherwise. ``applies``: when the rig should switch to it (``now``,
    ``next_trial``, ``next_session``; the subject's config).
    """

    subject_id: str
    level: int | None
    decision: str | None = None
    seq: int | None = None
    graduated: bool = False
    estimate: dict[str, Any] = field(default_factory=dict)
    trial_count: int | None = None
    after_trial: str | None = None
    stale: bool = False
    difficulty: float | None = None
    increment: float | None = None
    params: dict[str, Any] | None = None
    applies: str | None = None
    #: Decided by the rig's own engine while the daemon was unreachable (``Rig(local_engine=True)``).
    local: bool = False

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def text(self, as_json: bool) -> str:
        if as_json:
            return json.dumps(self.as_dict(), separators=(",", ":"), allow_nan=False)
        return str(self.level) if self.difficulty is None else f"{self.difficulty:.12g}"


class Sink(ABC):
    """Receives fresh assignments; ``emit`` never raises (failures are logged)."""

    def emit(self, a: RigAssignment) -> None:
        try:
            self._emit(a)
        except Exception:  # a rig's output failing must not stop trials being spooled and sent
            log.exception("could not hand level %s for %s to %s", a.level, a.subject_id, self)

    @abstractmethod
    def _emit(self, a: RigAssignment) -> None: ...


class LineSink(Sink):
    def __init__(self, stream: IO[str] | None = None, as_json: bool = False):
        self.stream, self.as_json = stream, as_json

    def _emit(self, a: RigAssignment) -> None:
        stream = self.stream or sys.stdout
        stream.write(a.text(self.as_json) + "\n")
        stream.flush()

    def __repr__(self) -> str:
        return "stdout" if self.stream is None else f"LineSink({self.stream!r})"


def atomic_write(path: Path, text: str) -> None:
    """Replace ``path`` by ``text``: readers see the old content or the new, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)  # the rename itself survives a power cut
    finally:
        os.close(dfd)


class FileSink(Sink):
    def __init__(self, path: str | Path, as_json: bool = False):
        self.template, self.as_json = str(path), as_json

    def path_for(self, subject_id: str) -> Path:
        return Path(self.template.replace("{subject}", subject_id))

    def _emit(self, a: RigAssignment) -> None:
        atomic_write(self.path_for(a.subject_id), a.text(self.as_json) + "\n")

    def __repr__(self) -> str:
        return f"file {self.template}"


class CommandSink(Sink):
    def __init__(self, command: str | list[str], timeout_s: float = 30.0):
        self.argv = shlex.split(command) if isinstance(command, str) else list(command)
        if not self.argv:
            raise ValueError("the level command is empty: give a program, e.g. "
                             "--level-command 'set-stage {level}'")
        self.timeout_s = timeout_s

    def _emit(self, a: RigAssignment) -> None:
        values = {"level": "" if a.level is None else str(a.level), "subject": a.subject_id,
                  "decision": a.decision or "", "seq": "" if a.seq is None else str(a.seq),
                  "difficulty": "" if a.difficulty is None else f"{a.difficulty:.12g}",
                  "params": "" if a.params is None else json.dumps(a.params, separators=(",", ":")),
                  "applies": a.applies or ""}
        argv = [_fill(arg, values) for arg in self.argv]
        env = {**os.environ, "TEACHD_LEVEL": values["level"], "TEACHD_DIFFICULTY": values["difficulty"],
               "TEACHD_SUBJECT": a.subject_id, "TEACHD_PARAMS": values["params"], "TEACHD_APPLIES": values["applies"],
               "TEACHD_DECISION": values["decision"], "TEACHD_ASSIGNMENT": a.text(True)}
        try:
            done = subprocess.run(argv, check=False, env=env, timeout=self.timeout_s, capture_output=True,
                                  text=True)
        except subprocess.TimeoutExpired:
            log.error("level command %s ran past %.0f s for %s and was stopped", argv[0], self.timeout_s,
                      a.subject_id)
            return
        except OSError as exc:
            log.error("level command %s could not run: %s (check the path and that it is executable)",
                      argv[0], exc)
            return
        if done.returncode != 0:
            log.error("level command %s exited %d for %s: %s", argv[0], done.returncode, a.subject_id,
                      (done.stderr or done.stdout).strip()[-500:])

    def __repr__(self) -> str:
        return f"command {shlex.join(self.argv)}"


def _fill(arg: str, values: dict[str, str]) -> str:
    for name, value in values.items():
        arg = arg.replace("{" + name + "}", value)
    return arg
