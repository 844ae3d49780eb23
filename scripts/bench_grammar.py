"""Grammar benchmark: compile time, sampled trees/s, validated trees/s on one core.

Run: ``.venv/bin/python scripts/bench_grammar.py [--json] [--agent A] [--trees N]``
(the same as ``minions bench grammar``). Ratios are against baselines run in the same process.
"""

import sys

from minions.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "grammar", *sys.argv[1:]]))
