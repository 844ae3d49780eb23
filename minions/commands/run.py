"""``minions run "TASK"``: the main job — a tree from the embedded model, checked, simulated.

Generates a tree for the task with the local model under the grammar, validates it, runs it in
the default environment, prints the tree as a picture with the metrics and the paper's task
success, and writes ``DIR/tree.xml``, ``DIR/metrics.json`` and the animation ``DIR/run.gif``.
Exit status 0 when the tree is valid and the simulation ran, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

from ..core.errors import ConfigError
from ._llm import add_generation_args, add_model_args, backend_from_args, generator_from_args

DEFAULT_ENV = "Foraging-v1"
SHOWN = (
    "good_parts_picked_up",
    "scrap_parts_picked_up",
    "good_parts_in_storage",
    "scrap_parts_in_waste",
    "parts_dropped_in_base",
    "total_parts_placed",
    "agents_frozen",
)


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "run",
        help="the main job: task → tree → simulation → picture",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("task", help="the task, in plain language")
    parser.add_argument(
        "--out", default=None, metavar="DIR", help="output folder (default: runs/<date-time>)"
    )
    parser.add_argument(
        "--env", default=DEFAULT_ENV, help=f"registered environment (default: {DEFAULT_ENV})"
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        metavar="N",
        help="simulation steps (default: the environment's, 1000)",
    )
    parser.add_argument(
        "--frames", type=int, default=100, metavar="N", help="frames in the GIF (default: 100)"
    )
    parser.add_argument(
        "--no-gif", dest="gif", action="store_false", help="skip the animation (faster)"
    )
    parser.add_argument("--json", action="store_true", help="print metrics.json to stdout")
    add_model_args(parser)
    add_generation_args(parser, shots=1)
    parser.set_defaults(func=run)


def _out_dir(arg: str | None) -> Path:
    path = Path(arg) if arg else Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output folder {str(path)!r}: {exc}") from None
    return path


def _say(text: str = "") -> None:
    print(text, flush=True)


def run(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise ConfigError(f"--frames must be >= 1, got {args.frames}")
    out = _out_dir(args.out)
    started = time.perf_counter()
    backend = backend_from_args(args)
    generator = generator_from_args(args, backend)
    loaded = time.perf_counter() - started
    gen = generator.generate(args.task)
    first_tree = time.perf_counter() - started
    record: dict[str, Any] = {
        "task": args.task,
        "model": args.model,
        "backend": getattr(backend, "name", args.backend),
        "generation": gen.to_dict(),
        "load_seconds": round(loaded, 3),
        "load_and_first_tree_seconds": round(first_tree, 3),
    }
    (out / "tree.xml").write_text((gen.xml or gen.text) + "\n", encoding="utf-8")
    if not args.json:
        _say(f"task: {args.task}")
        forced = f" ({gen.tokens_forced} forced)" if gen.tokens_forced else ""
        _say(
            f"model {args.model} on {record['backend']}: {gen.tokens_generated} tokens{forced} "
            f"in {gen.seconds:.2f} s; load + first tree {first_tree:.1f} s"
        )
        if "goals" in gen.extra:
            _say(f"goals: {gen.extra['goals']} (the tree is the model's library tree for them)")
    if not gen.valid or gen.tree is None:
        record["simulation"] = None
        _write_metrics(out, record)
        print(f"minions run: the tree is not valid: {gen.reason}", file=sys.stderr)
        if args.json:
            _say(json.dumps(record, indent=2))
        return 1
    if not args.json:
        _show_tree(gen.tree, generator)
    metrics = _simulate(gen.tree, args, out)
    record["simulation"] = metrics
    drew = (out / "run.gif").is_file()
    record["gif"] = str(out / "run.gif") if drew else None
    _write_metrics(out, record)
    if args.json:
        _say(json.dumps(record, indent=2))
        return 0
    _show_metrics(metrics, args)
    _say(
        f"wrote {out / 'tree.xml'}, {out / 'metrics.json'}"
        + (f", {out / 'run.gif'}" if drew else "")
    )
    return 0


def _show_tree(tree: Any, generator: Any) -> None:
    from ..core.render import render

    _say()
    _say(render(tree, "ascii"))
    try:
        from ..core.describe import describe

        _say(f"\nin words: {describe(tree, generator.primitives, 'technical')}")
    except Exception:  # a description is a nicety; never fail the run for it
        pass
    _say()


def _simulate(tree: Any, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    import sim

    params: dict[str, Any] = {}
    if args.steps is not None:
        params["steps"] = args.steps
    draw = None
    if args.gif:
        from sim.render import renderer

        try:
            draw = renderer(args.env).animate
        except ConfigError as exc:  # a world without pictures: the metrics, no GIF
            _say(f"no animation: {exc}")
    if draw is not None:
        metrics = draw(
            tree, out / "run.gif", env=args.env, seed=args.seed, frames=args.frames, **params
        )
    else:
        metrics = sim.simulate(tree, env=args.env, seed=args.seed, **params)
    return dict(metrics)


def _show_metrics(metrics: dict[str, Any], args: argparse.Namespace) -> None:
    parts = f"{metrics['n_parts']} parts, " if "n_parts" in metrics else ""
    _say(
        f"simulated {metrics.get('env', args.env)}: {metrics.get('n_agents', '?')} robots, "
        f"{parts}{metrics.get('steps', '?')} steps, seed {args.seed}"
    )
    shown = (
        [k for k in SHOWN if k in metrics]
        or [  # another world: its scalar metrics
            k
            for k, v in metrics.items()
            if isinstance(v, int | float) and not isinstance(v, bool) and k not in ("seed", "steps")
        ][:14]
    )
    for key in shown:
        _say(f"  {key:28s} {metrics[key]}")
    from ._common import paper_task_lines

    for line in paper_task_lines(metrics):
        _say(line)


def _write_metrics(out: Path, record: dict[str, Any]) -> None:
    (out / "metrics.json").write_text(
        json.dumps(record, indent=2, default=str) + "\n", encoding="utf-8"
    )
