"""Students for every teacher, and transcripts that exercise every engine rule."""

from __future__ import annotations

import random

from server.teaching.teachers import PRESETS, TEACHERS

try:  # fast parameters for slow teachers (a small simulation budget), shared with the teaching suite
    from tests.teaching.conftest import FAST_PARAMS
except ImportError:  # pragma: no cover - the teaching suite is not here
    FAST_PARAMS = {}


#: A program that holds SQLite's write lock on the file argv[1] for argv[2] seconds, as another process would;
#: it prints "locked" once it holds the lock and "released" after.
HOLD_SQLITE_LOCK = """
import sqlite3, sys, time
conn = sqlite3.connect(sys.argv[1], isolation_level=None)
conn.execute("BEGIN IMMEDIATE")
print("locked", flush=True)
time.sleep(float(sys.argv[2]))
conn.execute("ROLLBACK")
print("released", flush=True)
"""


def teacher_names() -> list[str]:
    names = [*TEACHERS, *PRESETS]
    return sorted(n for n in names if not getattr(TEACHERS.get(n), "simulation_only", False))


def curriculum_kind(name: str) -> str:
    cls = TEACHERS.get(PRESETS.get(name, {}).get("teacher", name))
    return getattr(cls, "curriculum_kind", "discrete")


def student_body(name: str, levels: int = 5, **extra) -> dict:
    """A PUT body for teacher ``name`` (continuous teachers get a 0.1 grid up to ``levels``)."""
    curriculum = ({"kind": "continuous", "high": float(levels), "resolution": 0.1, "increment": 1.0}
                  if curriculum_kind(name) == "continuous" else {"kind": "discrete", "levels": levels})
    body = {"curriculum": curriculum, "teacher": {"name": name, "params": FAST_PARAMS.get(name, {})},
            "decide_every": 3, "count_omission": True, "seed": 7, "metadata": {"purpose": "test"}}
    body.update(extra)
    return body


def next_trial(rng: random.Random, prefix: str, i: int, assigned: int, n_levels: int) -> dict:
    """A trial mostly at the assigned level (success more likely at low levels), sometimes elsewhere,
    sometimes an omission or an abort: every branch of the engine's rules."""
    level = assigned if rng.random() < 0.85 else rng.randint(1, n_levels)
    r = rng.random()
    outcome = ("omission" if r < 0.05 else "abort" if r < 0.1 else
               "success" if rng.random() < max(0.2, 0.95 - 0.15 * (level - 1)) else "failure")
    return {"trial_id": f"{prefix}-{i}", "level": level, "outcome": outcome}
