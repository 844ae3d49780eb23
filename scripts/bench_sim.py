"""Simulator benchmark: robot-steps/s alone, batched, and with 10 / 100 / 1,000 robots.

Run: ``.venv/bin/python scripts/bench_sim.py [--json] [--steps N] [--sims N] [--workers N]``
(the same as ``minions bench sim``). Ratios are against the paper's reference implementation,
1.9×10^4 robot-steps/s on this kind of machine.
"""

import sys

from minions.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "sim", *sys.argv[1:]]))
