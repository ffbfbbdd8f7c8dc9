"""``teachd demo`` and ``teachd plot``."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
import uuid
from pathlib import Path

from sim.cli_args import comma_list

log = logging.getLogger("teachd.demo")


def register_demo(sub) -> None:
    p = sub.add_parser("demo",
                       help="start a daemon, teach simulated students under three teachers, plot them",
                       description="Starts teachd on a temporary SQLite file (loopback), runs simulated "
                       "sequence students under Incremental, Adaptive and POMCP with several eps, shows "
                       "their progress live and writes plots (demo.png and friends) to --out.")
    p.add_argument("--out", default="teachd-demo", help="directory for the plots and demo.json")
    p.add_argument("--teachers", type=comma_list(str), default=("incremental", "adaptive", "pomcp"))
    p.add_argument("--eps", type=comma_list(float), default=(-2.0, 0.0, 2.0),
                   help="student biases, comma-separated (--eps -2,0,2)")
    p.add_argument("--levels", type=int, default=8, help="curriculum length N")
    p.add_argument("--repeats", type=int, default=2, help="students per (teacher, eps)")
    p.add_argument("--budget", type=int, default=300, help="interactions per student at most")
    p.add_argument("--pomcp-simulations", type=int, default=2000,
                   help="POMCP simulations per decision (its own default is 5000)")
    p.add_argument("--port", type=int, default=None,
                   help="the port of the daemon the demo starts (default: a free one), to watch it meanwhile")
    p.add_argument("--url", default=None, help="use this running daemon instead of starting one")
    p.add_argument("--key", default=os.environ.get("TEACHD_KEY"), help="API key for --url ($TEACHD_KEY)")
    p.set_defaults(func=demo)


def register_plot(sub) -> None:
    p = sub.add_parser("plot", help="plot stored students: level and success estimate over time",
                       description="Draws each student's level over trials with the teacher's success "
                       "estimate (as thesis Figures 3.3/3.6) and, for several students, trials until the "
                       "teacher graduated each.")
    p.add_argument("students", nargs="+", metavar="STUDENT", help="student ids")
    p.add_argument("--url", default=os.environ.get("TEACHD_URL", "http://127.0.0.1:8470"), help="$TEACHD_URL")
    p.add_argument("--key", default=os.environ.get("TEACHD_KEY"), help="API key ($TEACHD_KEY)")
    p.add_argument("--out", default=None, help="PNG to write (default STUDENT.png)")
    p.add_argument("--per", choices=("trials", "interactions"), default="trials",
                   help="x axis: trials, or blocks of 3 trials")
    p.set_defaults(func=plot)


def _quiet_http() -> None:
    # One INFO line per request would drown the progress lines.
    logging.getLogger("httpx").setLevel(logging.WARNING)


def demo(args: argparse.Namespace) -> int:
    from .run import DemoConfig, run_demo

    _quiet_http()
    # On a daemon of one's own the ids can be plain; on a shared one they must not meet an earlier demo's.
    prefix = f"demo-{uuid.uuid4().hex[:6]}" if args.url else "demo"
    config = DemoConfig(teachers=tuple(args.teachers), eps=tuple(args.eps), levels=args.levels,
                        repeats=args.repeats, budget=args.budget, pomcp_simulations=args.pomcp_simulations,
                        prefix=prefix)
    t0 = time.perf_counter()
    if args.url and args.port is not None:
        print("teachd demo: --port is for the daemon the demo starts; with --url it uses that one",
              file=sys.stderr)
        return 2
    if args.url:
        doc = run_demo(args.url, args.key, config, args.out)
    else:
        with _local_daemon(args.port) as (url, key):
            print(f"teachd demo: daemon at {url} on a temporary SQLite file "
                  f"(started in {time.perf_counter() - t0:.1f} s)", file=sys.stderr)
            doc = run_demo(url, key, config, args.out)
    print(_summary(doc))
    print(f"plots in {Path(args.out).resolve()}: " + ", ".join(Path(f).name for f in doc["files"].values()))
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


def _local_daemon(port: int | None = None):
    from clients.testing import local_server

    return local_server(port=port)


def _summary(doc) -> str:
    """Mean interactions to proficiency per teacher and eps; (k cap): k runs ran out of budget."""
    rows = doc["students"]
    groups = list(dict.fromkeys(r["group"] for r in rows))
    lines = ["interactions to proficiency, mean over students (k cap: k ran out of budget, counted at it):",
             f"  {'':<12} " + "".join(f"{g:>16}" for g in groups)]
    for t in dict.fromkeys(r["teacher"] for r in rows):
        cells = []
        for g in groups:
            steps = [r for r in rows if r["teacher"] == t and r["group"] == g]
            capped = sum(r["capped"] for r in steps)
            mean = sum(r["steps"] for r in steps) / max(1, len(steps))
            cells.append(f"{mean:.0f}" + (f" ({capped} cap)" if capped else ""))
        lines.append(f"  {t:<12} " + "".join(f"{c:>16}" for c in cells))
    return "\n".join(lines)


def plot(args: argparse.Namespace) -> int:
    from clients.http import ApiError, TeachdClient, Unavailable

    from . import plots

    _quiet_http()
    out = Path(args.out or f"{args.students[0]}.png")
    try:
        with TeachdClient(args.url, args.key, timeout_s=60.0) as client:
            histories = [plots.fetch(client, s) for s in args.students]
    except ApiError as exc:
        print(f"teachd plot: {args.url} refused: {exc}", file=sys.stderr)
        return 2
    except Unavailable as exc:
        print(f"teachd plot: cannot reach {args.url} ({exc}); is `teachd serve` running there?",
              file=sys.stderr)
        return 2
    if len(histories) == 1:
        plots.trajectories(histories, out, per=args.per)
    else:
        _with_graduation(histories, out, args.per)
    print(f"wrote {out}")
    return 0


def _with_graduation(histories, out: Path, per: str) -> None:
    """Trajectories, then trials until graduation per teacher.

    A student that never graduated counts all its trials.
    """
    from . import plots

    plt = plots._pyplot()
    cols = min(3, len(histories))
    n_rows = (min(len(histories), plots.MAX_PANELS) + cols - 1) // cols
    fig = plt.figure(figsize=(4.6 * cols, 2.3 * n_rows + 3.2))
    grid = fig.add_gridspec(n_rows + 1, cols, height_ratios=[1.0] * n_rows + [1.35])
    for i, h in enumerate(histories[:plots.MAX_PANELS]):
        plots.draw_trajectory(fig.add_subplot(grid[i // cols, i % cols]), h, per=per)
    rows = []
    for h in histories:
        g = h.graduated_at
        rows.append({"teacher": h.student.teacher["name"],
                     "group": f"ε = {h.eps:g}" if h.eps is not None else "students",
                     "steps": g if g is not None else h.student.trial_count, "capped": g is None})
    plots.draw_proficiency(fig.add_subplot(grid[n_rows, :]), rows, "trials")
    fig.tight_layout()
    plots._save(fig, plt, out)
