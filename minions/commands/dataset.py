"""``minions dataset ...``: datasets of (task prompt, behavior tree) rows, simulator-verified.

Subcommands (the work is in :mod:`trainers.datasets`, imported when a subcommand runs):

* ``search --task TASK -n N -o FILE`` — simulator-guided search for N good trees for a task,
  each paired with prompts in the three styles;
* ``recipe default -o DIR`` — the trainer's training set: every train task, split train/dev by
  task (``recipe compose``: readable trees composed from each task's goals instead of searched
  ones);
* ``a`` / ``b`` — the paper's Method A and Method B, with the simulator filter;
* ``enrich FILE --examples EXAMPLES.json -o FILE`` — user examples with generated prompts;
* ``check FILE...`` — exit 1 when a row is invalid, holds a benchmark suite's test task or
  evaluation seeds, or its prompt leaks (a near-copy of one of the paper's nine evaluation
  prompts, a run of five words shared with any evaluation prompt, or an exact or near-duplicate
  across files);
* ``stats FILE`` — rows per task, style and method, tree sizes, primitives, scores; ``--plot``.

No subcommand makes evaluation data: a benchmark suite's test task (``minions bench suite show
foraging-v1``) or a seed from 1,000,000 up is an error naming it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..core.errors import ConfigError
from ._common import DEFAULT_AGENT, add_executor_arg


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "dataset",
        help="build, check and describe training datasets",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ds = parser.add_subparsers(dest="dataset", metavar="SUBCOMMAND")

    p = ds.add_parser("search", help="search for good trees for a task and write rows")
    p.add_argument("--task", required=True, help="task name or composition (find, good:storage)")
    p.add_argument("-n", type=int, default=3, metavar="N", help="distinct trees to keep (3)")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="JSONL file to write")
    p.add_argument("--prompts", type=int, default=2, metavar="K", help="prompts per style per tree")
    p.add_argument(
        "--helpers",
        choices=("goals", "all"),
        default="all",
        help="also evolve the task's goals (goals) or every task of the env (all, the default)",
    )
    _search_args(p)
    _common_args(p)
    p.set_defaults(func=_search)

    p = ds.add_parser("recipe", help="build a named dataset recipe (default: the training set)")
    p.add_argument(
        "name",
        choices=("default", "compose"),
        help="the recipe: default (searched trees) or compose (readable trees from each task's "
        "goals, simulator-checked; the shipped model's training set)",
    )
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    p.add_argument("--trees", type=int, default=3, metavar="N", help="distinct trees per task")
    p.add_argument("--prompts", type=int, default=2, metavar="K", help="prompts per style per tree")
    p.add_argument(
        "--dev",
        default=None,
        metavar="T,T",
        help="dev tasks (default: 2 drawn); separate them with ';' where a task has commas "
        "('find; good:construction,scrap:waste')",
    )
    p.add_argument(
        "--exclude", default="", metavar="T,T", help="tasks left out entirely (';' as for --dev)"
    )
    p.add_argument(
        "--cover",
        action="store_true",
        help="every composition of the environment's goals that no suite holds out, registered "
        "or not (the simulator keeps the doable ones); trees that solve a test task are dropped "
        "either way",
    )
    _search_args(p)
    p.add_argument(
        "--env",
        default="Foraging-v1",
        metavar="E",
        help="environment id: its train tasks, robot and words (default Foraging-v1)",
    )
    p.add_argument(
        "--min-success",
        type=float,
        default=0.0,
        metavar="R",
        help="keep only trees that succeed exactly on at least this share of the final seeds (0)",
    )
    p.add_argument(
        "--simplify",
        action="store_true",
        help="cut each found tree to the smallest one that does its task as well on the final "
        "seeds (as `dataset simplify`) before the rows are written",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed (0)")
    p.add_argument("--resume", action="store_true", help="continue a killed build")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_recipe)

    p = ds.add_parser("a", help="the paper's Method A with the simulator filter")
    p.add_argument("-n", type=int, required=True, metavar="N", help="accepted trees to write")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="JSONL file to write")
    p.add_argument(
        "--filter",
        action="append",
        default=[],
        metavar="RULE",
        help="keep trees whose metrics meet RULE (repeatable), e.g. 'good_parts_in_storage>0'",
    )
    p.add_argument(
        "--attempts", type=int, default=10, metavar="K", help="populations per structure"
    )
    p.add_argument("--steps", type=int, default=500, metavar="N", help="simulation steps (500)")
    p.add_argument("--seeds", default="0", metavar="S,S", help="simulation seeds (0)")
    p.add_argument("--hindsight", action="store_true", help="add rows for the tasks each tree does")
    p.add_argument(
        "--teacher",
        nargs="?",
        const="smollm2-135m",
        default=None,
        metavar="MODEL",
        help="a model rephrases each technical prompt as the layman one (bare --teacher: the "
        "embedded smollm2-135m, offline); without it, layman prompts come from the templates "
        "of the task each tree accomplishes",
    )
    p.add_argument("--workers", type=int, default=None, metavar="N", help="processes (CPUs)")
    add_executor_arg(p)
    _common_args(p)
    p.set_defaults(func=_method_a)

    p = ds.add_parser("b", help="the paper's Method B: a teacher fills placeholder structures")
    p.add_argument("-n", type=int, required=True, metavar="N", help="accepted trees to write")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="JSONL file to write")
    p.add_argument("--teacher", default="smollm2-135m", metavar="MODEL", help="teacher model")
    p.add_argument("--filter", action="append", default=[], metavar="RULE", help="as for a")
    p.add_argument(
        "--attempts", type=int, default=3, metavar="K", help="teacher calls per structure"
    )
    p.add_argument("--max-structures", type=int, default=None, metavar="N", help="stop after N")
    p.add_argument("--steps", type=int, default=500, metavar="N", help="simulation steps (500)")
    p.add_argument("--seeds", default="0", metavar="S,S", help="simulation seeds (0)")
    _common_args(p)
    p.set_defaults(func=_method_b)

    p = ds.add_parser("enrich", help="append user examples with generated prompts")
    p.add_argument("file", metavar="FILE", help="the dataset to enrich")
    p.add_argument("--examples", required=True, metavar="EXAMPLES.json", help="task/tree pairs")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="JSONL file to write")
    p.add_argument("--steps", type=int, default=500, metavar="N", help="simulation steps (500)")
    p.add_argument("--seeds", default="0", metavar="S,S", help="simulation seeds (0)")
    p.add_argument("--agent", default=DEFAULT_AGENT, metavar="A", help="agent class")
    p.add_argument("--grammar", default=None, metavar="G", help="grammar (JSON or module:attr)")
    p.add_argument("--env", default="Foraging-v1", metavar="E", help="environment id")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run")
    p.set_defaults(func=_enrich)

    p = ds.add_parser(
        "simplify",
        help="cut each row's tree to the smallest one that does its task as well",
        description="Each row's tree cut down, one deleted child or unwrapped composite at a "
        "time, to the smallest tree that succeeds on as many of the seeds and scores within "
        "--tolerance of it (trainers.datasets.simplify). Simulations are cached in "
        "OUT.sims.jsonl, so --resume after a kill simulates nothing twice; OUT is written "
        "whole at the end.",
    )
    p.add_argument("file", metavar="FILE", help="rows (JSONL) with task and tree")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="JSONL file to write")
    p.add_argument("--env", default="Foraging-v1", metavar="E", help="environment id")
    p.add_argument("--seeds", default="0,1,2,3", metavar="S,S", help="training seeds (0,1,2,3)")
    p.add_argument(
        "--steps", type=int, default=None, metavar="N", help="simulation steps (the env's)"
    )
    p.add_argument(
        "--tolerance", type=float, default=0.02, metavar="X", help="score it may lose (0.02)"
    )
    p.add_argument("--workers", type=int, default=None, metavar="N", help="processes (CPUs)")
    p.add_argument("--resume", action="store_true", help="reuse OUT.sims.jsonl of a killed run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_simplify)

    p = ds.add_parser(
        "regularize",
        help="give sibling tasks trees built from each other's (renamed, composed)",
        description="Each task's tree replaced by one built from other tasks' trees where the "
        "simulator says it does the task as well (trainers.datasets.regularize): a family of "
        "tasks that differ only in their arguments (cover:north, cover:south) gets one tree, "
        "renamed; a task with a goal more than another task (X,avoid:hazard and X) gets X's "
        "tree behind that goal's branch. Every row of a changed task gets its new tree. "
        "Simulations are cached in OUT.sims.jsonl (--resume reuses them); OUT is written "
        "whole at the end.",
    )
    p.add_argument("file", metavar="FILE", help="rows (JSONL) with task and tree")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="JSONL file to write")
    p.add_argument("--env", default="Foraging-v1", metavar="E", help="environment id")
    p.add_argument("--seeds", default="0,1,2,3", metavar="S,S", help="training seeds (0,1,2,3)")
    p.add_argument(
        "--steps", type=int, default=None, metavar="N", help="simulation steps (the env's)"
    )
    p.add_argument(
        "--tolerance", type=float, default=0.02, metavar="X", help="score it may lose (0.02)"
    )
    p.add_argument("--no-compose", action="store_true", help="renaming within families only")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="processes (CPUs)")
    p.add_argument("--resume", action="store_true", help="reuse OUT.sims.jsonl of a killed run")
    p.set_defaults(func=_regularize)

    p = ds.add_parser("check", help="check rows and prompt overlap; exit 1 on problems")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_check)

    p = ds.add_parser("stats", help="describe a dataset (and draw histograms)")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--plot", metavar="OUT.png", default=None, help="write histograms as PNG")
    p.add_argument("--json", action="store_true", help="print the statistics as JSON")
    p.set_defaults(func=_stats)

    parser.set_defaults(func=lambda args: _help(parser))


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _search_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, default=500, metavar="N", help="simulation steps (500)")
    p.add_argument("--initial", type=int, default=None, metavar="N", help="trees sampled first")
    p.add_argument("--generations", type=int, default=None, metavar="N", help="generations")
    p.add_argument("--children", type=int, default=None, metavar="N", help="mutants per task")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="processes (CPUs)")
    add_executor_arg(p)
    p.add_argument(
        "--search-seeds", default=None, metavar="S,S", help="seeds every candidate runs on (0)"
    )
    p.add_argument(
        "--from-scratch",
        action="store_true",
        help="start from sampled trees only (default: the composed trees of the tasks too)",
    )


def _common_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed (0)")
    p.add_argument("--agent", default=DEFAULT_AGENT, metavar="A", help="agent class")
    p.add_argument("--grammar", default=None, metavar="G", help="grammar (JSON or module:attr)")
    p.add_argument("--env", default="Foraging-v1", metavar="E", help="environment id")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _config(args: argparse.Namespace, base: Any) -> Any:
    from dataclasses import replace

    changes = {"steps": args.steps, "executor": args.executor}
    for name in ("initial", "generations", "children", "workers"):
        value = getattr(args, name)
        if value is not None:
            changes[name] = value
    if args.search_seeds is not None:
        changes["seeds"] = _seeds(args.search_seeds, "--search-seeds")
    return replace(base, **changes)


def _search(args: argparse.Namespace) -> int:
    from pathlib import Path

    from trainers.datasets import tasks as T
    from trainers.datasets.io import JsonlWriter
    from trainers.datasets.recipe import composed_candidates, search_rows
    from trainers.datasets.search import Search, SearchConfig, reference_scores

    if args.n < 1:
        raise ConfigError(f"-n must be >= 1, got {args.n}")
    T.refuse_test([args.task], args.env, what="dataset")  # before the output file is made
    config = _config(args, SearchConfig(keep=args.n))
    out = Path(args.output)
    writer = JsonlWriter(out, resume=args.resume)  # refuses to overwrite before the search runs
    try:
        search = Search(
            [args.task],
            agent=args.agent,
            grammar=args.grammar,
            env=args.env,
            config=config,
            seed=args.seed,
            cache=out.with_name(out.name + ".cache.jsonl"),
            progress=not args.quiet,
            helpers=args.helpers,
            initial_trees=()
            if args.from_scratch
            else composed_candidates([args.task], args.env, args.agent, args.grammar),
        )
        result = search.run()
        name = search.tasks[0].name
        found = result.found[name]
        rows = search_rows(
            found,
            name,
            prompts_per_style=args.prompts,
            seed=args.seed,
            env=args.env,
            steps=config.steps,
            agent=args.agent,
            grammar=args.grammar or "default",
        )
        done = writer.done_keys
        writer.write_batch(r for r in rows if r["key"] not in done)
    finally:
        writer.close()
    ref = reference_scores(name, config.final_seeds, steps=config.steps, env=args.env)
    ref_text = f"{ref:.3f}" if ref is not None else "none"
    best = found[0].score if found else 0.0
    print(
        f"{name}: best {best:.3f} (reference tree {ref_text}) on seeds "
        f"{list(config.final_seeds)}; {len(found)} trees, {len(rows)} rows -> {out}; "
        f"{result.evaluated} trees, {result.simulations} simulations, {result.seconds:.0f} s",
        file=sys.stderr,
    )
    return 0


def _seeds(text: str, flag: str = "--seeds") -> tuple[int, ...]:
    """Simulation seeds from the command line: never the benchmark's evaluation seeds."""
    from sim.suites import check_train_seeds

    try:
        seeds = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"{flag} must be integers separated by commas, got {text!r}") from None
    if not seeds:
        raise ConfigError(f"{flag} needs at least one seed")
    check_train_seeds(seeds, what=flag)
    return seeds


def _method_a(args: argparse.Namespace) -> int:
    from trainers.datasets.method_a import method_a

    seeds = _seeds(args.seeds)  # before a teacher loads
    rephrase = None
    if args.teacher:
        from trainers.datasets.teacher import Teacher

        rephrase = Teacher(args.teacher).rephrase
    stats = method_a(
        args.n,
        args.output,
        seed=args.seed,
        rules=args.filter,
        agent=args.agent,
        grammar=args.grammar,
        env=args.env,
        steps=args.steps,
        seeds=seeds,
        attempts=args.attempts,
        rephrase=rephrase,
        hindsight=args.hindsight,
        resume=args.resume,
        progress=not args.quiet,
        workers=args.workers,
        executor=args.executor,
    )
    rules = ", ".join(
        f"{rule}: {passes / max(1, stats.candidates):.1%}"
        for rule, passes in stats.rule_passes.items()
    )
    print(
        f"{stats.accepted} trees accepted of {stats.candidates} candidates from "
        f"{stats.structures} structures ({stats.rate:.0f} candidates/s); {stats.rows} rows -> "
        f"{args.output}" + (f"; acceptance per rule: {rules}" if rules else ""),
        file=sys.stderr,
    )
    return 0 if stats.accepted >= args.n else 1


def _method_b(args: argparse.Namespace) -> int:
    from trainers.datasets.method_b import method_b
    from trainers.datasets.teacher import Teacher

    seeds = _seeds(args.seeds)  # before the teacher loads
    stats = method_b(
        args.n,
        args.output,
        Teacher(args.teacher, seed=args.seed),
        seed=args.seed,
        rules=args.filter,
        agent=args.agent,
        grammar=args.grammar,
        env=args.env,
        steps=args.steps,
        seeds=seeds,
        attempts=args.attempts,
        resume=args.resume,
        progress=not args.quiet,
        max_structures=args.max_structures,
    )
    print(
        f"{stats.accepted} trees accepted from {stats.structures} structures; "
        f"{stats.calls} teacher calls ({stats.failed_calls} failed, {stats.changed_structure} "
        f"changed the structure); {stats.rows} rows -> {args.output}",
        file=sys.stderr,
    )
    return 0 if stats.accepted >= args.n else 1


def _enrich(args: argparse.Namespace) -> int:
    from trainers.datasets.enrich import enrich

    added = enrich(
        args.file,
        args.examples,
        args.output,
        agent=args.agent,
        grammar=args.grammar,
        env=args.env,
        steps=args.steps,
        seeds=_seeds(args.seeds),
        resume=args.resume,
    )
    print(f"{added} rows added -> {args.output}", file=sys.stderr)
    return 0


def _simplify(args: argparse.Namespace) -> int:
    from trainers.datasets.io import read_rows, write_rows
    from trainers.datasets.simplify import simplify_rows

    out, sims, steps = _sims_for(args)
    try:
        rows = read_rows(args.file)
        new, done = simplify_rows(
            rows,
            env=args.env,
            seeds=_seeds(args.seeds),
            steps=steps,
            tolerance=args.tolerance,
            sims=sims,
            progress=not args.quiet,
        )
    finally:
        sims.close()
    write_rows(out, new)
    before = sum(d.original_nodes for d in done)
    after = sum(d.nodes for d in done)
    changed = len({d.original for d in done if d.changed})
    print(
        f"{len(rows)} rows -> {len(new)} rows ({changed} trees simplified; nodes {before} -> "
        f"{after}) -> {out}",
        file=sys.stderr,
    )
    return 0


def _sims_for(args: argparse.Namespace) -> tuple[Path, Any, int]:
    """``dataset simplify|regularize``'s output path, cached :class:`Simulations` and steps."""
    import sim
    from trainers.datasets.search import Simulations

    if args.env not in sim.registry:
        raise ConfigError(f"unknown environment {args.env!r}; see `minions env list`")
    out = Path(args.output)
    cache = out.with_name(out.name + ".sims.jsonl")
    if out.exists() and not args.resume:
        raise ConfigError(f"{out} exists; pass --resume or choose another --output")
    if cache.exists() and not args.resume:
        cache.unlink()
    steps = args.steps if args.steps is not None else int(sim.registry[args.env].make().steps)
    return out, Simulations(env=args.env, steps=steps, workers=args.workers, cache=cache), steps


def _regularize(args: argparse.Namespace) -> int:
    from trainers.datasets.io import read_rows, write_rows
    from trainers.datasets.regularize import regularize_rows

    out, sims, steps = _sims_for(args)
    try:
        rows = read_rows(args.file)
        new, done = regularize_rows(
            rows,
            env=args.env,
            seeds=_seeds(args.seeds),
            steps=steps,
            tolerance=args.tolerance,
            sims=sims,
            compose_goals=not args.no_compose,
        )
    finally:
        sims.close()
    write_rows(out, new)
    for d in sorted(done.values(), key=lambda d: d.task):
        if d.changed:
            print(
                f"  {d.task}: {d.source} (success {d.original_success_rate:.2f} -> "
                f"{d.success_rate:.2f}, score {d.original_score:.3f} -> {d.score:.3f})",
                file=sys.stderr,
            )
    changed = sum(d.changed for d in done.values())
    print(
        f"{len(rows)} rows -> {len(new)} rows ({changed} of {len(done)} tasks got a shared "
        f"tree) -> {out}",
        file=sys.stderr,
    )
    return 0


def _task_list(text: str) -> tuple[str, ...]:
    """Tasks from the command line: ``a,b``, or ``a; b,c`` where a task is a composition with
    commas (as the trainers' list flags)."""
    sep = ";" if ";" in text else ","
    return tuple(x.strip() for x in text.split(sep) if x.strip())


def _recipe(args: argparse.Namespace) -> int:
    from trainers.datasets.recipe import Recipe, build_default

    base = Recipe()
    recipe = Recipe(
        source="compose" if args.name == "compose" else "search",
        seed_composed=not args.from_scratch,
        seed=args.seed,
        trees=args.trees,
        prompts=args.prompts,
        dev=_task_list(args.dev) if args.dev is not None else None,
        exclude=_task_list(args.exclude),
        cover=args.cover,
        min_success=args.min_success,
        simplify=args.simplify,
        env=args.env,
        search=_config(args, base.search),
    )
    summary = build_default(args.output, recipe, progress=not args.quiet, resume=args.resume)
    print(f"{'task':34s} {'split':5s} {'best':>6s} {'ref':>6s}  trees")
    for name, info in summary["tasks"].items():
        ref = "" if info["reference"] is None else f"{info['reference']:.3f}"
        best = "" if info["best"] is None else f"{info['best']:.3f}"
        print(f"{name:34s} {info['split']:5s} {best:>6s} {ref:>6s}  {len(info['trees'])}")
    for name, leaks in summary["leaks"].items():
        solved = sorted({s for leak in leaks for s in leak["solves"]})
        print(f"dropped {len(leaks)} tree(s) of {name}: they do test task(s) {', '.join(solved)}")
    print(
        f"train {summary['train_rows']} rows, dev {summary['dev_rows']} rows in {args.output}; "
        f"{summary['trees_evaluated']} trees, {summary['simulations']} simulations, "
        f"{summary['search_seconds']} s"
    )
    return 0


def _check(args: argparse.Namespace) -> int:
    from trainers.datasets.check import check_files

    report = check_files(args.files)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(report.summary())
    return 0 if report.ok else 1


def _stats(args: argparse.Namespace) -> int:
    from trainers.datasets.stats import plot, stats, summary

    data = stats(args.file)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(summary(data))
    if args.plot:
        plot(args.file, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr)
    return 0
