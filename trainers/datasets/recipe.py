"""Search results to rows, and the default dataset recipe (the trainer's training set).

:func:`search_rows` pairs each tree a search found for a task with prompts for that task in all
three styles (:mod:`trainers.datasets.templates`; distinct prompts across the task's trees).

:func:`build_default` is ``minions dataset recipe default -o DIR``: one search over every
train task of the environment (the registered tasks no benchmark suite holds out,
:func:`sim.suites.train_tasks`) except the excluded ones (or, with ``source="compose"``,
``minions dataset recipe compose``, the readable trees of :mod:`.compose`), a few distinct good
trees per task,
several prompts per style, split into ``train.jsonl`` and ``dev.jsonl`` by task (dev tasks never
appear in train), plus ``search.json`` (per task: best score, the hand-written reference tree's
score on the same seeds, trees found) and ``cache.jsonl`` (every simulation, so a killed build
resumes without simulating again and writes the same files).

A recipe never asks for evaluation data: a test task among its dev tasks (or in the task list
given to :func:`split_tasks`, :func:`search_rows`, :func:`composed_candidates`) and seeds in the
evaluation range (its search's ``seeds``, ``select_seeds``, ``final_seeds``) are a
:class:`~minions.ConfigError` when the recipe is built, naming the task or the seeds.
"""

from __future__ import annotations

import json
import time
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from minions import ConfigError

from . import tasks as T
from .compose import candidates, compose, has_composer
from .io import JsonlWriter
from .rows import make_row, tree_id
from .search import Found, Search, SearchConfig, Simulations, reference_scores
from .templates import STYLES, prompts_for


def task_seed(seed: int, name: str) -> int:
    """A seed of its own for each (run seed, name): prompts for a task and style, e.g."""
    return (seed * 1_000_003 + zlib.crc32(name.encode("utf-8"))) % 2**31


def search_rows(
    found: Sequence[Found],
    task: str,
    *,
    prompts_per_style: int = 2,
    seed: int = 0,
    env: str = "Foraging-v1",
    steps: int = 500,
    agent: str | None = None,
    grammar: str = "default",
    method: str = "search",
) -> list[dict[str, Any]]:
    """Rows for the trees ``found`` for ``task``: ``prompts_per_style`` prompts per style each,
    different prompts for different trees (``agent``: the environment's robot by default). A
    test task is a :class:`~minions.ConfigError`."""
    T.refuse_test([task], env, what="dataset")
    if not found:  # no tree for the task (none succeeded): no rows, and no prompts to write
        return []
    t = T.get_task(task, env)
    agent = agent or T.agent_of(env)
    rows = []
    k = max(1, prompts_per_style)
    for style in STYLES:
        pool = prompts_for(
            t, style, k * len(found), env=env, seed=task_seed(seed, f"{task}/{style}")
        )
        if not pool:
            raise ConfigError(f"no {style} prompt for task {task!r} passes the leakage check")
        for i, f in enumerate(found):
            for j in range(k):
                prompt = pool[(i * k + j) % len(pool)]
                rows.append(
                    make_row(
                        tree=f.xml,
                        task=task,
                        style=style,
                        prompt=prompt,
                        method=method,
                        env=env,
                        steps=steps,
                        seeds=f.seeds,
                        metrics=f.metrics,
                        key=f"{method}/{task}/{tree_id(f.xml)}/{style}/{j}",
                        agent=agent,
                        grammar=grammar,
                    )
                )
    return rows


@dataclass(frozen=True)
class Recipe:
    """The default recipe's settings (``minions dataset recipe default``)."""

    seed: int = 0
    trees: int = 3
    """distinct trees per task"""
    prompts: int = 2
    """prompts per style per tree"""
    dev: tuple[str, ...] | None = None
    """dev tasks (None: ``dev_count`` of the non-paper tasks, drawn with the seed)"""
    dev_count: int = 2
    exclude: tuple[str, ...] = ()
    """task compositions left out entirely (neither train nor dev)"""
    cover: bool = False
    """add every composition of the environment's goal vocabulary that no suite holds out
    (:func:`~trainers.datasets.tasks.cover_tasks`), registered or not; the simulator keeps the
    doable ones (a task whose trees all fail gets no rows)"""
    min_success: float = 0.0
    """keep only trees whose exact success rate on the final seeds reaches this (0: keep the
    best trees found, successful or not)"""
    simplify: bool = False
    """cut each found tree to the smallest one that succeeds on as many of the final seeds and
    scores within ``simplify_tolerance`` of it (:mod:`trainers.datasets.simplify`), before the
    rows are written (their metrics are the simplified tree's)"""
    simplify_tolerance: float = 0.02
    env: str = "Foraging-v1"
    source: str = "search"
    """where trees come from: ``search`` (simulator-guided search) or ``compose`` (readable trees
    composed from each task's goals, :mod:`trainers.datasets.compose`; simulated on the search's
    final seeds and steps)"""
    seed_composed: bool = True
    """with ``source="search"``: start the search from the composed trees too"""
    search: SearchConfig = field(
        default_factory=lambda: SearchConfig(initial=600, generations=30, children=24, keep=3)
    )
    """the search (its seeds are checked there: none in the evaluation range)"""

    def __post_init__(self) -> None:
        if self.source not in ("search", "compose"):
            raise ConfigError(f"recipe source must be search or compose, not {self.source!r}")
        if self.source == "compose" and not has_composer(self.env):
            raise ConfigError(
                f"{self.env} has no composer of readable trees (Env.composed_trees): use the "
                "default recipe (the simulator-guided search)"
            )
        if self.dev is not None:
            T.refuse_test(list(self.dev), self.env, what="the recipe's dev")
        if not 0.0 <= self.simplify_tolerance <= 1.0:
            raise ConfigError(
                f"simplify_tolerance must be in [0, 1], got {self.simplify_tolerance}"
            )


def composed_candidates(
    tasks: Sequence[str], env: str, agent: Any = None, grammar: Any = None
) -> list[str]:
    """Every composed tree (:func:`.compose.candidates`) of ``tasks`` that the grammar accepts;
    none for an agent that lacks the primitives they are made of."""
    from minions import Validator, parse_xml

    from .search import resolve

    T.refuse_test(list(tasks), env, what="dataset search")
    _, gram, prims = resolve(agent, grammar, env)
    validator = Validator(gram, prims)
    out: list[str] = []
    for name in tasks:
        try:
            out += candidates(name, prims, env)
        except ConfigError:  # no composer, or the agent lacks a primitive the trees need
            continue
    return [x for x in dict.fromkeys(out) if validator.validate(parse_xml(x)).valid]


def split_tasks(names: Sequence[str], recipe: Recipe) -> tuple[list[str], list[str]]:
    """``(train, dev)`` task names; a test task among ``names`` is a
    :class:`~minions.ConfigError` (pass :func:`~trainers.datasets.tasks.train_tasks`)."""
    excluded = {T.get_task(e, recipe.env).name for e in recipe.exclude}
    names = [n for n in names if n not in excluded]
    T.refuse_test(names, recipe.env, what="dataset recipe")
    if recipe.dev is not None:
        dev = [T.get_task(d, recipe.env).name for d in recipe.dev]
        missing = [d for d in dev if d not in names]
        if missing:
            raise ConfigError(f"dev task(s) {', '.join(missing)} not among the tasks")
    else:
        from sim.suites import suites_of

        paper = {i.task.name for s in suites_of(recipe.env) for i in s.tasks if i.kind == "paper"}
        pool = [n for n in names if n not in paper]  # the paper's tasks are always trained
        rng = np.random.default_rng(recipe.seed)
        count = min(recipe.dev_count, max(0, len(pool) - 1))
        dev = sorted(str(x) for x in rng.choice(pool, size=count, replace=False)) if count else []
    train = [n for n in names if n not in dev]
    if not train:
        raise ConfigError("no task is left for training")
    return train, dev


def build_default(
    out: str | Path,
    recipe: Recipe | None = None,
    *,
    progress: bool = True,
    resume: bool = False,
) -> dict[str, Any]:
    """Build the default dataset into ``out`` (see the module docstring); returns the summary."""
    recipe = recipe or Recipe()
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    if not resume and any((folder / f).exists() for f in ("train.jsonl", "dev.jsonl")):
        raise ConfigError(f"{folder} already holds a dataset; pass --resume or choose another")
    names = [t.name for t in T.train_tasks(recipe.env)]
    if recipe.cover:
        names += [t.name for t in T.cover_tasks(recipe.env) if t.name not in names]
    train, dev = split_tasks(names, recipe)
    config = replace(recipe.search, keep=recipe.trees)
    start = time.perf_counter()
    if recipe.source == "compose":
        sims = _dataset_sims(recipe, config, folder)
        found_by_task = compose(
            [*train, *dev],
            env=recipe.env,
            seeds=config.final_seeds,
            steps=config.steps,
            keep=recipe.trees,
            sims=sims,
        )
        evaluated, simulations = len(sims.memo) // len(config.final_seeds), sims.simulated
        sims.close()
    else:
        search = Search(
            [*train, *dev],
            env=recipe.env,
            config=config,
            seed=recipe.seed,
            cache=folder / "cache.jsonl",
            progress=progress,
            initial_trees=composed_candidates([*train, *dev], recipe.env)
            if recipe.seed_composed
            else (),
        )
        result = search.run()
        found_by_task = result.found
        evaluated, simulations = result.evaluated, result.simulations
    if recipe.simplify:
        found_by_task = _simplified(found_by_task, recipe, config, folder, progress)
    summary: dict[str, Any] = {
        "recipe": {**asdict(recipe), "search": asdict(config)},
        "train_tasks": train,
        "dev_tasks": dev,
        "trees_evaluated": evaluated,
        "simulations": simulations,
        "search_seconds": round(time.perf_counter() - start, 1),
        "tasks": {},
        "leaks": {},
    }
    for name, found in found_by_task.items():
        kept = []
        for f in found:
            solved = T.solved_tests(f.metrics, recipe.env)
            if solved:
                summary["leaks"].setdefault(name, []).append({"tree": f.xml, "solves": solved})
            elif f.success_rate >= recipe.min_success:
                kept.append(f)
        found_by_task[name] = kept
    for split, names_ in (("train", train), ("dev", dev)):
        rows: list[dict[str, Any]] = []
        for name in names_:
            found = found_by_task.get(name, [])
            rows += search_rows(
                found,
                name,
                prompts_per_style=recipe.prompts,
                seed=recipe.seed,
                env=recipe.env,
                steps=config.steps,
                method=recipe.source,
            )
            ref = reference_scores(name, config.final_seeds, steps=config.steps, env=recipe.env)
            summary["tasks"][name] = {
                "split": split,
                "best": found[0].score if found else None,
                "reference": ref,
                "trees": [{"score": f.score, "nodes": f.nodes, "tree": f.xml} for f in found],
            }
        with JsonlWriter(folder / f"{split}.jsonl", resume=True) as writer:
            done = writer.done_keys
            writer.write_batch(r for r in rows if r["key"] not in done)
        summary[f"{split}_rows"] = len(rows)
    (folder / "search.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def _dataset_sims(recipe: Recipe, config: SearchConfig, folder: Path) -> Simulations:
    """The simulations of a recipe's trees, cached in the dataset folder's ``cache.jsonl``."""
    return Simulations(
        env=recipe.env,
        steps=config.steps,
        workers=config.workers,
        executor=config.executor,
        cache=folder / "cache.jsonl",
    )


def _simplified(
    found_by_task: dict[str, list[Found]],
    recipe: Recipe,
    config: SearchConfig,
    folder: Path,
    progress: bool,
) -> dict[str, list[Found]]:
    """Each task's found trees simplified on the final seeds (the rows' seeds), duplicates
    dropped, ranked again by score then size."""
    from .simplify import simplify

    pairs = [(name, f.xml) for name, found in found_by_task.items() for f in found]
    sims = _dataset_sims(recipe, config, folder)
    try:
        done = iter(
            simplify(
                pairs,
                env=recipe.env,
                seeds=config.final_seeds,
                steps=config.steps,
                tolerance=recipe.simplify_tolerance,
                sims=sims,
                progress=progress,
            )
        )
    finally:
        sims.close()
    out: dict[str, list[Found]] = {}
    for name, found in found_by_task.items():
        kept: dict[str, Found] = {}
        for f in found:
            d = next(done)
            new = f
            if d.changed:
                new = Found(
                    task=name,
                    xml=d.xml,
                    score=d.score,
                    success_rate=d.success_rate,
                    seeds=d.seeds,
                    metrics=d.metrics,
                    nodes=d.nodes,
                    search_score=f.search_score,
                )
            kept.setdefault(new.xml, new)
        out[name] = sorted(kept.values(), key=lambda f: (-f.score, f.nodes, f.xml))
    return out
