"""``minions simulate TREE.xml``: run a behavior tree in a simulated environment, print metrics.

Exit status: 0 the run finished; 1 the tree cannot run on the agent (an unknown primitive, a
primitive of the wrong node type) or the run failed; 2 a usage error, including XML that does
not parse and a missing file.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..core.errors import ConfigError, ExecutionError

DEFAULT_ENV = "Foraging-v1"

_SUMMARY = (
    "good_parts_picked_up",
    "scrap_parts_picked_up",
    "good_parts_in_storage",
    "scrap_parts_in_waste",
    "parts_dropped_in_base",
    "parts_dropped_in_storage",
    "parts_dropped_in_construction",
    "parts_dropped_in_source",
    "parts_dropped_in_waste",
    "total_parts_placed",
    "parts_carried",
    "pickup_events",
    "drop_events",
    "agents_frozen",
)


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "simulate",
        help="run a tree in the simulator and print its metrics",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("tree", metavar="TREE.xml", help="the tree's XML file ('-' for stdin)")
    parser.add_argument(
        "--env", default=DEFAULT_ENV, help=f"registered environment id (default: {DEFAULT_ENV})"
    )
    parser.add_argument(
        "--agent",
        default=None,
        metavar="A",
        help="agent class as package.module:Class or file.py:Class "
        "(default: the environment's, sim.robot:RobotAgent)",
    )
    parser.add_argument("--agents", type=int, default=None, metavar="N", help="robots (10)")
    parser.add_argument(
        "--parts", type=int, default=None, metavar="N", help="parts of each type (10, so 20 parts)"
    )
    parser.add_argument("--steps", type=int, default=None, metavar="N", help="steps (1000)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed (0)")
    parser.add_argument(
        "--executor",
        choices=("auto", "vector", "reference"),
        default="auto",
        help="vectorised or per-robot reference execution (default: auto)",
    )
    parser.add_argument(
        "--runs",
        type=int,
        default=1,
        metavar="N",
        help="simulate seeds S..S+N-1 in parallel and report each task's "
        "success rates (the paper's rule and the exact rule) and mean exact score",
    )
    parser.add_argument(
        "--task",
        action="append",
        default=[],
        metavar="T",
        help="score the runs for task T (a name such as maintain, or a composition such as "
        "'good:waste,scrap:storage' or '!good,scrap:source'; repeatable): the paper's rule, the "
        "exact rule and the exact score per task (default: the paper's three)",
    )
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    parser.add_argument(
        "--render",
        metavar="OUT",
        default=None,
        help="also write a picture: out.gif (animation) or out.png (last step)",
    )
    parser.set_defaults(func=run)


def _read(path: str) -> str:
    if path == "-":
        return sys.stdin.read()
    try:
        with open(path, encoding="utf-8") as handle:
            return handle.read()
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None


def _task_table(env: str, names: list[str], runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per task: the share of runs passing the paper's rule and the exact rule, the mean exact
    score."""
    from sim.tasks import get_task

    out: dict[str, Any] = {}
    for name in names:
        task = get_task(name, env=env)
        outcomes = [task.outcome(m) for m in runs]
        n = len(outcomes)
        out[task.name] = {
            "composition": task.composition,
            "paper_success_rate": sum(o["paper_success"] for o in outcomes) / n,
            "exact_success_rate": sum(o["exact_success"] for o in outcomes) / n,
            "mean_score": round(sum(o["score"] for o in outcomes) / n, 6),
        }
    return out


def _print_tasks(table: dict[str, Any]) -> None:
    for name, row in table.items():
        print(
            f"  task {name:31s} paper {row['paper_success_rate']:6.1%}  "
            f"exact {row['exact_success_rate']:6.1%}  score {row['mean_score']:.3f}"
        )


def run(args: argparse.Namespace) -> int:
    import sim
    from sim.env import as_tree
    from sim.tasks import get_task

    for name in args.task:
        get_task(name, env=args.env)  # a bad task is a usage error before any simulation

    if args.render and not args.render.lower().endswith((".gif", ".png")):
        raise ConfigError(f"--render must end in .gif or .png, got {args.render!r}")
    tree = as_tree(_read(args.tree))
    params: dict[str, Any] = {}
    for name in ("agents", "parts", "steps", "agent"):
        value = getattr(args, name)
        if value is not None:
            params[name] = value
    if args.runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {args.runs}")
    if args.runs > 1:
        return _many(args, tree, params)
    if args.render:
        from sim.render import animate

        metrics = animate(
            tree, args.render, env=args.env, seed=args.seed, executor=args.executor, **params
        )
    else:
        metrics = sim.simulate(tree, env=args.env, seed=args.seed, executor=args.executor, **params)
    table = _task_table(args.env, args.task, [metrics]) if args.task else None
    if args.json:
        out = {**metrics, "tasks": table} if table is not None else metrics
        print(json.dumps(out, indent=2, sort_keys=True))
        return 0
    print(
        f"{metrics.get('env', args.env)}  seed {args.seed}  steps {metrics.get('steps', '?')}  "
        f"agents {metrics.get('n_agents', '?')}  parts {metrics.get('n_parts', '?')}"
    )
    for key in _SUMMARY:
        if key in metrics:
            print(f"  {key:32s} {metrics[key]}")
    for key, value in metrics.items():
        if (
            key not in _SUMMARY
            and isinstance(value, (int, float))
            and not isinstance(value, bool)
            and key not in ("steps", "n_agents", "n_parts", "seed")
        ):
            print(f"  {key:32s} {value}")
    if table is not None:
        _print_tasks(table)
    else:
        from ._common import paper_task_lines

        for line in paper_task_lines(metrics):
            print(line)
    if args.render:
        print(f"wrote {args.render}")
    return 0


def _many(args: argparse.Namespace, tree: Any, params: dict[str, Any]) -> int:
    import sim
    from minions.core.tree import to_xml

    sim.make(args.env, **params).load(tree)  # a tree the agent cannot run fails here, once
    xml = to_xml(tree, pretty=False)
    recipes = [
        sim.Recipe(xml, env=args.env, seed=args.seed + k, params=params) for k in range(args.runs)
    ]
    results = sim.evaluate(recipes, progress=not args.json)
    failed = [r for r in results if not r.ok]
    if failed:
        raise ExecutionError(
            f"{len(failed)} of {len(results)} runs failed; first: {failed[0].error}"
        )
    runs = [r.metrics or {} for r in results]
    tasks = list(runs[0].get("task_success", {}))
    summary = {
        "env": args.env,
        "runs": len(runs),
        "seeds": [args.seed, args.seed + args.runs - 1],
        "success_rate": {
            t: sum(bool(m["task_success"][t]) for m in runs) / len(runs) for t in tasks
        },
        "exact_success_rate": {
            t: sum(bool(m.get("task_exact", {}).get(t)) for m in runs) / len(runs) for t in tasks
        },
        "mean_score": {t: sum(float(m["task_score"][t]) for m in runs) / len(runs) for t in tasks},
        "mean": {
            key: sum(float(m[key]) for m in runs) / len(runs)
            for key in _SUMMARY
            if key in runs[0] and isinstance(runs[0][key], (int, float))
        },
    }
    if args.task:
        summary["tasks"] = _task_table(args.env, args.task, runs)
    if args.json:
        print(json.dumps({**summary, "metrics": runs}, indent=2, sort_keys=True))
        return 0
    print(f"{args.env}  {len(runs)} runs (seeds {args.seed}..{args.seed + args.runs - 1})")
    for key, value in summary["mean"].items():
        print(f"  mean {key:27s} {value:.2f}")
    if args.task:
        _print_tasks(summary["tasks"])
        return 0
    for task in tasks:
        print(
            f"  task {task:27s} paper {summary['success_rate'][task]:6.1%}  "
            f"exact {summary['exact_success_rate'][task]:6.1%}  "
            f"mean score {summary['mean_score'][task]:.3f}"
        )
    return 0
