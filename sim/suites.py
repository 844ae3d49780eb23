"""Benchmark suites: versioned data that says which tasks are trained on and which are held out.

A suite (``foraging-v1``) names an environment, the evaluation's simulation steps, its tasks with
their split (``train`` or ``test``) and kind (``reversal``, ``negation``, ``unseen-pair``,
``held-out-paper``, ...), and hand-written test prompts, several per test task in several
registers. Three rules keep a figure on the test split honest, and the datasets and trainers
check them through this module:

* **Tasks**: no training data may hold a test task, nor a task that solves one, nor one the
  suite holds back from both splits. Tasks compare by :attr:`~sim.tasks.Task.effect` (what must
  happen), so ``!good,scrap:waste`` and ``clean`` are the same task here; an environment whose
  task space says when one task implies another (:func:`implies`; ``Zones-v0``: gathering while
  avoiding the hazard solves gathering) holds those out too, and a suite with a train task that
  solves a test task does not load. :meth:`Suite.refuse_test_tasks` raises for any of them.
* **Seeds**: evaluation seeds start at :data:`EVAL_SEED_START` (10^6); :func:`check_train_seeds`
  refuses that range for every dataset and trainer seed.
* **Prompts**: the test prompts are evaluation data (the datasets' leakage check compares every
  training prompt against them and against the paper's nine).

Environments register their suites (:func:`register_suite`, a JSON file in their package);
:func:`get_suite` loads one, :func:`list_suites` lists them. ``minions bench suite list|show``
prints them.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from minions.core.errors import ConfigError

from .tasks import Task, get_task

EVAL_SEED_START = 1_000_000
"""Evaluation seeds are ``EVAL_SEED_START`` and up; training and dataset seeds lie below."""
SPLITS = ("train", "test")


def implies(a: Any, b: Any, env: str) -> bool:
    """Whether every run that solves task ``a`` exactly also solves ``b``: the environment's own
    rule where its task space gives one (:class:`sim.tasks.TaskSpace` ``implies``), else the
    same effect. Training may not hold a task that implies a test task: its tree solves the
    test task too."""
    from .tasks import task_space

    space = task_space(env)
    if space is not None and space.implies is not None:
        return bool(space.implies(a, b))
    return bool(a.effect == b.effect)


def check_train_seeds(seeds: Iterable[int], *, what: str = "seeds") -> None:
    """Refuse seeds in the evaluation range (a dataset or trainer may not simulate on them)."""
    bad = sorted({int(s) for s in seeds if int(s) >= EVAL_SEED_START or int(s) < 0})
    if bad:
        raise ConfigError(
            f"{what} {bad[:5]}{' ...' if len(bad) > 5 else ''} lie outside 0..{EVAL_SEED_START - 1}"
            f": seeds from {EVAL_SEED_START:,} up are the benchmark's evaluation seeds, which no "
            "dataset or trainer may use"
        )


@dataclass(frozen=True)
class SuitePrompt:
    register: str
    text: str


@dataclass(frozen=True)
class SuiteTask:
    task: Task
    split: str
    kind: str
    prompts: tuple[SuitePrompt, ...] = ()

    @property
    def name(self) -> str:
        return self.task.name


@dataclass(frozen=True)
class Suite:
    """A benchmark suite (see the module docstring)."""

    name: str
    env: str
    version: int
    description: str
    steps: int
    tasks: tuple[SuiteTask, ...]
    registers: tuple[str, ...] = ()
    eval_seed_start: int = EVAL_SEED_START
    held_back: tuple[Task, ...] = ()
    """Tasks in neither split (their exact rule implies a test task's): no training data may
    hold them either."""

    def __post_init__(self) -> None:
        test: dict[str, str] = {}
        for t in self.tasks:
            if t.split not in SPLITS:
                raise ConfigError(f"suite {self.name}: task {t.name!r} has split {t.split!r}")
            if t.split == "test":
                if t.task.effect in test:
                    raise ConfigError(
                        f"suite {self.name}: test tasks {test[t.task.effect]!r} and {t.name!r} "
                        f"have the same effect ({t.task.effect})"
                    )
                test[t.task.effect] = t.name
                if not t.prompts:
                    raise ConfigError(f"suite {self.name}: test task {t.name!r} has no prompts")
        train = [t.task for t in self.tasks if t.split == "train"]
        leaked = [
            f"{a.name} (solves {b.task.name})"
            for a in train
            for b in self.split("test")
            if implies(a, b.task, self.env)
        ]
        if leaked:
            solved = ", ".join(leaked)
            raise ConfigError(f"suite {self.name}: train tasks solve test tasks: {solved}")
        held = {h.effect for h in self.held_back}
        trained = sorted(t.name for t in train if t.effect in held)
        if trained:
            raise ConfigError(
                f"suite {self.name}: held-back tasks in the train split: {', '.join(trained)}"
            )
        if self.eval_seed_start < EVAL_SEED_START:
            raise ConfigError(f"suite {self.name}: evaluation seeds start at >= {EVAL_SEED_START}")

    def split(self, name: str) -> tuple[SuiteTask, ...]:
        if name not in (*SPLITS, "all"):
            raise ConfigError(f"unknown split {name!r}; splits: {', '.join(SPLITS)}, all")
        return tuple(t for t in self.tasks if name == "all" or t.split == name)

    @property
    def test_effects(self) -> frozenset[str]:
        return frozenset(t.task.effect for t in self.split("test"))

    def is_test(self, task: str | Task) -> bool:
        """Whether ``task`` is a test task or solves one (:func:`implies`)."""
        t = get_task(task, env=self.env)
        return any(implies(t, s.task, self.env) for s in self.split("test"))

    def is_held_out(self, task: str | Task) -> bool:
        """Whether training may not use ``task``: a test task, one that solves a test task, or
        one the suite holds back from both splits."""
        t = get_task(task, env=self.env)
        return self.is_test(t) or any(t.effect == h.effect for h in self.held_back)

    def refuse_test_tasks(self, tasks: Iterable[str | Task], *, what: str = "training") -> None:
        """Raise when any of ``tasks`` is held out (:meth:`is_held_out`)."""
        bad = [get_task(t, env=self.env).name for t in tasks if self.is_held_out(t)]
        if bad:
            raise ConfigError(
                f"{what} data may not hold the {self.name} test task(s) {', '.join(sorted(bad))}"
                f"; they are held out for evaluation (see `minions bench suite show {self.name}`)"
            )

    def seeds(self, n: int) -> tuple[int, ...]:
        """The first ``n`` evaluation seeds."""
        if n < 1:
            raise ConfigError(f"need at least one evaluation seed, got {n}")
        return tuple(range(self.eval_seed_start, self.eval_seed_start + n))

    def get(self, task: str | Task) -> SuiteTask:
        t = get_task(task, env=self.env)
        for st in self.tasks:
            if st.task.goals == t.goals:
                return st
        raise ConfigError(f"{t.name!r} is not a task of suite {self.name}")

    def test_prompts(self) -> list[tuple[SuiteTask, SuitePrompt]]:
        return [(t, p) for t in self.split("test") for p in t.prompts]

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "env": self.env,
            "version": self.version,
            "description": self.description,
            "steps": self.steps,
            "eval_seed_start": self.eval_seed_start,
            "registers": list(self.registers),
            "held_back": [t.name for t in self.held_back],
            "splits": {
                s: [
                    {
                        "task": t.name,
                        "effect": t.task.effect,
                        "kind": t.kind,
                        "prompts": len(t.prompts),
                    }
                    for t in self.split(s)
                ]
                for s in SPLITS
            },
        }


_SUITES: dict[str, Path] = {}


def register_suite(name: str, path: str | Path) -> None:
    """Offer the suite in the JSON file ``path`` under ``name`` (loaded on first use)."""
    _SUITES[name] = Path(path)
    _load.cache_clear()


def _ensure_builtin() -> None:
    """Load every registered environment: an environment registers its suites on import (the
    shipped ones when ``sim`` is imported, Foraging-v1's in ``sim.envs.foraging.tasks``)."""
    from .env import registry

    for env_id in registry:
        registry[env_id].env_class()


def list_suites() -> list[str]:
    _ensure_builtin()
    return sorted(_SUITES)


def get_suite(name: str | Suite) -> Suite:
    """A registered suite by name (``"foraging-v1"``)."""
    if isinstance(name, Suite):
        return name
    _ensure_builtin()
    if name not in _SUITES:
        raise ConfigError(f"unknown suite {name!r}; suites: {', '.join(sorted(_SUITES)) or 'none'}")
    return _load(name)


def suites_of(env: str) -> list[Suite]:
    """The registered suites of environment ``env``."""
    return [s for s in (get_suite(n) for n in list_suites()) if s.env == env]


def test_effects(env: str) -> frozenset[str]:
    """The effects every suite of ``env`` holds out (what no training task may have): its test
    tasks' and the tasks it holds back from both splits."""
    return frozenset().union(
        *(s.test_effects | {t.effect for t in s.held_back} for s in suites_of(env))
    )


def train_tasks(env: str) -> list[Task]:
    """The tasks training may use in ``env``: the registered tasks that no suite of ``env``
    holds out (all of them where the environment has no suite)."""
    from .tasks import list_tasks

    held = test_effects(env)
    return [t for t in list_tasks(env) if t.effect not in held]


def test_tasks(env: str) -> list[Task]:
    """The test tasks of every suite of ``env`` (what no training data may hold, nor solve),
    each once (two suites may share a split, as ``foraging-v1-fresh`` does ``foraging-v1``'s)."""
    tasks = {t.task.name: t.task for s in suites_of(env) for t in s.split("test")}
    return list(tasks.values())


def cover_tasks(env: str, *, size: int = 2) -> list[Task]:
    """Every composition of at most ``size`` goals over the part types and areas of ``env``
    (a pick-up, a delivery to each area, or a negation per part type; at least one goal that is
    not a negation) whose effect is no suite's test effect: the task space training may cover,
    registered or not. Whether each is doable is for the simulator to say (a dataset keeps the
    tasks whose composed trees succeed)."""
    from itertools import combinations, product

    from .tasks import Goal, composition, env_goals, get_task

    parts, areas = env_goals(env)
    held = test_effects(env)
    options = {p: [Goal(p), *(Goal(p, a) for a in areas), Goal(p, None, True)] for p in parts}
    out: dict[str, Task] = {}
    for k in range(1, size + 1):
        for chosen in combinations(parts, k):
            for goals in product(*(options[p] for p in chosen)):
                if all(g.never for g in goals):
                    continue
                task = get_task(composition(goals), env=env)
                if task.effect not in held:
                    out.setdefault(task.name, task)
    return list(out.values())


def refuse_test_tasks(tasks: Iterable[str | Task], env: str, *, what: str = "training") -> None:
    """Raise :class:`ConfigError` when any of ``tasks`` is a test task of a suite of ``env``."""
    items = list(tasks)
    for suite in suites_of(env):
        suite.refuse_test_tasks(items, what=what)


@cache
def _load(name: str) -> Suite:
    path = _SUITES[name]
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"suite {name}: cannot read {path}: {exc}") from None
    return suite_from_dict(data, base=path.parent)


def suite_from_dict(data: dict[str, Any], *, base: Path | None = None) -> Suite:
    """A :class:`Suite` from its JSON form (``prompts_file`` is read relative to ``base``)."""
    try:
        name = str(data["name"])
        env = str(data["env"])
        prompts: dict[str, Any] = dict(data.get("prompts") or {})
        registers: Sequence[str] = tuple(data.get("registers") or ())
        if data.get("prompts_file"):
            pdata = json.loads(((base or Path()) / data["prompts_file"]).read_text())
            prompts |= pdata["prompts"]
            registers = tuple(pdata.get("registers") or ())
        by_goals = {get_task(k, env=env).goals: v for k, v in prompts.items()}
        tasks = []
        for item in data["tasks"]:
            task = get_task(item["task"], env=env)
            texts = by_goals.pop(task.goals, [])
            tasks.append(
                SuiteTask(
                    task,
                    str(item["split"]),
                    str(item.get("kind", "")),
                    tuple(SuitePrompt(str(p["register"]), str(p["text"])) for p in texts),
                )
            )
        if by_goals:
            raise ConfigError(
                f"suite {name}: prompts for tasks it does not list: "
                + ", ".join(sorted(str(g) for g in by_goals))
            )
        return Suite(
            name,
            env,
            int(data.get("version", 1)),
            str(data.get("description", "")),
            int(data.get("steps", 1000)),
            tuple(tasks),
            tuple(registers),
            int(data.get("eval_seed_start", EVAL_SEED_START)),
            tuple(get_task(t, env=env) for t in data.get("held_back") or ()),
        )
    except (KeyError, TypeError, ValueError, OSError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"bad suite file: {type(exc).__name__}: {exc}") from None
