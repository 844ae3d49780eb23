"""The ``zones-v0`` benchmark suite: which ``Zones-v0`` tasks are trained on and which held out.

The suite (``suites/zones-v0.json``) names the environment, the evaluation's steps, its tasks
with their split (``train`` or ``test``) and kind (``single``, ``combination``, ``reversal``,
``unseen-target``, ``unseen-combination``), hand-written test prompts in several registers, and
the tasks it holds back from both splits. The rules a figure on the test split rests on:

* **Tasks**: no training data may hold a test task, nor a task whose exact rule implies a test
  task's (:func:`~.tasks.implies`: the same positive goal with at least its constraints), since
  a tree for it solves the test task too. :meth:`ZoneSuite.refuse_test_tasks` raises for them.
* **Seeds**: evaluation seeds start at :data:`sim.suites.EVAL_SEED_START` (10^6), a range
  :func:`sim.suites.check_train_seeds` refuses for datasets and trainers.
* **Prompts**: the test prompts are evaluation data.

The suite is this environment's own (its tasks are :mod:`~.tasks`' goals, not the part / area
goals :mod:`sim.suites` reads), so it is loaded here (:func:`load_suite`), not registered there.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from minions.core.errors import ConfigError

from ...suites import EVAL_SEED_START
from .tasks import ZoneTask, get_task, implies

SUITE_PATH = Path(__file__).parent / "suites" / "zones-v0.json"
SPLITS = ("train", "test")


@dataclass(frozen=True)
class ZonePrompt:
    register: str
    text: str


@dataclass(frozen=True)
class ZoneSuiteTask:
    task: ZoneTask
    split: str
    kind: str
    prompts: tuple[ZonePrompt, ...] = ()

    @property
    def name(self) -> str:
        return self.task.name


@dataclass(frozen=True)
class ZoneSuite:
    """A benchmark suite of ``Zones-v0`` (see the module docstring)."""

    name: str
    env: str
    version: int
    description: str
    steps: int
    tasks: tuple[ZoneSuiteTask, ...]
    registers: tuple[str, ...] = ()
    held_back: tuple[ZoneTask, ...] = ()
    eval_seed_start: int = EVAL_SEED_START

    def __post_init__(self) -> None:
        seen: dict[str, str] = {}
        for t in self.tasks:
            if t.split not in SPLITS:
                raise ConfigError(f"suite {self.name}: task {t.name!r} has split {t.split!r}")
            if t.task.effect in seen:
                raise ConfigError(f"suite {self.name}: task {t.name!r} is listed twice")
            seen[t.task.effect] = t.split
            if t.split == "test" and not t.prompts:
                raise ConfigError(f"suite {self.name}: test task {t.name!r} has no prompts")
            for p in t.prompts:
                if self.registers and p.register not in self.registers:
                    raise ConfigError(
                        f"suite {self.name}: prompt register {p.register!r} of {t.name!r} is "
                        f"not one of {', '.join(self.registers)}"
                    )
        train = [t.task for t in self.split("train")]
        leaks = [
            f"{a.name} (implies {b.task.name})"
            for a in train
            for b in self.split("test")
            if implies(a, b.task)
        ]
        if leaks:
            raise ConfigError(f"suite {self.name}: train tasks solve test tasks: {leaks}")
        back = {h.effect for h in self.held_back}
        trained = sorted(t.name for t in train if t.effect in back)
        if trained:
            raise ConfigError(f"suite {self.name}: held-back tasks in the train split: {trained}")
        if self.eval_seed_start < EVAL_SEED_START:
            raise ConfigError(f"suite {self.name}: evaluation seeds start at >= {EVAL_SEED_START}")

    def split(self, name: str) -> tuple[ZoneSuiteTask, ...]:
        if name not in (*SPLITS, "all"):
            raise ConfigError(f"unknown split {name!r}; splits: {', '.join(SPLITS)}, all")
        return tuple(t for t in self.tasks if name == "all" or t.split == name)

    @property
    def test_effects(self) -> frozenset[str]:
        return frozenset(t.task.effect for t in self.split("test"))

    def is_test(self, task: str | ZoneTask) -> bool:
        """Whether ``task`` is a test task or solves one (see :func:`~.tasks.implies`)."""
        t = get_task(task)
        return any(implies(t, s.task) for s in self.split("test"))

    def is_held_out(self, task: str | ZoneTask) -> bool:
        """Whether training may not use ``task``: a test task, one that solves a test task, or
        one the suite holds back."""
        t = get_task(task)
        return self.is_test(t) or any(t.effect == h.effect for h in self.held_back)

    def refuse_test_tasks(self, tasks: Iterable[str | ZoneTask], *, what: str = "training") -> None:
        """Raise when any of ``tasks`` is held out (see :meth:`is_held_out`)."""
        bad = sorted(get_task(t).name for t in tasks if self.is_held_out(t))
        if bad:
            raise ConfigError(
                f"{what} data may not hold the {self.name} test task(s) {', '.join(bad)}; "
                "they (or tasks they imply) are held out for evaluation"
            )

    def seeds(self, n: int) -> tuple[int, ...]:
        """The first ``n`` evaluation seeds."""
        if n < 1:
            raise ConfigError(f"need at least one evaluation seed, got {n}")
        return tuple(range(self.eval_seed_start, self.eval_seed_start + n))

    def test_prompts(self) -> list[tuple[ZoneSuiteTask, ZonePrompt]]:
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
                    {"task": t.name, "kind": t.kind, "prompts": len(t.prompts)}
                    for t in self.split(s)
                ]
                for s in SPLITS
            },
        }


def suite_from_dict(data: dict[str, Any]) -> ZoneSuite:
    """A :class:`ZoneSuite` from its JSON form."""
    try:
        prompts = {get_task(k).effect: v for k, v in dict(data.get("prompts") or {}).items()}
        tasks = []
        for item in data["tasks"]:
            task = get_task(item["task"])
            texts = prompts.pop(task.effect, [])
            tasks.append(
                ZoneSuiteTask(
                    task,
                    str(item["split"]),
                    str(item.get("kind", "")),
                    tuple(ZonePrompt(str(p["register"]), str(p["text"])) for p in texts),
                )
            )
        if prompts:
            raise ConfigError(f"suite prompts for tasks it does not list: {sorted(prompts)}")
        return ZoneSuite(
            str(data["name"]),
            str(data["env"]),
            int(data.get("version", 0)),
            str(data.get("description", "")),
            int(data.get("steps", 600)),
            tuple(tasks),
            tuple(str(r) for r in data.get("registers") or ()),
            tuple(get_task(t) for t in data.get("held_back") or ()),
            int(data.get("eval_seed_start", EVAL_SEED_START)),
        )
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"bad suite file: {type(exc).__name__}: {exc}") from None


@cache
def load_suite(path: str | Path = SUITE_PATH) -> ZoneSuite:
    """The suite in ``path`` (default: ``zones-v0``)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read suite {path}: {exc}") from None
    return suite_from_dict(data)
