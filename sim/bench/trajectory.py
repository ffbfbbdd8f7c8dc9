"""``teachd bench trajectory``: one student's curriculum and Q-values over time (Figures 3.3, 3.4, 3.6).

Left: the level the teacher assigned (red) over the student's Q-values
``q_r + eps`` per step (shaded); right: each step's Q-value over time. The
extinction waves of an Incremental teacher and the backtracking of Adaptive
and POMCP are visible at a glance.
"""

from __future__ import annotations

import numpy as np

from server.teaching.teachers import make_teacher
from sim.cli_args import comma_list
from sim.sequence import SequenceStudents


def record(teacher_name: str, n: int, eps: float, seed: int = 0, blocks: int = 200,
           params: dict | None = None):
    """Run one student for up to ``blocks`` interactions.

    Returns (levels, q + eps per block, estimates, trained_at).
    """
    teacher = make_teacher(teacher_name, params)
    student = SequenceStudents(np.array([eps]), n, np.array([seed]))
    state = teacher.init(n, seed)
    levels, qs, estimates, trained_at = [], [], [], None
    for t in range(blocks):
        level = teacher.level(state)
        out = student.train(np.array([level]))[0]
        levels.append(level)
        qs.append((student.q[0] + student.eps[0]).copy())
        if trained_at is None and level == n and student.trained(np.array([n]))[0]:
            trained_at = t + 1
        decision, state = teacher.step(state, out.tolist())
        estimates.append(decision.estimate.get("success", np.nan))
    return np.array(levels), np.array(qs), np.array(estimates, dtype=float), trained_at


def plot(teachers: list[str], n: int, eps_values: list[float], path: str, seed: int = 0, blocks: int = 200):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = len(teachers) * len(eps_values)
    fig, axes = plt.subplots(rows, 2, figsize=(11, 2.6 * rows), squeeze=False)
    row = 0
    for name in teachers:
        for eps in eps_values:
            levels, qs, est, trained_at = record(name, n, eps, seed=seed, blocks=blocks)
            left, right = axes[row]
            left.imshow(qs.T, aspect="auto", origin="lower", cmap="Blues",
                        extent=(0, len(levels), 0.5, n + 0.5))
            left.step(np.arange(len(levels)), levels, where="post", color="red", lw=1.2, label="level")
            if trained_at:
                left.axvline(trained_at, color="k", ls="--", lw=0.8)
            left.set_ylabel("level")
            outcome = f": trained after {trained_at}" if trained_at else ": not trained"
            left.set_title(f"{name}, ε = {eps:g}" + outcome, fontsize=9)
            ax2 = left.twinx()
            ax2.plot(est, color="orange", lw=0.8, alpha=0.8)
            ax2.set_ylim(0, 1)
            ax2.set_ylabel("estimate", fontsize=8)
            for i in range(n):
                right.plot(qs[:, i], lw=0.9, label=f"q{i + 1}")
            right.set_ylabel("q_r + ε")
            row += 1
    axes[-1][0].set_xlabel("interaction")
    axes[-1][1].set_xlabel("interaction")
    axes[0][1].legend(fontsize=6, ncol=5)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def register(sub) -> None:
    p = sub.add_parser("trajectory", help="one student's levels and Q-values over time (Figures 3.3, 3.6)")
    p.add_argument("--teachers", type=comma_list(str), default=["incremental", "adaptive"])
    p.add_argument("--levels", type=int, default=10)
    p.add_argument("--eps", type=comma_list(float), default=[-2.0, 0.0, 2.0])
    p.add_argument("--blocks", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--plot", required=True, help="PNG to write")

    def run(args):
        plot(args.teachers, args.levels, args.eps, args.plot, seed=args.seed, blocks=args.blocks)
        return 0

    p.set_defaults(func=run)
