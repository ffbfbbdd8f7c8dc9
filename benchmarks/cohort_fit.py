"""The CPU cost of fitting a cohort's prior (``server.service.fitting.fit``) and of summarising it, by cohort size.

    python -m benchmarks.cohort_fit    # 5, 20, 100 finished students of default POMCP (1000 particles each)

The students are fresh (their belief is the flat prior's draw): the fit's cost depends on the particle count,
not on what the particles say. Process CPU time, so a loaded machine inflates it less than wall time would.
"""

from __future__ import annotations

import json
import time

from server.service import fitting
from server.store import FinishedStudent
from server.teaching.engine import Engine, StudentConfig, resolve_config


def students(n: int) -> list[FinishedStudent]:
    out = []
    for i in range(n):
        cfg = resolve_config(StudentConfig.model_validate({"curriculum": {"kind": "discrete", "levels": 5},
                                                           "teacher": {"name": "pomcp"}, "seed": i}))
        _, state = Engine(cfg).start()
        out.append(FinishedStudent(f"s{i}", cfg.model_dump(mode="json"), json.dumps(state)))
    return out


def main() -> None:
    fitting.fit(students(2))  # warm-up: imports and numba's compilation are not the fit's cost
    for n in (5, 20, 100):
        cohort = students(n)
        t0 = time.process_time()
        fit = fitting.fit(cohort)
        t1 = time.process_time()
        fitting.summary(fit.prior, fitting.belief_of(cohort[0].config).prior_bounds())
        t2 = time.process_time()
        particles = cohort[0].config["teacher"]["params"]["particles"]
        print(f"{n:4d} students x {particles} particles: fit {1000 * (t1 - t0):6.0f} ms CPU, "
              f"summary {1000 * (t2 - t1):4.1f} ms CPU")


if __name__ == "__main__":
    main()
