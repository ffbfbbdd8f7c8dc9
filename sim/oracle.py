"""The oracle teacher: POMCP over the simulated student's true hidden state (simulation only).

The lower bound every transcript-only teacher is measured against (issue 3;
thesis A.5 calls POMCP "the lower bound that all other teachers approach").
It is the POMCP teacher (``server.teaching.teachers.pomcp``, thesis 3.4) with
the same search and budget, but before every decision its belief is replaced
by one exact particle: the student's true ``q_r``, ``eps`` (per level) and
learning rate. The bench loop (``sim.bench.sequence.run_teacher``) supplies
them through ``observe_students`` because the teacher sets
``needs_student_state``.

Departures from POMCP's defaults: one particle, and no root eps jitter
(``eps_jitter = 0``), because the jitter stands for uncertainty the oracle
does not have. Heterogeneous students (one eps per level) are represented
exactly: the particle's eps is the first level's and ``eps_offset`` carries
the per-level differences. Driven without the true state (e.g. through the
JSON ``step``), it still decides: its one particle is propagated through each
block conditioned on the observed outcomes, as POMCP's belief update does.

This module lives in ``sim`` because the daemon never sees a student's true
state; importing it registers the teacher under the name ``oracle``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field

from server.teaching.state import BatchState
from server.teaching.teachers import register
from server.teaching.teachers.pomcp import PomcpConfig, PomcpTeacher


class OracleConfig(PomcpConfig):
    particles: int = Field(1, ge=1, le=1, description="the belief is one exact particle: the true student")
    eps_jitter: float = Field(0.0, ge=0.0, le=5.0,
                              description="sd of the root eps jitter; 0 because the oracle knows eps")


class OracleTeacher(PomcpTeacher):
    name = "oracle"
    Config = OracleConfig
    needs_student_state: ClassVar[bool] = True
    simulation_only: ClassVar[bool] = True

    def _init(self, n_levels, seeds):
        state = super()._init(n_levels, seeds)
        b, _, n_max = state["q"].shape
        state["eps_offset"] = np.zeros((b, n_max), dtype=np.float32)
        state["truth"] = np.zeros(b, dtype=bool)
        return state

    def observe_students(self, state: BatchState, q, eps, lr) -> BatchState:
        """The state with its belief set to the students' true (q_r, eps, lr).

        Arrays have a leading batch axis: ``q`` and ``eps`` are ``(B, L)`` (``eps`` may be ``(B,)``);
        ``lr`` is a scalar or ``(B,)``.
        """
        new = dict(state)
        b, m, n_max = state["q"].shape
        q = np.asarray(q, dtype=np.float64)
        eps = np.asarray(eps, dtype=np.float64)
        if eps.ndim == 1:
            eps = np.repeat(eps[:, None], q.shape[1], axis=1)
        width = min(n_max, q.shape[1])
        true_q = np.zeros((b, m, n_max), dtype=np.float32)
        true_q[:, :, :width] = q[:, None, :width]
        offset = np.zeros((b, n_max), dtype=np.float32)
        offset[:, :width] = eps[:, :width] - eps[:, :1]
        new["q"] = true_q
        new["eps"] = np.repeat(eps[:, :1], m, axis=1).astype(np.float32)
        lr_column = np.asarray(lr, dtype=np.float64).reshape(-1, 1)
        new["lr"] = np.broadcast_to(lr_column, (b, m)).astype(np.float32)
        new["eps_offset"] = offset
        new["truth"] = np.ones(b, dtype=bool)
        return new

    def _eps_offset(self, state, i):
        return state["eps_offset"][i][None, :].astype(np.float64)  # its one particle's

    def _update_belief(self, state, i, level, row, key):
        if state["truth"][i]:
            return {k: state[k][i] for k in self._belief_fields()}, 1.0, 0
        return super()._update_belief(state, i, level, row, key)

    def _step(self, state, est, outcomes):
        next_level, estimate, fields = super()._step(state, est, outcomes)
        fields["truth"] = np.zeros(len(next_level), dtype=bool)  # the next block needs a fresh observation
        return next_level, estimate, fields


register(OracleTeacher)
