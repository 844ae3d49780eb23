"""Running the grid: plan the cells, skip the finished ones, generate, simulate, append.

Work goes model by model (one backend load each), condition by condition, and block by block
(one shot count and style: every task and trial of it): the block's trees are generated, the
valid ones simulated over every seed in one parallel :func:`sim.evaluate` call, and the block's
rows appended to ``DIR/trials.jsonl``. An interrupted run loses at most the block in flight;
the next run skips every cell that has a row.
"""

from __future__ import annotations

import gc
import importlib
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from minions import ConfigError, Generation, TreeGenerator, Validator, load_grammar, to_xml
from minions.generation.prompts import STYLES

from . import shots as shot_pool
from .config import CONDITIONS, ExperimentConfig, ModelSpec, PromptFile, TaskPrompts
from .store import TrialLog, read_run, trial_key, write_run

HALLUCINATION = "unknown-primitive"
"""The validator's issue code for a leaf naming a primitive the agent does not have."""


@dataclass(frozen=True)
class Cell:
    """One trial of the grid (``style`` is a prompt register of a suite's task)."""

    model: ModelSpec
    condition: str
    task: TaskPrompts
    style: str
    shots: int
    trial: int

    @property
    def prompt(self) -> str:
        return self.task.prompts[self.style]

    @property
    def generation_style(self) -> str:
        """How the shots are phrased: the register when it is a prompt style, else layman."""
        return self.style if self.style in STYLES else "layman"

    def key(self) -> tuple[Any, ...]:
        return trial_key(
            {
                "model": self.model.name,
                "condition": self.condition,
                "task": self.task.name,
                "style": self.style,
                "shots": self.shots,
                "trial": self.trial,
                "prompt": self.prompt,
            }
        )


@dataclass
class Plan:
    """The checked inputs of a run and the cells still to do."""

    config: ExperimentConfig
    prompt_file: PromptFile
    tasks: tuple[TaskPrompts, ...]
    models: tuple[ModelSpec, ...]
    cells: list[Cell]
    pending: list[Cell]
    fingerprints: dict[str, str] = field(default_factory=dict)


@dataclass
class RunSummary:
    """What one call of :func:`run_experiment` did."""

    directory: str
    cells: int
    skipped: int
    ran: int
    seconds: float
    trials: list[dict[str, Any]] = field(default_factory=list)


def _metric_names(config: ExperimentConfig) -> set[str]:
    """The metric keys the environment reports, from a two-step simulation of a sampled tree."""
    import sim
    from minions import load_agent, primitives_of, sample_trees

    grammar = load_grammar(config.grammar)
    primitives = primitives_of(load_agent(config.agent))
    tree = sample_trees(1, seed=0, grammar=grammar, primitives=primitives)[0].tree
    try:
        metrics = sim.simulate(tree, env=config.env, seed=0, steps=2)
    except Exception as exc:
        raise ConfigError(
            f"environment {config.env!r} cannot run a tree of agent {config.agent!r}: {exc}"
        ) from None
    return {k for k, v in metrics.items() if isinstance(v, int | float) and not isinstance(v, bool)}


def plan(config: ExperimentConfig) -> Plan:
    """Check everything and list the cells; raises :class:`ConfigError` before any work."""
    import sim

    if config.env not in sim.registry:
        raise ConfigError(
            f"unknown environment {config.env!r}; registered: {', '.join(sim.list_envs())}"
        )
    if config.suite is not None:
        prompt_file = _suite_prompts(config)
        styles: tuple[str, ...] = config.registers or tuple(
            dict.fromkeys(r for t in prompt_file.tasks.values() for r in t.prompts)
        )
    else:
        prompt_file = PromptFile.load(config.prompts)
        styles = config.styles
    names = config.tasks or tuple(prompt_file.tasks)
    unknown = [t for t in names if t not in prompt_file.tasks]
    if unknown:
        raise ConfigError(
            f"tasks {unknown} are not in prompt file {prompt_file.path!r}; "
            f"it has: {', '.join(prompt_file.tasks)}"
        )
    tasks = tuple(prompt_file.tasks[t] for t in names)
    for task in tasks:
        missing = [s for s in styles if s not in task.prompts]
        if missing and config.suite is None:
            raise ConfigError(
                f"prompt file {prompt_file.path!r}: task {task.name!r} has no prompt for "
                f"styles {missing} (it has {', '.join(task.prompts)}); pass --styles"
            )
    known = _metric_names(config)
    for task in tasks:
        bad = [m for m in task.success if m not in known]
        if bad:
            raise ConfigError(
                f"prompt file {prompt_file.path!r}: task {task.name!r} names metrics {bad} that "
                f"{config.env} does not report; it reports: {', '.join(sorted(known))}"
            )
    models = tuple(
        ModelSpec.parse(m, config.conditions, config.backend, env=config.env) for m in config.models
    )
    seen: set[tuple[str, str]] = set()
    for spec in models:
        spec.check_installed()
        for condition in spec.conditions:
            if (spec.name, condition) in seen:
                raise ConfigError(f"model {spec.name!r} under {condition!r} is listed twice")
            seen.add((spec.name, condition))
    cells = [
        Cell(spec, condition, task, style, shots, trial)
        for spec in models
        for condition in spec.conditions
        for shots in config.shots
        for style in styles
        for task in tasks
        if style in task.prompts
        for trial in range(config.trials)
    ]
    fingerprints = {spec.name: spec.fingerprint() for spec in models}
    done = TrialLog.peek(config.out)
    pending = [c for c in cells if not _done(done.get(c.key()), fingerprints[c.model.name])]
    return Plan(config, prompt_file, tasks, models, cells, pending, fingerprints)


def _suite_prompts(config: ExperimentConfig) -> PromptFile:
    """A suite's split as a prompt file: each task's hand-written prompts by register."""
    from sim.suites import get_suite

    suite = get_suite(config.suite or "")
    if config.split == "train":
        return train_split_prompts(suite)
    tasks = {
        t.name: TaskPrompts(t.name, t.task.metrics, {p.register: p.text for p in t.prompts})
        for t in suite.split(config.split)
    }
    return PromptFile(f"suite {suite.name} ({config.split})", tasks)


TRAIN_SPLIT_PROMPT_SEED = 424_242
"""The template seed of the train split's prompts: a namespace of its own (``eval/...``), not the
seeds the dataset recipes and RFT phrase their rows with, so the prompts are rarely a training
row's text (a trained model's dataset may still hold one; the train split measures that trained
tasks were kept, not generalisation: the test split does)."""


def train_split_prompts(suite: Any) -> PromptFile:
    """A suite's train split as a prompt file: one template prompt per style per task (the
    train tasks have no hand-written prompts), seeded per (task, style)."""
    from trainers.datasets.recipe import task_seed
    from trainers.datasets.templates import STYLES as TEMPLATE_STYLES
    from trainers.datasets.templates import prompts_for

    tasks = {}
    for t in suite.split("train"):
        prompts = {}
        for style in TEMPLATE_STYLES:
            seed = task_seed(TRAIN_SPLIT_PROMPT_SEED, f"eval/{t.name}/{style}")
            found = prompts_for(t.task, style, 1, env=suite.env, seed=seed)
            if found:
                prompts[style] = found[0]
        tasks[t.name] = TaskPrompts(t.name, t.task.metrics, prompts)
    return PromptFile(f"suite {suite.name} (train, template prompts)", tasks)


def _check_settings(config: ExperimentConfig, previous: Mapping[str, Any]) -> None:
    old = previous.get("settings")
    if not old:
        return
    new = config.settings()
    diff = {k: (old[k], v) for k, v in new.items() if k in old and old[k] != v}
    if diff:
        said = "; ".join(f"{k}: {a!r} there, {b!r} now" for k, (a, b) in diff.items())
        raise ConfigError(
            f"{config.out} holds a run with other settings ({said}); rows with different "
            "settings cannot share one table: use the same settings or a new -o DIR"
        )


def _scorer(task: str, env: str) -> Callable[[Mapping[str, Any]], float | None]:
    """The task's continuous score in [0, 1] from one seed's metrics (None when unknown)."""
    get_task: Any = getattr(importlib.import_module("sim.tasks"), "get_task", None)
    # the exact score (goals minus side effects), the reward the trainers optimise
    spec = None
    if get_task is not None:
        try:
            spec = get_task(task, env=env)
        except Exception:
            spec = None

    def score(metrics: Mapping[str, Any]) -> float | None:
        if spec is not None:
            return float(spec.score(metrics))
        value = metrics.get("task_score", {})
        if isinstance(value, Mapping) and task in value:
            return float(value[task])
        return None

    return score


def _rules(task: str, env: str) -> Callable[[Mapping[str, Any]], tuple[bool, bool]]:
    """(exact success, paper success) of one seed's metrics; (False, False) for a task the
    environment cannot name."""
    from sim.tasks import get_task

    try:
        spec = get_task(task, env=env)
    except ConfigError:
        return lambda _m: (False, False)
    return lambda m: (bool(spec.exact_success(m)), bool(spec.paper_success(m)))


def _load_backend(spec: ModelSpec) -> Any:
    from minions import load_backend

    if spec.backend == "openai":
        return load_backend("openai", spec.model, base_url=spec.base_url)
    return load_backend(spec.backend, spec.model)


def _generator(backend: Any, condition: str, config: ExperimentConfig) -> TreeGenerator:
    return TreeGenerator(
        backend,
        agent=config.agent,
        grammar=config.grammar,
        prompt_format=config.prompt_format,
        env=config.env,  # the system prompt describes the experiment's world
        **CONDITIONS[condition],
    )


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("minions")
    except PackageNotFoundError:
        return "unknown"


def _row(
    cell: Cell,
    gen: Generation,
    syntax: Validator,
    config: ExperimentConfig,
    fingerprint: str,
    backend: str,
    prompt_format: str | None = None,
    model_penalty: float | None = None,
) -> dict[str, Any]:
    p = config.params(cell.trial, model_penalty)
    tree = gen.tree
    valid = gen.valid and tree is not None
    row: dict[str, Any] = {
        "model": cell.model.name,
        "model_id": fingerprint,
        "backend": backend,
        "condition": cell.condition,
        "task": cell.task.name,
        "task_metrics": list(cell.task.success),
        "style": cell.style,
        "shots": cell.shots,
        "trial": cell.trial,
        "prompt": cell.prompt,
        "tree": to_xml(tree, pretty=False) if valid and tree is not None else gen.xml,
        "parsed": tree is not None,
        "valid": valid,
        "syntax_valid": tree is not None and syntax.validate(tree).valid,
        "hallucinated": any(i.code == HALLUCINATION for i in gen.report.issues),
        "issues": [str(i) for i in gen.report.issues][:20],
        "reason": gen.reason,
        "constrained": gen.constrained,
        **({"goals": gen.extra["goals"]} if "goals" in gen.extra else {}),
        "decoding": {
            "temperature": p.temperature,
            "top_p": p.top_p,
            "top_k": p.top_k,
            "seed": p.seed,
            "max_tokens": p.max_tokens,
            "repetition_penalty": p.repetition_penalty,
            "prompt_format": prompt_format or config.prompt_format,
            "grammar": CONDITIONS[cell.condition]["constrain"],
        },
        "finish_reason": gen.finish_reason,
        "tokens_generated": gen.tokens_generated,
        "tokens_forced": gen.tokens_forced,
        "prompt_tokens": gen.prompt_tokens,
        "gen_seconds": round(gen.seconds, 3),
        "env": config.env,
        "steps": config.steps,
        "seeds": list(config.seed_list),
        "metrics": [],
        "scores": [],
        "score": [],
        "exact": [],
        "paper_success": [],
        "sim_errors": [],
        "minions_version": _version(),
    }
    if config.suite is not None:
        from sim.suites import get_suite

        item = get_suite(config.suite).get(cell.task.name)
        row |= {"suite": config.suite, "split": item.split, "task_kind": item.kind}
        row["register"] = cell.style
        # a model `minions train adapt` adapted to this task (from its spec, never its prompts)
        row["adapted"] = cell.task.name in adapted_tasks(cell.model.model)
    if not valid:
        row["text"] = gen.text[:4000]
        n = len(config.seed_list)
        row |= {"score": [0.0] * n, "exact": [False] * n, "paper_success": [False] * n}
    return row


def adapted_tasks(model: str) -> frozenset[str]:
    """The tasks a trained model was adapted to by ``minions train adapt`` (its
    ``minions.json``'s ``adapted_tasks``); none for any other model."""
    import json

    meta = Path(model) / "minions.json"
    if not meta.is_file():
        return frozenset()
    try:
        listed = json.loads(meta.read_text()).get("adapted_tasks", [])
        return frozenset(str(t) for t in listed)
    except (OSError, ValueError, AttributeError):
        return frozenset()


def _simulate(rows: list[dict[str, Any]], config: ExperimentConfig) -> None:
    """Fill ``metrics`` (one dict per seed) and ``scores`` of the valid rows, in parallel."""
    import sim
    from sim.batch import check_executor

    recipes = [
        sim.Recipe(row["tree"], env=config.env, seed=seed, params={"steps": config.steps})
        for row in rows
        if row["valid"]
        for seed in config.seed_list
    ]
    if not recipes:
        return
    started = time.perf_counter()
    results = iter(
        sim.evaluate(
            recipes,
            workers=config.workers,
            executor=check_executor(config.executor),
            progress=False,
        )
    )
    per = (time.perf_counter() - started) / len(recipes)
    for row in rows:
        if not row["valid"]:
            continue
        score = _scorer(row["task"], config.env)
        rules = _rules(row["task"], config.env)
        for seed in config.seed_list:
            result = next(results)
            if result.metrics is None:
                row["metrics"].append(None)
                row["scores"].append(None)
                row["score"].append(0.0)
                row["exact"].append(False)
                row["paper_success"].append(False)
                row["sim_errors"].append(f"seed {seed}: {result.error}")
            else:
                row["metrics"].append(result.metrics)
                value = score(result.metrics)
                row["scores"].append(value)
                row["score"].append(value or 0.0)
                exact, paper = rules(result.metrics)
                row["exact"].append(exact)
                row["paper_success"].append(paper)
        row["sim_seconds"] = round(per * len(config.seed_list), 3)


def _shot_options(the_plan: Plan, say: Callable[[str], None]) -> dict[str, list[Any]]:
    """Per suite task, the shots that never give its answer (simulated once per run)."""
    from sim.suites import get_suite
    from sim.tasks import get_task

    config = the_plan.config
    suite = get_suite(config.suite or "")
    need = max(config.shots)
    if need == 0:
        return {}
    say(f"checking shot examples against {len(the_plan.tasks)} tasks (simulations)")
    tasks = [get_task(t.name, env=config.env) for t in the_plan.tasks]
    options = shot_pool.usable(
        shot_pool.pool(suite),
        tasks,
        env=config.env,
        seeds=config.seed_list,
        steps=config.steps,
        workers=config.workers,
        executor=config.executor,
    )
    short = [name for name, v in options.items() if len(v) < need]
    if short:
        raise ConfigError(f"{need}-shot trials need {need} usable shots; too few for {short}")
    return options


def _write_floors(the_plan: Plan, say: Callable[[str], None]) -> None:
    """The split's floors and ceiling (``DIR/floors.json``), once per settings."""
    import json

    from sim.suites import get_suite

    from .floors import compute_floors

    config = the_plan.config
    path = config.out / "floors.json"
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except ValueError:
            old = {}
        if old.get("seeds") == list(config.seed_list) and old.get("steps") == config.steps:
            return
    say("computing the floors (best constant tree, random trees) and the oracle ceiling")
    floors = compute_floors(
        get_suite(config.suite or ""),
        config.split,
        seeds=config.seed_list,
        steps=config.steps,
        workers=config.workers,
        executor=config.executor,
    )
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(floors, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)


def _done(row: Mapping[str, Any] | None, fingerprint: str) -> bool:
    """A row counts when its model is the same file and its simulations ran."""
    if row is None or row.get("model_id") != fingerprint:
        return False
    metrics = row.get("metrics") or []
    return not row.get("valid") or any(m is not None for m in metrics)


def run_experiment(
    config: ExperimentConfig, *, log: Callable[[str], None] | None = None
) -> RunSummary:
    """Run every cell of the grid that ``config.out`` does not hold yet; return what was done."""
    say = log or (lambda _text: None)
    started = time.perf_counter()
    the_plan = plan(config)
    previous = read_run(config.out)
    _check_settings(config, previous)
    config.out.mkdir(parents=True, exist_ok=True)
    trials = TrialLog(config.out)
    pending = the_plan.pending
    skipped = len(the_plan.cells) - len(pending)
    say(
        f"{len(the_plan.cells)} trials in the grid, {skipped} already in {trials.path}, "
        f"{len(pending)} to run"
    )
    runs = list(previous.get("runs", []))
    record: dict[str, Any] = {
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "models": [m.name for m in the_plan.models],
        "conditions": list(config.conditions),
        "trials_run": 0,
    }
    meta = {
        "settings": {**previous.get("settings", {}), **config.settings()},
        "prompts": the_plan.prompt_file.path,
        "runs": [*runs, record],
    }
    write_run(config.out, meta)
    new_rows: list[dict[str, Any]] = []
    shot_options = _shot_options(the_plan, say) if config.suite and pending else {}
    if config.suite:
        _write_floors(the_plan, say)  # once per settings; a deleted floors.json is rewritten
    from tqdm import tqdm

    bar = tqdm(total=len(pending), desc="trials", unit="trial", disable=not config.progress)
    try:
        for spec in the_plan.models:
            mine = [c for c in pending if c.model is spec]
            if not mine:
                continue
            bar.set_postfix_str(f"loading {spec.name}")
            backend = _load_backend(spec)
            fingerprint = the_plan.fingerprints[spec.name]
            try:
                for condition in spec.conditions:
                    todo = [c for c in mine if c.condition == condition]
                    if not todo:
                        continue
                    generator = _generator(backend, condition, config)
                    syntax = Validator(generator.grammar)
                    blocks: dict[tuple[int, str], list[Cell]] = {}
                    for cell in todo:
                        blocks.setdefault((cell.shots, cell.style), []).append(cell)
                    for (shots, style), block in blocks.items():
                        bar.set_postfix_str(f"{spec.name} {condition} {shots}-shot {style}")
                        rows = []
                        for cell in block:
                            used: list[shot_pool.Shot] = []
                            if config.suite is not None:
                                used = shot_pool.choose(
                                    shot_options,
                                    cell.task.name,
                                    shots,
                                    f"{cell.task.name}/{cell.style}/{shots}/{cell.trial}"
                                    f"/{config.sample_seed}",
                                )
                                generator.set_examples(shot_pool.example_set(used))
                            gen = generator.generate(
                                cell.prompt,
                                style=cell.generation_style,
                                shots=shots,
                                params=config.params(
                                    cell.trial, generator.params.repetition_penalty
                                ),
                            )
                            rows.append(
                                _row(
                                    cell,
                                    gen,
                                    syntax,
                                    config,
                                    fingerprint,
                                    getattr(backend, "name", spec.backend),
                                    generator.prompt_format,
                                    generator.params.repetition_penalty,
                                )
                            )
                            if config.suite is not None:
                                rows[-1]["shots_used"] = [u.to_dict() for u in used]
                            bar.update(1)
                        _simulate(rows, config)
                        stamp = datetime.now(UTC).isoformat(timespec="seconds")
                        for row in rows:
                            row["time"] = stamp
                        trials.append(rows)
                        new_rows.extend(rows)
                        record["trials_run"] = len(new_rows)
                        write_run(config.out, meta)
            finally:
                close = getattr(backend, "close", None)
                if callable(close):
                    close()
                del backend
                gc.collect()
    finally:
        bar.close()
        record["finished"] = datetime.now(UTC).isoformat(timespec="seconds")
        record["seconds"] = round(time.perf_counter() - started, 1)
        write_run(config.out, meta)
    return RunSummary(
        str(config.out),
        len(the_plan.cells),
        skipped,
        len(new_rows),
        time.perf_counter() - started,
        new_rows,
    )
