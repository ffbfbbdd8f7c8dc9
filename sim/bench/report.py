"""Tables, JSON and bar charts shared by the sequence benchmarks."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def cell_text(interactions, capped) -> str:
    x = np.asarray(interactions, dtype=float)
    s = f"{x.mean():.0f}±{x.std(ddof=1) if len(x) > 1 else 0.0:.0f}"
    n_cap = int(np.sum(capped))
    return s + (f" ({n_cap}/{len(x)} cap)" if n_cap else "")


def table(results: list[dict]) -> str:
    """Markdown: one table per N, a row per teacher, a column per eps."""
    out = []
    for n in sorted({r["N"] for r in results}):
        rows = [r for r in results if r["N"] == n]
        eps = sorted({r["eps"] for r in rows})
        teachers = list(dict.fromkeys(r["teacher"] for r in rows))
        out.append(f"**N = {n}**\n")
        out.append("| teacher | " + " | ".join(f"ε={e:g}" for e in eps) + " |")
        out.append("|---|" + "---|" * len(eps))
        for t in teachers:
            cells = {r["eps"]: r for r in rows if r["teacher"] == t}
            texts = (cell_text(cells[e]["interactions"], cells[e]["capped"]) if e in cells else ""
                     for e in eps)
            out.append(f"| {t} | " + " | ".join(texts) + " |")
        out.append("")
    return "\n".join(out)


def against_oracle(results: list[dict]) -> str:
    """Markdown: each teacher's mean interactions over the oracle's on the same students (the same seeds), per
    seed set and pooled over them: the geometric mean of the cells' ratios and the worst cell (the Figure 3.7
    targets of ``pomcp-robust``). Empty when the oracle did not run."""
    oracle = {(r["N"], r["eps"]): r for r in results if r["teacher"] == "oracle"}
    if not oracle:
        return ""
    bases = list(dict.fromkeys(b for r in results for b in r["base_seeds"]))
    sets = [(str(b), (b,)) for b in bases] + ([(f"pooled ({len(bases)} sets)", tuple(bases))] if len(bases) > 1
                                              else [])
    out = ["| teacher | seed set | × oracle (geometric mean over cells) | worst cell |", "|---|---|---|---|"]
    for t in dict.fromkeys(r["teacher"] for r in results if r["teacher"] != "oracle"):
        cells = [(r, oracle[r["N"], r["eps"]]) for r in results if r["teacher"] == t and (r["N"], r["eps"]) in oracle]
        for label, chosen in sets:
            ratios = [(_mean_of(r, chosen) / _mean_of(o, chosen), r["N"], r["eps"]) for r, o in cells]
            worst = max(ratios)
            geo = math.exp(sum(math.log(x) for x, _, _ in ratios) / len(ratios))
            out.append(f"| {t} | {label} | {geo:.3f} ({len(ratios)} cells) | {worst[0]:.2f} (N = {worst[1]}, "
                       f"ε = {worst[2]:g}) |")
    return "Against the oracle on the same students (mean interactions over the oracle's):\n\n" + "\n".join(out)


def _mean_of(cell: dict, bases: tuple) -> float:
    return float(np.mean([x for x, b in zip(cell["interactions"], cell["base_seeds"], strict=True) if b in bases]))


def write_json(path: str | Path, doc: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1))


def bar_chart(results: list[dict], path: str | Path, title: str) -> None:
    """Grouped bars like thesis Figure 3.7: a panel per N, eps on x, a bar per teacher, ±1 standard error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted({r["N"] for r in results})
    teachers = list(dict.fromkeys(r["teacher"] for r in results))
    fig, axes = plt.subplots(1, len(ns), figsize=(5.5 * len(ns), 4), squeeze=False)
    width = 0.8 / len(teachers)
    for ax, n in zip(axes[0], ns, strict=True):
        rows = [r for r in results if r["N"] == n]
        eps = sorted({r["eps"] for r in rows})
        for j, t in enumerate(teachers):
            cells = {r["eps"]: r for r in rows if r["teacher"] == t}
            means = [np.mean(cells[e]["interactions"]) if e in cells else math.nan for e in eps]
            # Standard errors, as error bars of means should be; sd would cross zero for skewed cells.
            sds = [np.std(cells[e]["interactions"], ddof=1) / np.sqrt(len(cells[e]["interactions"]))
                   if e in cells and len(cells[e]["interactions"]) > 1 else 0 for e in eps]
            ax.bar(np.arange(len(eps)) + (j - (len(teachers) - 1) / 2) * width, means, width, yerr=sds,
                   label=t, capsize=1.5)
        ax.set_xticks(np.arange(len(eps)), [f"{e:g}" for e in eps])
        ax.set_xlabel("ε")
        ax.set_title(f"N = {n}")
        ax.set_ylabel("interactions to proficiency (mean ± s.e.)")
    axes[0][-1].legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
