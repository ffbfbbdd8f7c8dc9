"""Hand-written SVG: the level over trials with every decision marked, the success estimate against the observed
rate, a progress-grid row, trials to each level. Markup only (the page's CSS colours it); every text is
escaped. A decision's reason is its marker's ``<title>``, which a browser shows on hover."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from markupsafe import Markup, escape

from ..service.roster import Cell
from ..teaching.engine import DecisionRecord

W, H, PAD = 900, 240, 36
#: More markers than this: the stays are thinned (every other decision is still drawn).
MAX_MARKERS = 3000
#: Counted trials in the observed success rate's moving window.
WINDOW = 20


def colour(level: int, levels: int) -> str:
    """A level's colour: from blue (level 1) through green to yellow (level N)."""
    t = 0.0 if levels <= 1 else (level - 1) / (levels - 1)
    return f"hsl({230 - 180 * t:.0f} 65% {38 + 22 * t:.0f}%)"


def _x(trial: float, trials: int) -> float:
    return PAD + (W - 2 * PAD) * trial / max(1, trials)


def _y(value: float, low: float, high: float) -> float:
    return H - PAD - (H - 2 * PAD) * (value - low) / max(1e-9, high - low)


def _estimate_text(estimate: dict[str, Any]) -> str:
    parts = []
    for key, value in estimate.items():
        if isinstance(value, float):
            parts.append(f"{key} = {value:.3g}")
        elif isinstance(value, dict):
            parts.append(f"{key}: " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                                 for k, v in value.items()))
        else:
            parts.append(f"{key} = {value}")
    return "\n".join(parts)


def decision_title(d: DecisionRecord) -> str:
    head = f"#{d.seq} after {d.trial_count} trials: {d.action} → level {d.level}"
    if d.difficulty is not None:
        head += f" (difficulty {d.difficulty:.3g})"
    return "\n".join(p for p in (head, d.reason or "", _estimate_text(d.estimate or {})) if p)


def _frame(y_labels: Sequence[tuple[float, str]], trials: int, label: str) -> list[str]:
    out = [f'<svg viewBox="0 0 {W} {H}" class="chart" role="img" aria-label="{escape(label)}">',
           f'<line class="axis" x1="{PAD}" y1="{H - PAD}" x2="{W - PAD}" y2="{H - PAD}"/>']
    for y, text in y_labels:
        out.append(f'<line class="grid" x1="{PAD}" y1="{y:.1f}" x2="{W - PAD}" y2="{y:.1f}"/>'
                   f'<text class="tick" x="{PAD - 6}" y="{y + 4:.1f}" text-anchor="end">{escape(text)}</text>')
    for i in range(6):
        t = round(trials * i / 5)
        out.append(f'<text class="tick" x="{_x(t, trials):.1f}" y="{H - PAD + 16}" text-anchor="middle">{t}</text>')
    out.append(f'<text class="tick" x="{W - PAD}" y="{H - 4}" text-anchor="end">trials</text>')
    return out


def level_chart(decisions: Sequence[DecisionRecord], trials: int, levels: int) -> Markup:
    """The level in force over trials (a step line) with a marker per decision, its reason on hover."""
    top = max([levels, *(d.level for d in decisions)])
    out = _frame([(_y(lv, 1, top), str(lv)) for lv in range(1, top + 1)] if top <= 20 else
                 [(_y(lv, 1, top), str(lv)) for lv in (1, top // 2, top)], trials, "level over trials")
    points: list[str] = []
    for d in decisions:
        x = _x(d.trial_count, trials)
        if points:
            points.append(f"{x:.1f},{points[-1].split(',')[1]}")
        points.append(f"{x:.1f},{_y(d.level, 1, top):.1f}")
    if decisions:
        points.append(f"{_x(trials, trials):.1f},{_y(decisions[-1].level, 1, top):.1f}")
    out.append(f'<polyline class="level" points="{" ".join(points)}"/>')
    thin = len(decisions) > MAX_MARKERS
    for i, d in enumerate(decisions):
        if thin and d.action == "stay" and i % 2:
            continue
        out.append(f'<circle class="decision d-{escape(d.action)}" data-seq="{d.seq}" r="4" '
                   f'cx="{_x(d.trial_count, trials):.1f}" cy="{_y(d.level, 1, top):.1f}">'
                   f'<title>{escape(decision_title(d))}</title></circle>')
    out.append("</svg>")
    return Markup("".join(out))


def observed_rate(outcomes: Sequence[tuple[int, bool]], window: int = WINDOW) -> list[tuple[int, float]]:
    """(trial seq, success rate over the last ``window`` counted trials) for each counted trial."""
    out, recent = [], []
    for seq, success in outcomes:
        recent.append(success)
        if len(recent) > window:
            recent.pop(0)
        out.append((seq, sum(recent) / len(recent)))
    return out


def success_chart(decisions: Sequence[DecisionRecord], outcomes: Sequence[tuple[int, bool]], trials: int) -> Markup:
    """The teacher's success estimate at each decision against the observed rate (moving window)."""
    out = _frame([(_y(v, 0, 1), f"{v:.1f}") for v in (0.0, 0.5, 1.0)], trials, "success: estimated and observed")
    observed = observed_rate(outcomes)
    step = max(1, len(observed) // 2000)
    out.append('<polyline class="observed" points="' + " ".join(
        f"{_x(s, trials):.1f},{_y(r, 0, 1):.1f}" for s, r in observed[::step]) + '"/>')
    est = [(d.trial_count, d.estimate["success"]) for d in decisions
           if isinstance((d.estimate or {}).get("success"), int | float)]
    out.append('<polyline class="estimate" points="' + " ".join(
        f"{_x(t, trials):.1f},{_y(float(s), 0, 1):.1f}" for t, s in est) + '"/>')
    out.append(f'<text class="legend estimate-l" x="{PAD + 8}" y="{PAD - 10}">teacher\'s estimate</text>'
               f'<text class="legend observed-l" x="{PAD + 160}" y="{PAD - 10}">observed (last {WINDOW} counted)'
               "</text></svg>")
    return Markup("".join(out))


def grid_row(cells: Sequence[Cell], levels: int, columns: int) -> Markup:
    """A progress-grid row: a cell per session (or block), fill = the level run, edge = the level assigned,
    ▼ a decrement, ● an override; the session and trials on hover."""
    size = 16
    out = [f'<svg class="gridrow" viewBox="0 0 {columns * size} {size}" width="{columns * size}" height="{size}">']
    for i, c in enumerate(cells[:columns]):
        x = i * size
        out.append(f'<rect x="{x + 1}" y="1" width="{size - 2}" height="{size - 2}" fill="{colour(c.level, levels)}" '
                   f'stroke="{colour(c.assigned, levels)}" stroke-width="{2 if c.assigned != c.level else 0}">'
                   f"<title>{_session(c)}trials {c.first}–{c.last}: ran level {c.level}, assigned {c.assigned}"
                   f"{', a decrement' if c.decrement else ''}{', an override' if c.override else ''}</title></rect>")
        if c.decrement:
            out.append(f'<path class="mark-decrement" d="M{x + 4} {5} L{x + 12} {5} L{x + 8} {12} Z"/>')
        if c.override:
            out.append(f'<circle class="mark-override" cx="{x + 8}" cy="8" r="3"/>')
    out.append("</svg>")
    return Markup("".join(out))


def _session(c: Cell) -> str:
    return "" if c.session_id is None else f"session {escape(c.session_id)}, "


def compare_chart(series: Sequence[tuple[str, dict[int, int]]], levels: int) -> Markup:
    """Trials to each level, a line per student."""
    top_trials = max([1, *(v for _, reached in series for v in reached.values())])
    out = [f'<svg viewBox="0 0 {W} {H + 20 * len(series)}" class="chart" role="img" aria-label="trials to level">',
           f'<line class="axis" x1="{PAD}" y1="{H - PAD}" x2="{W - PAD}" y2="{H - PAD}"/>']
    for lv in range(1, levels + 1):
        x = PAD + (W - 2 * PAD) * (lv - 1) / max(1, levels - 1)
        out.append(f'<text class="tick" x="{x:.1f}" y="{H - PAD + 16}" text-anchor="middle">{lv}</text>')
    for v in (0, top_trials // 2, top_trials):
        out.append(f'<text class="tick" x="{PAD - 6}" y="{_y(v, 0, top_trials) + 4:.1f}" text-anchor="end">{v}</text>')
    for i, (name, reached) in enumerate(series):
        hue = (i * 137) % 360
        pts = " ".join(f"{PAD + (W - 2 * PAD) * (lv - 1) / max(1, levels - 1):.1f},{_y(t, 0, top_trials):.1f}"
                       for lv, t in sorted(reached.items()))
        out.append(f'<polyline class="series" stroke="hsl({hue} 70% 45%)" points="{pts}"><title>{escape(name)}'
                   "</title></polyline>")
        out.append(f'<text class="legend" x="{PAD}" y="{H + 14 + 20 * i}" fill="hsl({hue} 70% 40%)">'
                   f"{escape(name)}</text>")
    out.append(f'<text class="tick" x="{W - PAD}" y="{H - 4}" text-anchor="end">level</text></svg>')
    return Markup("".join(out))


def prior_chart(points: Sequence[tuple[int, float, float]], name: str, low: float, high: float) -> Markup:
    """A parameter of a cohort's prior over its versions: the mean (a line) ± one sd (bars), within the teacher's
    flat prior's range ``low``..``high``; each version's numbers on hover."""
    versions = max(2, len(points))
    h = 160

    def x(i: int) -> float:
        return PAD + (W - 2 * PAD) * i / (versions - 1)

    def y(v: float) -> float:
        return h - PAD / 2 - (h - PAD) * (min(high, max(low, v)) - low) / max(1e-9, high - low)

    out = [f'<svg viewBox="0 0 {W} {h}" class="chart prior" role="img" aria-label="{escape(name)} over versions">',
           f'<line class="axis" x1="{PAD}" y1="{h - PAD / 2}" x2="{W - PAD}" y2="{h - PAD / 2}"/>']
    for v in (low, (low + high) / 2, high):
        out.append(f'<line class="grid" x1="{PAD}" y1="{y(v):.1f}" x2="{W - PAD}" y2="{y(v):.1f}"/>'
                   f'<text class="tick" x="{PAD - 6}" y="{y(v) + 4:.1f}" text-anchor="end">{v:.3g}</text>')
    out.append(f'<text class="legend" x="{PAD + 8}" y="14">{escape(name)}: mean ± sd per prior version</text>')
    out.append('<polyline class="estimate" points="' + " ".join(
        f"{x(i):.1f},{y(m):.1f}" for i, (_, m, _) in enumerate(points)) + '"/>')
    for i, (version, mean, sd) in enumerate(points):
        out.append(f'<line class="level" x1="{x(i):.1f}" y1="{y(mean - sd):.1f}" x2="{x(i):.1f}" '
                   f'y2="{y(mean + sd):.1f}"/><circle class="decision" r="4" cx="{x(i):.1f}" cy="{y(mean):.1f}">'
                   f"<title>version {version}: {escape(name)} {mean:.3g} ± {sd:.2g}</title></circle>"
                   f'<text class="tick" x="{x(i):.1f}" y="{h - 4}" text-anchor="middle">v{version}</text>')
    out.append("</svg>")
    return Markup("".join(out))
