"""``teachd bench zoo --clients``: the zoo's students behind asynchronous clients (issue 28), with baselines.

Every asynchronous point (``sim.zoo.clients``) runs twice, its trials tagged
with their assignment's seq and untagged, beside the lockstep baseline it is
measured against (the student's own ``decide_every``; ``decide_every`` B for
batches of B). Every run of a (teacher, family point) has the family's seed
for its repeat whatever the client, so the points and their baselines teach
the same students (common random numbers) and their ratios are paired.

Per point and teacher the table gives trials to proficiency (mean ± SE over
the repeats), the share of outcomes kept as evidence (verdict not
``off_level``, among trials whose outcome counts; pooled over the repeats),
the untagged client's, and the ratios to the baseline and to the untagged
client (± SE by the delta method over the paired repeats). ``targets``
checks them against issue 28's: latency ≤ 1.05× lockstep (geometric mean
over its points, and the worst point), batches ≤ 1.10× lockstep at
``decide_every`` B, offline ≤ 0.85× the untagged client, and at least 99% of
outcomes kept at every tagged point.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from server.teaching.teachers import make_teacher

from .clients import LOCKSTEP, client, client_engine, drive
from .families import family
from .run import _COST, CAP_PER_LEVEL, LEVELS, execute, needs_student_state, plan

DEFAULT_CLIENTS = ("latency", "batched", "offline", "pending")
DEFAULT_TEACHERS = ("adaptive", "pomcp-robust")
DEFAULT_FAMILIES = ("thesis",)
DEFAULT_REPEATS = 20  # a few minutes for the default teachers and clients at N = 5 (docs/zoo.md, "Cost")
KEPT_TARGET = 0.99
TARGETS = {"latency": 1.05, "batched": 1.10, "offline": 0.85}


@dataclass(frozen=True)
class ClientRun:
    teacher: str
    family: str
    params: dict[str, Any]
    client: str
    client_params: dict[str, Any]
    repeat: int
    levels: int = LEVELS
    cap: int = LEVELS * CAP_PER_LEVEL
    base_seed: int = 0
    teacher_params: dict[str, Any] | None = None


def run_client(run: ClientRun) -> tuple[int, bool, int, int, float]:
    """``(trials, capped, kept, counted, cpu_s)`` for one run."""
    c0 = time.process_time()
    fam = family(run.family)
    seed = fam.seed(run.repeat, run.base_seed)
    student = fam.make(run.levels, seed, run.params)
    engine = client_engine(run.teacher, run.levels, student, seed, run.client, run.client_params,
                           run.teacher_params)
    d = drive(engine, student, run.cap, run.client, run.client_params, oracle=needs_student_state(run.teacher))
    return d.trials, d.capped, d.kept, d.counted, time.process_time() - c0


def client_cells(teachers, clients: list[tuple[str, list[dict]]], families, points: str = "default",
                 overrides: dict | None = None, levels: int = LEVELS) -> list[tuple[str, str, dict, str, dict]]:
    """(teacher, family, params, client, client params) in table order: per (teacher, family point), the lockstep
    baseline at the student's ``decide_every``, then each client point tagged and untagged, and the lockstep
    client at the point's cadence (``Client.cadence``)."""
    cells: list[tuple[str, str, dict, str, dict]] = []

    def add(cell):
        if cell not in cells:
            cells.append(cell)
    for teacher, fam, params in plan(teachers, families, points, overrides, oracle="all"):
        de = student_decide_every(fam, params, levels)
        add((teacher, fam, params, LOCKSTEP.name, LOCKSTEP.params(decide_every=de, tagged=False)))
        for name, pts in clients:
            pattern = client(name)
            for p in pts:
                if name == LOCKSTEP.name:
                    add((teacher, fam, params, name, pattern.params(**{**p, "tagged": False})))
                    continue
                add((teacher, fam, params, name, pattern.params(**{**p, "tagged": True})))
                add((teacher, fam, params, name, pattern.params(**{**p, "tagged": False})))
                cadence = pattern.cadence(pattern.params(**p), de)
                if cadence is not None:
                    add((teacher, fam, params, LOCKSTEP.name, LOCKSTEP.params(decide_every=cadence, tagged=False)))
    return cells


def student_decide_every(fam: str, params: dict, levels: int = LEVELS) -> int:
    return family(fam).make(levels, 0, params).decide_every


def run_clients(teachers, clients: list[tuple[str, list[dict]]], families, repeats: int, points: str = "default",
                levels: int = LEVELS, cap: int | None = None, base_seed: int = 0,
                teacher_params: dict[str, dict] | None = None, overrides: dict | None = None, workers: int = 2,
                progress: bool = True) -> dict:
    """Every cell of ``client_cells`` at every repeat; ``{"wall_s", "cpu_s", "config", "results"}``, a result per
    cell: its keys, and per repeat ``trials``, ``capped``, ``kept``, ``counted``."""
    for t in teachers:
        make_teacher(t, (teacher_params or {}).get(t))
    t0 = time.perf_counter()
    cap = cap or levels * CAP_PER_LEVEL
    cells = client_cells(teachers, clients, families, points, overrides, levels)
    runs = [ClientRun(t, f, p, c, cp, r, levels, cap, base_seed, (teacher_params or {}).get(t))
            for t, f, p, c, cp in cells for r in range(repeats)]
    out = execute(run_client, runs, [_COST.get(r.teacher, 1.0) for r in runs], workers, progress)
    results = []
    for i, (t, f, p, c, cp) in enumerate(cells):
        rows = out[i * repeats:(i + 1) * repeats]
        results.append({"teacher": t, "family": f, "params": p, "decide_every": student_decide_every(f, p, levels),
                        "client": c, "client_params": cp,
                        "trials": [r[0] for r in rows], "capped": [r[1] for r in rows],
                        "kept": [r[2] for r in rows], "counted": [r[3] for r in rows]})
    config = {"teachers": list(teachers), "clients": [[n, pts] for n, pts in clients], "families": list(families),
              "repeats": repeats, "points": points, "levels": levels, "cap": cap, "base_seed": base_seed,
              "teacher_params": teacher_params or {}, "overrides": overrides or {}, "workers": workers}
    return {"wall_s": time.perf_counter() - t0, "cpu_s": sum(r[4] for r in out), "config": config,
            "results": results}


# -- the report ---------------------------------------------------------------------------------------------
def _key(r: dict) -> tuple:
    return r["teacher"], r["family"], json.dumps(r["params"], sort_keys=True)


def _mean_se(x) -> str:
    x = np.asarray(x, float)
    se = x.std(ddof=1) / math.sqrt(len(x)) if len(x) > 1 else 0.0
    return f"{x.mean():.0f} ± {se:.0f}"


def log_ratio(pairs: list[tuple[Any, Any]]) -> tuple[float, float]:
    """``mean_j log(mean(num_j) / mean(den_j))`` over ``pairs`` of (num, den) trial counts, and its SE by the delta
    method over the paired repeats (the same seeds in every column; a column given twice, as a shared
    denominator, is one column): the log of a geometric mean of ratios, or of one ratio."""
    columns: list = []
    index: dict[int, int] = {}

    def col(x) -> int:
        if id(x) not in index:
            index[id(x)] = len(columns)
            columns.append(np.asarray(x, float))
        return index[id(x)]
    ij = [(col(num), col(den)) for num, den in pairs]
    m = np.column_stack(columns)
    means = m.mean(axis=0)
    value = float(np.mean([np.log(means[i]) - np.log(means[j]) for i, j in ij]))
    if len(m) < 2:
        return value, 0.0
    grad = np.zeros(len(columns))
    for i, j in ij:
        grad[i] += 1.0 / (len(ij) * means[i])
        grad[j] -= 1.0 / (len(ij) * means[j])
    cov = np.atleast_2d(np.cov(m, rowvar=False))
    return value, float(math.sqrt(max(grad @ cov @ grad, 0.0) / len(m)))


def _ratio(num: list, den) -> tuple[float, float]:
    """The geometric mean of ``mean(x) / mean(den)`` over ``x`` in ``num`` (one ratio for one), ± its SE."""
    return _geomean([(x, den) for x in num])


def _geomean(pairs) -> tuple[float, float]:
    v, se = log_ratio(pairs)
    return math.exp(v), math.exp(v) * se


def _fmt(r: tuple[float, float]) -> str:
    return f"{r[0]:.2f} ± {r[1]:.2f}"


def _share(r: dict) -> float:
    return sum(r["kept"]) / max(sum(r["counted"]), 1)


def _label(params: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in params.items() if k != "tagged" and v is not None) or "default"


def _points(results: list[dict]) -> dict[tuple, dict[str, Any]]:
    """Per (teacher, family point): the student's ``decide_every``, the lockstep runs by theirs, and per client point
    its tagged and untagged runs."""
    out: dict[tuple, dict[str, Any]] = {}
    for r in results:
        entry = out.setdefault(_key(r), {"decide_every": r["decide_every"], "lockstep": {}, "points": {}})
        cp = dict(r["client_params"])
        tagged = cp.pop("tagged")
        if r["client"] == LOCKSTEP.name:
            entry["lockstep"][cp["decide_every"] or r["decide_every"]] = r
        else:
            entry["points"].setdefault((r["client"], json.dumps(cp, sort_keys=True)), {})[tagged] = r
    return out


def _family_label(fam: str, params: str) -> str:
    diff = {k: v for k, v in json.loads(params).items() if family(fam).defaults.get(k) != v}
    return fam + (" " + _label(diff) if diff else "")


def _ratio_cell(num: dict | None, den: dict | None) -> str:
    return _fmt(_ratio([num["trials"]], den["trials"])) if num and den else "—"


def table(results: list[dict]) -> str:
    """Markdown: a row per (family point, teacher, client point); the lockstep runs first."""
    head = ["| family | teacher | client | point | trials | kept | untagged | untagged kept | ÷ lockstep "
            "| ÷ lockstep at cadence | ÷ untagged |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = []
    for (teacher, fam, params), entry in _points(results).items():
        label = _family_label(fam, params)
        for de, r in sorted(entry["lockstep"].items()):
            rows.append(f"| {label} | {teacher} | lockstep | decide_every={de} | {_mean_se(r['trials'])} "
                        f"| {_share(r):.1%} | | | | | |")
        base = entry["lockstep"].get(entry["decide_every"])
        for (name, cp), runs in entry["points"].items():
            cpd = json.loads(cp)
            tagged, untagged = runs.get(True), runs.get(False)
            cadence = client(name).cadence(client(name).params(**cpd), entry["decide_every"])
            at_cadence = entry["lockstep"].get(cadence)
            cells = [_mean_se(tagged["trials"]), f"{_share(tagged):.1%}"] if tagged else ["—", "—"]
            cells += [_mean_se(untagged["trials"]), f"{_share(untagged):.1%}"] if untagged else ["—", "—"]
            cells += [_ratio_cell(tagged, base),
                      (_ratio_cell(tagged, at_cadence) + f" (de={cadence})") if at_cadence else "—",
                      _ratio_cell(tagged, untagged)]
            rows.append(f"| {label} | {teacher} | {name} | {_label(cpd)} | " + " | ".join(cells) + " |")
    return "\n".join(head + rows)


def targets(results: list[dict]) -> str:
    """Per (family point, teacher): each pattern against issue 28's target (latency: the geometric mean over its
    points and the worst point, ÷ lockstep; batches: the worst, ÷ lockstep at decide_every B; offline: the worst,
    ÷ untagged; pending: no target, ÷ lockstep), and the least share kept."""
    lines = []
    for (teacher, fam, params), entry in _points(results).items():
        base = entry["lockstep"].get(entry["decide_every"])
        parts = []
        kept = []
        for name in dict.fromkeys(n for n, _ in entry["points"]):
            pts = [(json.loads(cp), runs) for (n, cp), runs in entry["points"].items() if n == name and True in runs]
            kept += [(_share(runs[True]), f"{name} {_label(cpd)}") for cpd, runs in pts]
            if name == "batched":
                den, pairs = "lockstep at decide_every B", [
                    (_label(cpd), runs[True], entry["lockstep"].get(cpd["batch"])) for cpd, runs in pts]
            elif name == "offline":
                den, pairs = "untagged", [(_label(cpd), runs[True], runs.get(False)) for cpd, runs in pts]
            else:
                den, pairs = "lockstep", [(_label(cpd), runs[True], base) for cpd, runs in pts]
            pairs = [p for p in pairs if p[2] is not None]
            if not pairs:
                continue
            ratios = [(lab, _ratio([t["trials"]], b["trials"])) for lab, t, b in pairs]
            worst_label, worst = max(ratios, key=lambda x: x[1][0])
            text = f"worst {worst_label} {_fmt(worst)}×"
            gm = None
            if name in ("latency", "pending"):
                gm = _ratio([t["trials"] for _, t, _ in pairs], base["trials"])
                text = f"geomean {_fmt(gm)}×, " + text
            target = TARGETS.get(name)
            if target is not None:
                met = worst[0] <= target and (gm is None or gm[0] <= target)
                text += f" (target ≤ {target:.2f}: {'met' if met else 'missed'})"
            parts.append(f"{name} ÷ {den}: {text}")
            if name in ("latency", "pending"):
                parts.append(f"{name} ÷ lockstep at cadence: {_cadence(entry, name, pts)}")
        if kept:
            low = min(kept)
            parts.append(f"least kept {low[0]:.1%} ({low[1]}; target ≥ {KEPT_TARGET:.0%}: "
                         f"{'met' if low[0] >= KEPT_TARGET else 'missed'})")
        lines.append(f"{_family_label(fam, params)} · {teacher}:" + "".join(f"\n  {p}" for p in parts))
    return "\n".join(lines)


def _cadence(entry: dict, name: str, pts: list[tuple[dict, dict]]) -> str:
    """The geometric mean over the points of the tagged client ÷ lockstep at its cadence, and the worst point."""
    pattern = client(name)
    pairs = [(_label(cpd), runs[True], entry["lockstep"].get(pattern.cadence(pattern.params(**cpd),
                                                                            entry["decide_every"])))
             for cpd, runs in pts]
    pairs = [p for p in pairs if p[2] is not None]
    if not pairs:
        return "—"
    gm = _geomean([(t["trials"], b["trials"]) for _, t, b in pairs])
    label, worst = max(((lab, _ratio([t["trials"]], b["trials"])) for lab, t, b in pairs), key=lambda x: x[1][0])
    return f"geomean {_fmt(gm)}×, worst {label} {_fmt(worst)}×"
