"""``minions experiment run|tables``: the paper's experiment grid, resumable, with its tables.

``run`` generates a tree for every cell of shots × styles × tasks × models × conditions (N
trials each), validates it, simulates it over M seeds, appends one row per trial to
``DIR/trials.jsonl`` and then writes the tables. Cells already in ``DIR/trials.jsonl`` are
skipped, so the same command resumes an interrupted run and adding a model runs only its cells.
``tables DIR`` rewrites ``tables.md``, ``*.csv``, ``*.png`` and ``summary.md`` from the trials.

Models: any name ``--model`` takes (``smollm2-135m``, ``default``, ``gemma3-270m``, a ``.gguf``
file, a transformers directory, ``hf:owner/name``) or an OpenAI-compatible server URL with an
optional served model after ``#`` (``http://127.0.0.1:8080/v1#gemma-3-12b``). Each model runs
under every condition of ``--conditions``; ``MODEL@CONDITION`` runs one model under one only.
Conditions: ``constrained`` (the grammar enforced while decoding) and ``unconstrained`` (the
paper's baseline: free generation, the tree extracted and validated afterwards).
"""

from __future__ import annotations

import argparse
from typing import Any

from ..core.errors import ConfigError
from ..generation.prompts import STYLES
from ._common import add_executor_arg, env_agent

EXAMPLE = (
    "example:\n  minions experiment run -o runs/paper --models smollm2-135m,gemma3-270m "
    "--conditions constrained,unconstrained --seeds 3 --steps 1000\n"
    "  minions experiment run -o runs/paper --models default@constrained   # adds one row\n"
    "  minions experiment run -o runs/suite --suite foraging-v1 --split test "
    "--models default,smollm2-135m --conditions constrained --shots 0\n"
    "  minions experiment tables runs/paper"
)


def _ints(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected integers separated by commas, got {text!r}"
        ) from None


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "experiment",
        help="the paper's experiment grid and its tables",
        description=__doc__,
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    inner = parser.add_subparsers(dest="experiment", metavar="ACTION")
    run = inner.add_parser(
        "run",
        help="run (or resume) the grid and write the tables",
        description="Run or resume the grid in DIR, then write its tables, plots and summary.",
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("-o", "--out", required=True, metavar="DIR", help="run directory")
    run.add_argument(
        "--models",
        default="smollm2-135m",
        metavar="M,M...",
        help="models, each NAME or NAME@CONDITION (default: smollm2-135m)",
    )
    run.add_argument(
        "--conditions",
        default="constrained,unconstrained",
        metavar="C,C...",
        help="conditions for models without @ (default: constrained,unconstrained)",
    )
    run.add_argument(
        "--prompts",
        default=None,
        metavar="FILE",
        help="prompt file JSON (default: the paper's nine prompts)",
    )
    run.add_argument(
        "--tasks", default=None, metavar="T,T...", help="tasks of the file (default: all)"
    )
    run.add_argument(
        "--suite",
        default=None,
        metavar="NAME",
        help="a benchmark suite (foraging-v1; see `minions bench suite list`): its split's tasks "
        "and hand-written prompts instead of the prompt file, the floors and ceiling in "
        "DIR/floors.json, shots that never solve the evaluated task",
    )
    run.add_argument(
        "--split", default="test", choices=("train", "test"), help="the suite's split (test)"
    )
    run.add_argument(
        "--registers",
        default=None,
        metavar="R,R...",
        help="with --suite: prompt registers to run (default: all of the suite's)",
    )
    run.add_argument(
        "--shots", type=_ints, default=[0, 1, 2], metavar="K,K...", help="default: 0,1,2"
    )
    run.add_argument(
        "--styles", default=",".join(STYLES), metavar="S,S...", help=f"default: {','.join(STYLES)}"
    )
    run.add_argument("--trials", type=int, default=1, help="trials per cell (default: 1)")
    run.add_argument(
        "--seeds",
        type=int,
        default=3,
        help="simulation seeds per trial, from the evaluation range: 1,000,000 .. +N-1 "
        "(default: 3)",
    )
    run.add_argument(
        "--steps",
        type=int,
        default=None,
        help="simulation steps (default: the suite's with --suite, else 1000)",
    )
    run.add_argument(
        "--temperature",
        type=float,
        default=None,
        help="sampling temperature (default: 0 = greedy for one trial, 0.7 for more)",
    )
    run.add_argument("--top-p", type=float, default=1.0, help="nucleus (default: 1)")
    run.add_argument("--top-k", type=int, default=0, help="0 keeps all tokens (default: 0)")
    run.add_argument(
        "--sample-seed", type=int, default=0, help="trial t samples with seed S+t (default: 0)"
    )
    run.add_argument(
        "--max-tokens", type=int, default=384, help="token budget per tree (default: 384)"
    )
    run.add_argument(
        "--repetition-penalty",
        type=float,
        default=None,
        help="1 = off (default: each model's own: 1.0 for a trained model, else 1.3)",
    )
    run.add_argument(
        "--prompt-format",
        default=None,
        choices=("chat", "modular", "compact"),
        help="default: each model's own (compact for a trained model such as default, else chat)",
    )
    run.add_argument("--env", default="Foraging-v1", help="environment (default: Foraging-v1)")
    run.add_argument(
        "--agent", default="sim.robot:RobotAgent", metavar="A", help="agent class (default: "
        "sim.robot:RobotAgent)"
    )  # fmt: skip
    run.add_argument("--grammar", default=None, metavar="G", help="grammar (default: the paper's)")
    run.add_argument(
        "--backend",
        default=None,
        metavar="B",
        help="force a backend for every local model: llama, hf (default: llama for GGUF, hf "
        "for transformers directories, openai for URLs)",
    )
    run.add_argument(
        "--workers", type=int, default=None, help="simulation processes (default: CPU count)"
    )
    add_executor_arg(run)
    run.add_argument("--no-progress", dest="progress", action="store_false")
    run.add_argument("--no-tables", dest="tables", action="store_false", help="skip the tables")
    run.add_argument(
        "--plan",
        action="store_true",
        help="check everything and print the cells still to run per model and condition, "
        "then stop (nothing is loaded or written)",
    )
    run.set_defaults(func=_run)
    tables = inner.add_parser(
        "tables",
        help="(re)write the tables, plots and summary from DIR/trials.jsonl",
        description="Recompute tables.md, *.csv, *.png and summary.md from DIR/trials.jsonl.",
    )
    tables.add_argument("dir", metavar="DIR")
    tables.add_argument("--no-plots", dest="plots", action="store_false")
    tables.set_defaults(func=_tables)
    parser.set_defaults(func=lambda _args: _help(parser))


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _say(text: str) -> None:
    print(text, flush=True)


def _run(args: argparse.Namespace) -> int:
    from trainers.experiment import ExperimentConfig, make_report, run_experiment

    try:
        config = ExperimentConfig(
            out=args.out,
            models=args.models,
            conditions=args.conditions,
            prompts=args.prompts,
            tasks=args.tasks,
            shots=tuple(args.shots),
            styles=args.styles,
            trials=args.trials,
            seeds=args.seeds,
            steps=_steps(args),
            env=args.env,
            agent=env_agent(args.env, args.agent),
            grammar=args.grammar,
            backend=args.backend,
            temperature=args.temperature,
            top_p=args.top_p,
            top_k=args.top_k,
            max_tokens=args.max_tokens,
            repetition_penalty=args.repetition_penalty,
            prompt_format=args.prompt_format,
            sample_seed=args.sample_seed,
            workers=args.workers,
            executor=args.executor,
            progress=args.progress,
            suite=args.suite,
            split=args.split,
            registers=args.registers,
        )
    except TypeError as exc:  # pragma: no cover - argparse types make this unreachable
        raise ConfigError(str(exc)) from None
    if args.plan:
        return _show_plan(config)
    result = run_experiment(config, log=_say)
    _say(
        f"ran {result.ran} trials in {result.seconds / 60:.1f} min "
        f"({result.skipped} of {result.cells} were already done)"
    )
    if args.tables:
        for path in make_report(config.out, log=_say):
            _say(f"wrote {path}")
    return 0


def _tables(args: argparse.Namespace) -> int:
    from trainers.experiment import make_report

    for path in make_report(args.dir, plots=args.plots, log=_say):
        _say(f"wrote {path}")
    return 0


def _show_plan(config: Any) -> int:
    from trainers.experiment import plan

    the_plan = plan(config)
    _say(
        f"{len(the_plan.cells)} trials in the grid, "
        f"{len(the_plan.cells) - len(the_plan.pending)} already in {config.out}, "
        f"{len(the_plan.pending)} to run"
    )
    for spec in the_plan.models:
        for condition in spec.conditions:
            mine = [c for c in the_plan.cells if c.model is spec and c.condition == condition]
            todo = [c for c in the_plan.pending if c.model is spec and c.condition == condition]
            _say(f"  {spec.name} @ {condition}: {len(todo)} of {len(mine)} to run")
    return 0


def _steps(args: argparse.Namespace) -> int:
    """``--steps``, else the suite's own (foraging-v1: 1000, zones-v0: 600), else 1000."""
    if args.steps is not None:
        return int(args.steps)
    if getattr(args, "suite", None):
        from sim.suites import get_suite

        return int(get_suite(args.suite).steps)
    return 1000
