"""``minions bench suite list | show NAME``: the benchmark suites, their splits, prompts and seeds.

A suite (``foraging-v1``) says which tasks are trained on and which are held out for testing,
the kind of each test task (reversal, negation, unseen pair, held-out paper task), its
hand-written test prompts, and the evaluation seeds (from 1,000,000 up, a range every dataset
and trainer refuses). ``minions experiment run --suite NAME --split test`` runs a model on it.
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "suite",
        help="list the benchmark suites, or show one's splits, prompts and seeds",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("action", choices=("list", "show"), help="list every suite, or show one")
    parser.add_argument("name", nargs="?", default=None, help="the suite to show")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument(
        "--prompts", action="store_true", help="with show: print every test prompt too"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim.suites import get_suite, list_suites

    from ..core.errors import ConfigError

    if args.action == "list":
        suites = [get_suite(n) for n in list_suites()]
        if args.json:
            print(json.dumps([s.to_dict() for s in suites], indent=2))
            return 0
        for s in suites:
            train, test = s.split("train"), s.split("test")
            print(
                f"{s.name}  env {s.env}  {len(train)} train / {len(test)} test tasks  "
                f"{len(s.test_prompts())} test prompts  eval seeds {s.eval_seed_start:,}+"
            )
        return 0
    if not args.name:
        raise ConfigError("bench suite show needs a suite name (see `minions bench suite list`)")
    suite = get_suite(args.name)
    if args.json:
        data = suite.to_dict()
        if args.prompts:
            data["prompts"] = {
                t.name: [{"register": p.register, "text": p.text} for p in t.prompts]
                for t in suite.split("test")
            }
        print(json.dumps(data, indent=2))
        return 0
    print(f"{suite.name} (version {suite.version}): env {suite.env}, {suite.steps} steps")
    print(f"  {suite.description}")
    print(
        f"  evaluation seeds: {suite.eval_seed_start:,} and up; dataset and trainer seeds: "
        f"0..{suite.eval_seed_start - 1:,}"
    )
    print(f"  registers: {', '.join(suite.registers)}")
    for split in ("train", "test"):
        tasks = suite.split(split)
        print(f"\n{split} ({len(tasks)} tasks)")
        for t in tasks:
            extra = f"  {len(t.prompts)} prompts" if t.prompts else ""
            effect = f"  (effect {t.task.effect})" if t.task.effect != t.task.composition else ""
            print(f"  {t.name:34s} {t.kind:15s}{extra}{effect}")
            if args.prompts:
                for p in t.prompts:
                    print(f"      [{p.register}] {p.text}")
    return 0
