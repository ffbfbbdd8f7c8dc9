"""Plots of students stored in the daemon: level over time with the success estimate; steps to proficiency.

``fetch(client, student_id) -> History`` reads a student's config and every
decision over HTTP (``clients.http.TeachdClient``: ``GET /v1/students/{id}``
and ``.../decisions``, page by page). ``trajectories(histories, path)`` draws one panel per student, as
thesis Figures 3.3 and 3.6 do: the assigned level as a step line (red, left
axis) and the teacher's success estimate on the assigned level (orange, right
axis, when the teacher reports one), against trials; a dashed line where the
student became proficient. Simulated students may add their true success
probability (dotted grey), which only a simulator knows.

``proficiency(rows, path)``: bars of steps to proficiency per teacher, grouped
(by eps in the demo; mean, with each run as a dot). In the demo, proficiency is the
benchmark's (thesis Figure 3.7): on level N with true log s_N > -0.05,
counted in interactions (blocks of 3 trials). For a stored student, whose
true state nobody knows, it is the teacher's own judgement: the trials until
the first decision that graduated it.

Matplotlib is imported lazily, with the Agg backend (no display needed).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from clients.http import Decision, Student, TeachdClient

log = logging.getLogger(__name__)

MAX_PANELS = 24


@dataclass
class History:
    """One stored student: its config and decisions (oldest first)."""

    student: Student
    decisions: list[Decision]
    # (trial_count, true success), simulators only
    truth: list[tuple[int, float]] = field(default_factory=list)
    proficient_at: int | None = None  # trial count at proficiency, if known from outside (simulators)
    title: str | None = None  # panel title instead of "<id>: <teacher>, eps"
    unfinished: str = "not yet proficient"  # said of a student with no proficiency mark

    @property
    def student_id(self) -> str:
        return self.student.student_id

    @property
    def levels(self) -> int:
        c = self.student.curriculum
        if c.get("kind", "discrete") == "discrete":
            return int(c["levels"])
        return round((c["high"] - c["low"]) / c["resolution"])

    @property
    def graduated_at(self) -> int | None:
        """Trials in the transcript when the teacher first graduated the student."""
        return next((d.trial_count for d in self.decisions if d.graduated), None)

    @property
    def eps(self) -> float | None:
        eps = (self.student.metadata or {}).get("eps")
        return float(eps) if isinstance(eps, (int, float)) else None

    def label(self) -> str:
        return self.student.teacher["name"] + (f", ε = {self.eps:g}" if self.eps is not None else "")


def fetch(client: TeachdClient, student_id: str) -> History:
    """The student and all its decisions."""
    return History(student=client.get_student(student_id), decisions=list(client.iter_decisions(student_id)))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_trajectory(ax, h: History, per: str = "trials") -> None:
    """One student's panel on ``ax`` (module docstring).

    ``per``: x in trials, or in blocks of 3 (interactions).
    """
    scale = 3.0 if per == "interactions" else 1.0
    xs = [d.trial_count / scale for d in h.decisions]
    levels = [d.level for d in h.decisions]
    end = max(xs[-1] if xs else 0, h.student.trial_count / scale)
    ax.step([*xs, end], levels + levels[-1:], where="post", color="tab:red", lw=1.3, label="level")
    ax.set_ylim(0.5, h.levels + 0.5)
    ax.set_yticks(range(1, h.levels + 1))
    ax.set_ylabel("level", fontsize=8)
    est = [(d.trial_count / scale, d.estimate["success"]) for d in h.decisions
           if isinstance((d.estimate or {}).get("success"), (int, float))]
    ax2 = ax.twinx()
    if est:
        ax2.plot([x for x, _ in est], [y for _, y in est], color="tab:orange", lw=0.9, alpha=0.9,
                 label="estimate")
    if h.truth:
        ax2.plot([x / scale for x, _ in h.truth], [y for _, y in h.truth], color="0.4", lw=0.8, ls=":",
                 label="true success")
    ax2.set_ylim(0, 1.02)
    ax2.set_ylabel("success", fontsize=8)
    ax2.tick_params(labelsize=7)
    ax.tick_params(labelsize=7)
    done = h.proficient_at if h.proficient_at is not None else h.graduated_at
    how = "trained" if h.proficient_at is not None else "graduated"
    if done is not None:
        ax.axvline(done / scale, color="k", ls="--", lw=0.8)
    title = h.title or f"{h.student_id}: {h.label()}"
    title += f": {how} at {done / scale:.0f}" if done is not None else f": {h.unfinished}"
    ax.set_title(title, fontsize=8)


def trajectories(histories: list[History], path: str | Path, per: str = "trials", cols: int = 3) -> Path:
    """One panel per student (at most ``MAX_PANELS``); writes a PNG and returns its path."""
    plt = _pyplot()
    shown = histories[:MAX_PANELS]
    if len(histories) > MAX_PANELS:
        log.warning("drawing the first %d of %d students", MAX_PANELS, len(histories))
    cols = max(1, min(cols, len(shown)))
    rows = (len(shown) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 2.4 * rows), squeeze=False)
    for ax, h in zip(axes.flat, shown, strict=False):  # the grid may have spare panels
        draw_trajectory(ax, h, per)
    for ax in list(axes.flat)[len(shown):]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel(per, fontsize=8)
    fig.tight_layout()
    return _save(fig, plt, path)


def draw_proficiency(ax, rows: list[dict[str, Any]], unit: str) -> None:
    """Grouped bars on ``ax``: ``rows`` are {teacher, group (a label: "ε = 1"), steps, capped, optional label
    (the legend's name of the teacher)}, in order."""
    import numpy as np

    teachers = list(dict.fromkeys(r["teacher"] for r in rows))
    groups = list(dict.fromkeys(r["group"] for r in rows))
    width = 0.8 / max(1, len(teachers))
    for i, t in enumerate(teachers):
        for j, g in enumerate(groups):
            steps = [r["steps"] for r in rows if r["teacher"] == t and r["group"] == g]
            if not steps:
                continue
            x = j + (i - (len(teachers) - 1) / 2) * width
            label = next((r.get("label", t) for r in rows if r["teacher"] == t), t)
            ax.bar(x, np.mean(steps), width * 0.9, color=f"C{i}", label=label if j == 0 else None)
            ax.scatter([x] * len(steps), steps, s=8, color="k", zorder=3)
    ax.set_xticks(range(len(groups)), groups)
    ax.set_ylabel(f"{unit} to proficiency", fontsize=9)
    ax.legend(fontsize=8)
    if any(r.get("capped") for r in rows):
        ax.set_title("runs not proficient within the budget count the budget", fontsize=8)


def proficiency(rows: list[dict[str, Any]], path: str | Path, unit: str = "interactions") -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    draw_proficiency(ax, rows, unit)
    fig.tight_layout()
    return _save(fig, plt, path)


def _save(fig, plt, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
