"""A simulated animal for the rig client's demos and tests (issue 5).

The thesis learner (thesis 3.1) with what real subjects add:

* **lapses**: on a fraction of trials the animal responds at random, unrelated
  to what it knows (outcome drawn with ``lapse_success``), and learns nothing;
* **omissions**: on a fraction of trials it does not respond at all;
* **daily sessions** of a set number of trials;
* **forgetting** between sessions: every learned value shrinks by a factor.

It writes one record per trial the way lab rigs record them (field names of
``spec/user-expectations.md`` 3.1: ``subject_id``, ``session_id``,
``trial_index`` restarting each session, ``outcome``, ``start_time``,
``stop_time``, the ``level`` delivered, ``response_time``, a ``stimulus`` dict,
``rig_id``) and takes its next level from whatever the rig software says, e.g.
a file the rig client writes. Its randomness is a function of (seed, session,
trial), so a rerun is the same animal.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from server.teaching import learner_model as lm
from server.teaching import rng

STREAM_ANIMAL = 11


@dataclass
class SimulatedAnimal:
    subject_id: str
    eps: float
    n_levels: int
    seed: int = 0
    lapse_rate: float = 0.05
    lapse_success: float = 0.5
    omission_rate: float = 0.02
    trials_per_session: int = 120
    forgetting: float = 0.05
    rig_id: str = "rig-sim-1"
    first_day: datetime = field(default_factory=lambda: datetime(2026, 1, 5, 9, 0, tzinfo=UTC))
    session: int = 0
    trial_index: int = 0
    q: np.ndarray = field(init=False)

    def __post_init__(self):
        self.q = np.zeros((1, self.n_levels))
        self._eps = np.full((1, self.n_levels), float(self.eps))

    @property
    def session_id(self) -> str:
        return f"{self.subject_id}-{(self.first_day + timedelta(days=self.session)).date().isoformat()}"

    def true_success(self, level: int) -> float:
        return float(lm.success_prob(self.q, self._eps, np.array([level]))[0])

    def trial(self, level: int) -> dict:
        """Run one trial at ``level`` and return its record; moves to the next session when one is full."""
        level = int(min(max(level, 1), self.n_levels))
        k = rng.key(self.seed, STREAM_ANIMAL, self.session, self.trial_index)
        u_kind, u_lapse, u_rt = rng.uniform(k, (3,))
        if u_kind < self.omission_rate:
            outcome, rt = "omission", None
        elif u_kind < self.omission_rate + self.lapse_rate:
            outcome, rt = ("success" if u_lapse < self.lapse_success else "failure"), 0.2 + 0.3 * u_rt
        else:
            u = rng.uniform(rng.key(k, 1), (self.n_levels,))[None, :]
            ok, self.q = lm.run_episode(self.q, self._eps, np.array([level]), u)
            outcome, rt = ("success" if ok[0] else "failure"), 0.3 + 0.1 * level * u_rt
        start = (self.first_day + timedelta(days=self.session, seconds=20 * self.trial_index))
        record = {
            "subject_id": self.subject_id, "session_id": self.session_id, "trial_index": self.trial_index,
            "outcome": outcome, "start_time": start.isoformat(),
            "stop_time": (start + timedelta(seconds=(rt or 5.0) + 1.0)).isoformat(),
            "level": level, "response_time": None if rt is None else round(rt, 4),
            "stimulus": {"sequence_length": level}, "rig_id": self.rig_id,
        }
        self.trial_index += 1
        if self.trial_index >= self.trials_per_session:
            self.end_session()
        return record

    def end_session(self) -> None:
        """Overnight: learned values decay toward zero."""
        self.q *= 1.0 - self.forgetting
        self.session += 1
        self.trial_index = 0


def read_level(path: Path, default: int) -> int:
    """The last level the rig software was told, from a file holding one integer (or ``default``)."""
    try:
        text = path.read_text().strip().splitlines()
        return int(json.loads(text[-1])["level"]) if text and text[-1].startswith("{") else int(text[-1])
    except (FileNotFoundError, IndexError, ValueError, KeyError):
        return default


def _run(args) -> int:
    animal = SimulatedAnimal(args.subject, args.eps, args.levels, seed=args.seed,
                             trials_per_session=args.trials_per_session, lapse_rate=args.lapse_rate,
                             omission_rate=args.omission_rate, forgetting=args.forgetting)
    out = Path(args.out)
    level_file = Path(args.level_file) if args.level_file else None
    with out.open("a") as f:
        for _ in range(args.trials):
            level = read_level(level_file, 1) if level_file else 1
            f.write(json.dumps(animal.trial(level)) + "\n")
            f.flush()
            if args.delay:
                time.sleep(args.delay)
    return 0


def register(sub) -> None:
    p = sub.add_parser("animal", help="simulate a lab animal writing trial records as a rig would")
    p.add_argument("--subject", default="mouse-1")
    p.add_argument("--eps", type=float, default=-1.0, help="the animal's innate bias")
    p.add_argument("--levels", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trials", type=int, default=300, help="trials to run in all")
    p.add_argument("--trials-per-session", type=int, default=120)
    p.add_argument("--lapse-rate", type=float, default=0.05)
    p.add_argument("--omission-rate", type=float, default=0.02)
    p.add_argument("--forgetting", type=float, default=0.05)
    p.add_argument("--out", required=True, help="JSON-lines file to append trial records to")
    p.add_argument("--level-file", help="file the rig client writes the next level to")
    p.add_argument("--delay", type=float, default=0.0, help="seconds between trials")
    p.set_defaults(func=_run)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="teachd-animal")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["animal", *(argv or [])])
    return args.func(args)
