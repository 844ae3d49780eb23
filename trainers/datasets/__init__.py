"""Datasets of (task prompt, behavior tree) rows for any agent, grammar and environment.

Each row is checked by the grammar and scored by the simulator. Methods: simulator-guided
``search`` (the training bootstrap), the paper's Method A and Method B with the metrics filter,
hindsight labels, enrichment with user examples. ``minions dataset ...`` is the command line.

    from trainers.datasets import Search, SearchConfig, search_rows, build_default
    task = "good:construction,scrap:waste"
    result = Search([task], config=SearchConfig(generations=10)).run()
    rows = search_rows(result.found[task], task)

Training data never holds a benchmark suite's test task (``maintain`` is one: ``minions bench
suite show foraging-v1``) nor its evaluation seeds (10^6 up): asking for either is a
:class:`~minions.ConfigError`, and ``minions dataset check`` fails a file that holds them.
"""

from __future__ import annotations

from .check import CheckReport as CheckReport
from .check import check_files as check_files
from .hf import chat_records as chat_records
from .hf import to_dataset as to_dataset
from .hf import write_chat as write_chat
from .io import JsonlWriter as JsonlWriter
from .io import read_rows as read_rows
from .leakage import paper_prompts as paper_prompts
from .leakage import similarity as similarity
from .recipe import Recipe as Recipe
from .recipe import build_default as build_default
from .recipe import search_rows as search_rows
from .rows import RowChecker as RowChecker
from .rows import make_row as make_row
from .search import Found as Found
from .search import Search as Search
from .search import SearchConfig as SearchConfig
from .stats import stats as stats
from .templates import task_prompts as task_prompts

__all__ = [
    "CheckReport",
    "Found",
    "JsonlWriter",
    "Recipe",
    "RowChecker",
    "Search",
    "SearchConfig",
    "build_default",
    "chat_records",
    "check_files",
    "make_row",
    "paper_prompts",
    "read_rows",
    "search_rows",
    "similarity",
    "stats",
    "task_prompts",
    "to_dataset",
    "write_chat",
]
