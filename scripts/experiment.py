"""The paper's experiment in one command: the grid, then its tables, plots and summary.

    python scripts/experiment.py -o runs/paper --models smollm2-135m,gemma3-270m --seeds 3

takes the options of ``minions experiment run`` (see ``--help``); ``--tables DIR`` only rewrites
the tables of a finished run. A second call with the same DIR resumes it.
"""

from __future__ import annotations

import sys

from minions.cli import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if argv[:1] == ["--tables"]:
        raise SystemExit(main(["experiment", "tables", *argv[1:]]))
    raise SystemExit(main(["experiment", "run", *argv]))
