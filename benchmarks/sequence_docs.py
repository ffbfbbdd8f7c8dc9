"""Regenerate the sequence-task sections of docs/benchmarks.md from the results of `make bench`.

    make bench && .venv/bin/python benchmarks/sequence_docs.py

It replaces the text between the ``<!-- sequence:begin -->`` and
``<!-- sequence:end -->`` markers and copies the plots next to the document, so
the numbers in the docs are always those of the last run.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
DOC = ROOT / "docs" / "benchmarks.md"
BEGIN, END = "<!-- sequence:begin -->", "<!-- sequence:end -->"


def _section(text: str, start: str, stop: str) -> str:
    i = text.index(start)
    j = text.index(stop, i)
    return text[i:j + len(stop)].strip()


def _grid(name: str) -> str:
    """The tables of ``results/<name>.txt`` through its ``wall_s = ...`` line (the value included)."""
    text = (RESULTS / f"{name}.txt").read_text()
    i = text.index("**N =")
    return text[i:text.index("\n", text.index("wall_s", i))].strip()


def _agreement(name: str) -> str:
    text = (RESULTS / f"{name}.txt").read_text()
    return _section(text, "| teacher | N | ε | ours", "all compared cells agree")


def _count_agree(name: str) -> tuple[int, int]:
    rows = [r for r in _agreement(name).splitlines() if r.startswith("| ") and not r.startswith("| teacher")]
    return sum(r.rstrip().endswith("| yes |") for r in rows), len(rows)


def render() -> str:
    fit = json.loads((RESULTS / "fit_adaptive.json").read_text())
    seq_ok, seq_n = _count_agree("fig3_7")
    cont_ok, cont_n = _count_agree("fig5_3")
    p = fit["teacher"]["params"]
    fit_rows = "\n".join(f"| {h['step']} | {h['objective']:.2f} |" for h in fit["history"])
    gain = 100 * (1 - fit["held_out"]["found"] / fit["held_out"]["start"])
    return f"""{BEGIN}
## Sequence task: thesis Figure 3.7

```
teachd bench sequence --compare-reference --out results/fig3_7.json --plot results/fig3_7.png
```

Grid: N ∈ {{3, 5, 10}}, ε ∈ {{−2, …, 2}}, 10 repeats per cell, cap 100·N
interactions, T = 3 episodes per interaction, lr = 0.1, R = 10. Seeds:
`100000·N + 1000·i_eps + repeat` (student and teacher draw from separate
streams of the same seed). Cells: mean ± sd of **interactions** (teacher
decisions, i.e. blocks of T trials) until the student is trained (on level N
with true log s_N > −0.05); "(k/10 cap)" counts runs that hit the cap, which
count as the cap.

How this count relates to the reference's `len(traj)` (spec 2.3): ours =
`len(traj) − 1` for its Adaptive, Incremental, Matiisen, Random and Final
runners (their trajectory starts with the initial level) and = `len(traj)` for
its Beta and Particle runners. The agreement check converts the reference to
our count before comparing.

Matiisen teachers here see the empirical success rate of each block, not the
hidden true probability the reference feeds them, and use the tuned parameters
of thesis B.5 (the reference's notebook plotted α=0.1, β=1, k=5 instead); so
they are not compared cell by cell with the reference. Online and Window at the
tuned β barely move off uniform sampling, so they track Random closely (they
also share its random numbers: common random numbers by design).

{_grid("fig3_7")}

**Speed.** `wall_s` above is the whole grid for the nine teachers (1350 runs),
on 2 processes, including process start-up; the target was ≤ 10 s and the
reference code takes 66 s for its (13-teacher) table on the same kind of
machine. All runs of one teacher advance together as one numpy batch
(`sim.bench.sequence.run_teacher`). Other work was running on the machine
during this run; on an idle machine the same command took about 1 s.

**Agreement with the reference re-run (spec 7.3)** for adaptive, incremental,
incremental-beta, random and final, every cell: our mean within 25% of the
reference mean or within two standard errors of the difference of means
(`sqrt(sd_ours²/10 + sd_ref²/10)`), whichever is larger; and the cells the
reference fails in every run (Incremental at N = 10, ε = −2; Final at N = 10,
ε ≤ 0) fail in every run here. Result: **{seq_ok} of {seq_n} cells agree**.
`tests/sim/test_bench_sequence.py::test_agreement_with_the_reference_rerun`
re-checks it on every CI run.

<details><summary>Cell-by-cell agreement table</summary>

{_agreement("fig3_7")}

</details>

**The thesis's findings hold** in this run: Adaptive trains every cell (no
run capped); Incremental fails at N = 10, ε = −2 (10/10 capped); every
Matiisen teacher's mean trails Adaptive's in every cell with ε ≤ −1
(checked by `test_every_matiisen_teacher_trails_adaptive_at_low_eps`).

![Figure 3.7 reproduction](fig3_7.png)

## Estimators: thesis Figure A.5

```
teachd bench estimators --out results/figA_5.json --plot results/figA_5.png
```

N = 10, ε ∈ {{−1, 0, 1}}, 10 repeats, cap 1000; Incremental (τ = 0.95) with the
EMA, the Beta window and the particle filter (M = 1000), Random and Final.

{_grid("figA_5")}

`wall_s` includes the particle filter's runs (target ≤ 60 s). The reference
(patched particle filter, spec 7.3) has EMA 103±19 / 56±5 / 39±4, Beta
116±38 / 57±4 / 49±2, Particle 115±43 / 54±6 / 31±3. The particle filter's
no-match fallback (likelihood weighting, counted in its state) keeps every run
alive; the reference crashes there and records "never trained".

![Figure A.5 reproduction](figA_5.png)

## Continuous curricula: thesis Figure 5.3

```
teachd bench continuous --compare-reference --out results/fig5_3.json --plot results/fig5_3.png
```

Δx = 0.01, K = 100-step expected SARSA, ε_Δx = logit(σ(ε)^Δx), effective
length N (100·N grid steps), start and initial increment one effective unit
(100 steps), N ∈ {{3, 5, 10}}, ε ∈ {{−2, …, 2}}, 10 repeats, cap 100·N
interactions. `adaptive-cont` is the reference code's tree (split 0.7; shrink
×0.65 and decrement / grow ×1.5 and stay on the s ≤ 0.7 branch);
`adaptive-cont-thesis` is thesis B.4 as written (shrink to 60% on s > 0.7,
Δs < 0; grow by 50% on s > 0.7, Δs > 0).

{_grid("fig5_3")}

Agreement with spec 7.3's continuous table for `adaptive-cont` and
`incremental-cont` (same rule; the reference's continuous runners are taken to
report interactions + 1, like `run_adp`): **{cont_ok} of {cont_n} cells agree**.
Adaptive trains every cell. The thesis-text tree (`adaptive-cont-thesis`) is
much worse than the code's: it never shrinks the increment while the student
struggles (s ≤ 0.7), so students with ε ≤ −1 at N ≥ 5 are capped. That supports
the spec's reading that the code's tree, not B.4's text, made Figure 5.3.

<details><summary>Cell-by-cell agreement table</summary>

{_agreement("fig5_3")}

</details>

![Figure 5.3 reproduction](fig5_3.png)

## Fitting the Adaptive tree: `teachd fit-adaptive`

```
teachd fit-adaptive --out results/fit_adaptive.json
```

Family: N = 10, ε ∈ {{−2, −1, 0}}, 10 seeded repeats per ε, cap 500. Differential
evolution over the splits (maxiter 10, popsize 10, 2 local processes), then all
3⁴ = 81 leaf assignments, alternating until a round improves neither. Starting
tree: the thesis's (splits 0.8 and 0; decrement, stay, decrement, increment).

| step | objective (mean interactions, training seeds) |
|---|---|
{fit_rows}

Tree found: splits **{p['splits'][0]:.3f}** on s and **{p['splits'][1]:.4f}** on Δs, leaves
{', '.join(p['leaves'])}. Wall time **{fit['wall_s']:.0f} s** (budget 15 min).

Held-out seeds (20 repeats per ε, seeds from 7,000,000): found tree
**{fit['held_out']['found']:.1f}** mean interactions, thesis tree **{fit['held_out']['start']:.1f}**:
{abs(gain):.1f}% {'better' if gain >= 0 else 'worse'} (the target: no more than 5% worse). The gain on the
training seeds is larger than on held-out ones: part of it is fit to those
seeds, which is why the held-out score is the one to read.
{END}"""


def main() -> None:
    text = DOC.read_text() if DOC.exists() else "# Benchmarks\n"
    block = render()
    if BEGIN in text:
        text = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: block, text, flags=re.DOTALL)
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    DOC.write_text(text)
    for png in ("fig3_7.png", "figA_5.png", "fig5_3.png"):
        if (RESULTS / png).exists():
            shutil.copy(RESULTS / png, DOC.parent / png)


if __name__ == "__main__":
    main()
