"""The paper's experiment as one command: a grid of models, conditions, prompts and seeds.

``run_experiment(ExperimentConfig(out="runs/paper", models=("smollm2-135m",)))`` generates a
tree for every cell (shots × styles × tasks × models × conditions × trials), checks it, runs it
in the simulator over every seed, and appends one row per trial to ``DIR/trials.jsonl``;
``make_report(DIR)`` writes the paper's tables (``tables.md``, ``*.csv``) with the paper's
numbers beside ours, the plots (``*.png``) and ``summary.md``. A run resumes: cells already in
``trials.jsonl`` are skipped, so adding a model or a condition runs only the new cells.

Modules: :mod:`.config` (prompt file, model entries, settings), :mod:`.runner` (plan, generate,
simulate, append), :mod:`.store` (the JSONL file), :mod:`.stats` (per-trial values, bootstrap),
:mod:`.tables`, :mod:`.plots`, :mod:`.report`.
"""

from __future__ import annotations

from .config import CONDITIONS as CONDITIONS
from .config import ExperimentConfig as ExperimentConfig
from .config import ModelSpec as ModelSpec
from .config import PromptFile as PromptFile
from .report import make_report as make_report
from .runner import Plan as Plan
from .runner import RunSummary as RunSummary
from .runner import plan as plan
from .runner import run_experiment as run_experiment
from .store import load_trials as load_trials
from .tables import build_tables as build_tables
from .tables import paper_results as paper_results

__all__ = [
    "CONDITIONS",
    "ExperimentConfig",
    "ModelSpec",
    "Plan",
    "PromptFile",
    "RunSummary",
    "build_tables",
    "load_trials",
    "make_report",
    "paper_results",
    "plan",
    "run_experiment",
]
