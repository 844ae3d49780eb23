"""``minions bench sim``: simulator speed in robot-steps/s against the paper's reference.

One simulation (10 robots, 20 parts, 1,000 steps) of each reference tree (maintain, clean, find
and a tree sampled from the grammar, each named in the output) on one core,
many simulations batched over every core, and the cost per robot-step with 10, 100 and 1,000
robots. Ratios are against the reference implementation's 1.9×10^4 robot-steps/s.
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "sim", help="simulator robot-steps/s, alone, batched, scaling", description=__doc__
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--steps", type=int, default=1000, help="steps per simulation")
    parser.add_argument("--sims", type=int, default=128, help="simulations in the batched run")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: cores)")
    parser.add_argument(
        "--quick", action="store_true", help="a fast smoke run (few steps, 10 and 100 robots only)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim.envs.foraging.bench import measure, report

    if args.quick:
        figures = measure(steps=100, sims=8, workers=args.workers, scaling=(10, 100), repeat=1)
    else:
        figures = measure(steps=args.steps, sims=args.sims, workers=args.workers)
    print(json.dumps(figures, indent=2) if args.json else report(figures))
    return 0
