"""``teachd bench envs`` (issue 7; thesis chapter 4): steps per second of both tracking worlds.

The incremental renderer beside the redraw baseline (``sim.tracking.speed``),
as a table and JSON ``{"trail": {"steps_per_s", "baseline_steps_per_s", ...},
"plume": {...}}``. Needs the ``rl`` extra, imported only when the command runs,
so the other bench commands work without it.

``teachd bench tracking`` (the Figure 4.2 / 4.4 experiment) drives the PPO
tracker client, so it registers from ``clients.bench``.
"""

from __future__ import annotations

import json
from pathlib import Path


def _envs(args) -> int:
    from sim.tracking.speed import measure

    doc = measure(steps=args.steps, baseline_steps=args.baseline_steps, episode_steps=args.episode_steps,
                  obs_size=args.size, repeats=args.repeats, reference_steps=args.reference_steps)
    ref = args.reference_steps > 0
    print(f"{'world':8} {'incremental steps/s':>20} {'redraw steps/s':>16} {'speedup':>8}"
          + (f" {'reference-style steps/s':>24} {'speedup':>8}" if ref else ""))
    for w in ("trail", "plume"):
        r = doc[w]
        line = f"{w:8} {r['steps_per_s']:20.0f} {r['baseline_steps_per_s']:16.0f} {r['speedup']:7.1f}x"
        if ref:
            line += f" {r['reference_style_steps_per_s']:24.0f} {r['speedup_vs_reference_style']:7.0f}x"
        print(line)
    m = doc["machine"]
    print(f"obs {args.size}x{args.size}x3, episodes <= {args.episode_steps} steps, one thread, process CPU "
          f"time, best of {args.repeats}; {m['cpus']} CPUs, load average {m['load_avg']}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(doc, indent=1))
    return 0


def register(sub) -> None:
    p = sub.add_parser("envs", help="tracking worlds: env steps/s, incremental renderer vs redraw baseline")
    p.add_argument("--out", help="write the JSON here")
    p.add_argument("--steps", type=int, default=20_000, help="steps timed with the incremental renderer")
    p.add_argument("--baseline-steps", type=int, default=2_000, help="steps timed with the redraw baseline")
    p.add_argument("--episode-steps", type=int, default=200, help="episode length limit")
    p.add_argument("--size", type=int, default=160, help="observation side in pixels")
    p.add_argument("--repeats", type=int, default=5, help="best of this many interleaved timings")
    p.add_argument("--reference-steps", type=int, default=400,
                   help="steps timed with the reference's algorithm, for context (0: skip)")
    p.set_defaults(func=_envs)
