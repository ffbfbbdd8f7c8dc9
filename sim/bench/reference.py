"""The reference code's re-run numbers (spec section 7.3) and the agreement check against them.

The reference reports ``len(traj)``: interactions + 1 for its Adaptive,
Incremental, Matiisen, Random and Final runners, interactions for Beta and
Particle. ``OFFSET`` converts to our count (interactions). A capped reference
cell ("1001 (10/10 cap)") is stored with its capped count.

Agreement, as issue 2 states it: our mean is within 25% of the reference mean
or within two standard errors of the difference of the two means
(``sqrt(sd_ours^2 / n + sd_ref^2 / n)``), whichever is larger; and the cells
where the reference fails every run (``MUST_CAP``: Incremental at N = 10,
eps = -2; Final at N = 10, eps <= 0) fail every run here too. Capped counts of
every cell are shown beside the means.
"""

from __future__ import annotations

import math

import numpy as np

EPS = (-2, -1, 0, 1, 2)
MUST_CAP = {("incremental", 10, -2), ("final", 10, -2), ("final", 10, -1), ("final", 10, 0)}

# teacher -> N -> [(mean, sd, capped runs of 10)] for eps = -2..2. Spec 7.3.
REFERENCE: dict[str, dict[int, list[tuple[float, float, int]]]] = {
    "adaptive": {
        3: [(44, 12, 0), (22, 3, 0), (12, 2, 0), (8, 2, 0), (6, 1, 0)],
        5: [(86, 15, 0), (41, 6, 0), (24, 3, 0), (15, 2, 0), (10, 1, 0)],
        10: [(215, 38, 0), (93, 6, 0), (53, 4, 0), (36, 4, 0), (25, 3, 0)],
    },
    "incremental": {
        3: [(58, 49, 0), (20, 3, 0), (13, 1, 0), (11, 2, 0), (8, 1, 0)],
        5: [(181, 153, 1), (40, 3, 0), (24, 3, 0), (17, 2, 0), (12, 1, 0)],
        10: [(1001, 0, 10), (236, 294, 1), (62, 8, 0), (40, 5, 0), (27, 3, 0)],
    },
    "incremental-beta": {
        3: [(63, 79, 1), (19, 3, 0), (14, 2, 0), (12, 1, 0), (11, 1, 0)],
        5: [(362, 171, 5), (39, 7, 0), (26, 3, 0), (22, 1, 0), (21, 1, 0)],
        10: [(1000, 0, 10), (100, 11, 0), (58, 3, 0), (48, 2, 0), (47, 1, 0)],
    },
    "random": {
        3: [(65, 14, 0), (24, 4, 0), (13, 3, 0), (10, 4, 0), (6, 1, 0)],
        5: [(250, 107, 0), (78, 24, 0), (33, 9, 0), (20, 9, 0), (14, 4, 0)],
        10: [(1001, 0, 10), (457, 171, 0), (124, 24, 0), (55, 15, 0), (33, 6, 0)],
    },
    "final": {
        3: [(286, 29, 8), (60, 19, 0), (18, 4, 0), (9, 1, 0), (6, 1, 0)],
        5: [(501, 0, 10), (495, 18, 9), (71, 11, 0), (23, 5, 0), (13, 1, 0)],
        10: [(1001, 0, 10), (1001, 0, 10), (1001, 0, 10), (124, 18, 0), (44, 2, 0)],
    },
}
# Continuous K-step table of spec 7.3 (dx = 0.01, K = 100, initial step 100). Its runners start
# their trajectory with the initial level, as run_adp does, so len(traj) = interactions + 1 [infer].
REFERENCE["adaptive-cont"] = {
    3: [(35, 8, 0), (18, 5, 0), (12, 2, 0), (8, 1, 0), (6, 1, 0)],
    5: [(65, 25, 0), (37, 8, 0), (23, 3, 0), (13, 2, 0), (10, 1, 0)],
    10: [(155, 52, 0), (86, 13, 0), (52, 12, 0), (33, 4, 0), (25, 3, 0)],
}
REFERENCE["incremental-cont"] = {
    3: [(49, 56, 0), (19, 3, 0), (13, 1, 0), (10, 1, 0), (8, 1, 0)],
    5: [(163, 176, 2), (41, 37, 0), (22, 2, 0), (17, 2, 0), (13, 3, 0)],
    10: [(630, 390, 5), (82, 16, 0), (50, 5, 0), (35, 3, 0), (24, 2, 0)],
}
OFFSET = {"adaptive": 1, "incremental": 1, "random": 1, "final": 1, "incremental-beta": 0,
          "adaptive-cont": 1, "incremental-cont": 1}


def compare(results: list[dict]) -> tuple[str, bool]:
    """A markdown table of ours vs the reference per cell, and whether every compared cell agrees."""
    lines = ["| teacher | N | ε | ours | reference (as interactions) | tolerance | agrees |",
             "|---|---|---|---|---|---|---|"]
    all_ok = True
    for r in results:
        ref = REFERENCE.get(r["teacher"], {}).get(r["N"])
        if ref is None or r["eps"] not in EPS:
            continue
        m_ref, sd_ref, cap_ref = ref[EPS.index(int(r["eps"]))]
        m_ref -= OFFSET[r["teacher"]]
        x = np.asarray(r["interactions"], dtype=float)
        n = len(x)
        cap_ours = int(np.sum(r["capped"]))
        se = math.sqrt(x.var(ddof=1) / n + sd_ref**2 / n) if n > 1 else 0.0
        tol = max(0.25 * m_ref, 2 * se)
        must_cap = (r["teacher"], r["N"], int(r["eps"])) in MUST_CAP
        ok = abs(x.mean() - m_ref) <= tol and (cap_ours == n or not must_cap)
        all_ok &= ok
        lines.append(f"| {r['teacher']} | {r['N']} | {r['eps']:g} | {x.mean():.1f} ({cap_ours}/{n} cap) | "
                     f"{m_ref:.0f}±{sd_ref:.0f} ({cap_ref}/10 cap) | ±{tol:.1f} | "
                     f"{'yes' if ok else '**no**'} |")
    return "\n".join(lines), all_ok
