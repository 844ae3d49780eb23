"""``minions generate``: trees for tasks, under the grammar (or free, for the baseline)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..core.errors import ConfigError
from ..generation.prompts import DEFAULT_ENV
from ._llm import add_generation_args, add_model_args, backend_from_args, generator_from_args


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "generate",
        help="write behavior trees for tasks with an LLM",
        description="Generate a behavior tree per task. With --tasks FILE (one task per line) "
        "the model is loaded once. Exit status 1 when any tree is invalid.",
    )
    parser.add_argument("task", nargs="?", help="the task, in plain language")
    parser.add_argument("--tasks", metavar="FILE", help="a file with one task per line")
    parser.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object per task (task, tree, valid, issues, timing)",
    )
    parser.add_argument(
        "--env",
        default=DEFAULT_ENV,
        metavar="E",
        help=f"environment whose robot and shipped model write the tree (default: {DEFAULT_ENV})",
    )
    add_model_args(parser)
    add_generation_args(parser)
    parser.set_defaults(func=run)


def read_tasks(args: argparse.Namespace) -> list[str]:
    if (args.task is None) == (args.tasks is None):
        raise ConfigError("give either a TASK or --tasks FILE")
    if args.task is not None:
        return [args.task]
    try:
        lines = Path(args.tasks).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ConfigError(f"cannot read tasks file {args.tasks!r}: {exc}") from None
    tasks = [line.strip() for line in lines if line.strip() and not line.startswith("#")]
    if not tasks:
        raise ConfigError(f"tasks file {args.tasks!r} has no tasks")
    return tasks


def run(args: argparse.Namespace) -> int:
    tasks = read_tasks(args)
    backend = backend_from_args(args)
    generator = generator_from_args(args, backend)
    all_valid = True
    for task in tasks:
        gen = generator.generate(task)
        all_valid &= gen.valid
        if args.json:
            print(json.dumps(gen.to_dict()), flush=True)
            continue
        print(gen.xml if gen.xml else "(no tree)")
        if "goals" in gen.extra:
            print(f"# goals: {gen.extra['goals']} (the library's tree for them)", file=sys.stderr)
        forced = f", {gen.tokens_forced} forced" if gen.tokens_forced else ""
        status = "valid" if gen.valid else f"INVALID: {gen.reason}"
        guarantee = "" if gen.constrained or not args.constrain else " (validity not guaranteed)"
        print(
            f"# {status}{guarantee} · {gen.tokens_generated} tokens{forced} · "
            f"{gen.seconds:.2f} s · {gen.tokens_per_second:.0f} tok/s",
            file=sys.stderr,
            flush=True,
        )
    return 0 if all_valid else 1
