"""Tasks as data, and a reward the trainer can trust.

A :class:`Task` is a composition of :class:`Goal` values, one per part type: the part is to be
*picked up* (``Goal("good")``, written ``good``), *delivered*, dropped in an area
(``Goal("scrap", "waste")``, ``scrap:waste``), or *never touched* (``Goal("good", never=True)``,
``!good``). Its name is its canonical composition string (``"!good,scrap:source"``: goals sorted
by part), except for named tasks such as the paper's three: ``find`` = ``good``, ``clean`` =
``scrap:waste``, ``maintain`` = ``good:storage,scrap:waste``. Any composition parses, reversals
(``good:waste,scrap:storage``) and negations included; a task needs one goal that is not a
negation.

Environments register what their tasks may name (:func:`register_goals`: part types, areas) and
the tasks they offer (:func:`register_task`), e.g. ``Foraging-v1`` in
:mod:`sim.envs.foraging.tasks`.
An environment's metrics carry, for every part type ``P`` and area ``A`` its goals allow, the
flat keys ``P_parts_picked_up``, ``P_parts_in_A``, ``P_progress_to_A`` (in [0, 1]),
``n_P_parts``, and where the type's parts ended: ``P_parts_placed`` (in any area),
``P_parts_on_floor`` (picked up, then dropped outside every area), ``P_parts_carried``. An area
that contains another counts as one with it (the base holds the storage and the construction):
``P_parts_in_A`` counts the parts placed anywhere inside ``A``.

Two rules, one score:

* **Paper success** (:meth:`Task.paper_success`): each metric of the paper's rule above zero
  (``P_parts_picked_up`` for every goal, ``P_parts_in_A`` too for a delivery). Kept only for the
  paper's tables: it never penalises doing more than asked, so one tree passes find, clean and
  maintain.
* **Exact success** (:meth:`Task.exact_success`): every goal met and no side effect. A pick-up
  goal is met when at least :data:`GOAL_SHARE` of the type's parts were picked up, a delivery
  when that share lies in its area. The **side effects** (:meth:`Task.side_effects`, the share of
  the type's parts each touches):

  - a type the task does not name, or names with ``!``: parts picked up at all;
  - a pick-up goal: parts placed in any area (picking up is the whole job);
  - a delivery to ``A``: parts placed in any area outside ``A``, or dropped on the floor.

* **Score** in [0, 1] (:meth:`Task.score`, the reward the trainers optimise), from the goal
  scores: a pick-up goal scores the share of its parts picked up; a delivery ``0.8 * delivered +
  0.1 * picked up + 0.1 * progress`` (shares of the type's parts), so delivery dominates:
  carrying toward the area and dropping elsewhere, or holding parts forever, earns at most 0.2
  (0.1 once halved as a goal not met, below).

  - A goal not met (under :data:`GOAL_SHARE` of its parts) counts half its score
    (:data:`UNMET_FACTOR`): a border vacuum that delivers the few parts within reach of the area
    earns a little, a tree that does the job earns the rest.
  - The goals combine as half their minimum plus half their mean (:meth:`Task.goal_score`), so
    doing one of two goals perfectly earns 0.25, not 0.5: a tree that ignores half the prompt
    stays under a third of one that does all of it, and each goal's progress still counts.
  - Side effects cost :data:`SIDE_EFFECT_WEIGHT` times their summed shares, and any side
    effect at all caps the score at :data:`SIDE_EFFECT_CAP` (0.25): moving parts nobody asked
    for can never pay more than a quarter, however much else the tree delivers.

:func:`score_trees` scores many trees (thousands, across cores through :func:`sim.evaluate`) for
tasks and seeds; a text that is not exactly one valid tree for the agent and grammar scores 0
and is never simulated; one crashing simulation scores 0 with its error, the rest go on (a
failed seed counts 0 in every mean). :func:`make_reward` wraps it in trl's reward shape,
``reward(completions, **kwargs) -> list[float]``.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

from minions.core.errors import ConfigError
from minions.core.grammar import Grammar, default_grammar, load_grammar
from minions.core.primitives import load_agent
from minions.core.tree import to_xml
from minions.core.validate import Validator

if TYPE_CHECKING:
    from .batch import Recipe, Result

DEFAULT_ENV = "Foraging-v1"
DELIVERED_WEIGHT = 0.8
"""A delivery goal's weight on the share delivered; picked up and progress get 0.1 each."""
PICKED_WEIGHT = 0.1
PROGRESS_WEIGHT = 0.1
GOAL_SHARE = 0.5
"""The share of a type's parts a goal needs (picked up, or delivered) to count as met."""
SIDE_EFFECT_WEIGHT = 1.0
"""The score's cost per unit of side-effect share (summed over part types)."""
UNMET_FACTOR = 0.5
"""A goal under :data:`GOAL_SHARE` counts this share of its score."""
SIDE_EFFECT_CAP = 0.25
"""The most a simulation with any side effect can score."""
SERIAL_BELOW = 20_000
"""With ``workers=None``, a batch under this many simulation steps (trees x seeds x steps)
runs in this process: starting worker processes costs more than it saves."""
_WORD = re.compile(r"[a-z][a-z0-9_]*")


@dataclass(frozen=True, order=True)
class Goal:
    """What should happen to one part type: picked up (``area=None``), delivered to ``area``,
    or never touched (``never=True``)."""

    part: str
    area: str | None = None
    never: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.part, str) or not _WORD.fullmatch(self.part):
            raise ConfigError(f"a goal's part must be a lower-case name, got {self.part!r}")
        if self.area is not None and (
            not isinstance(self.area, str) or not _WORD.fullmatch(self.area)
        ):
            raise ConfigError(f"a goal's area must be a lower-case name or None, got {self.area!r}")
        if not isinstance(self.never, bool):
            raise ConfigError(f"a goal's never is a bool, got {self.never!r}")
        if self.never and self.area is not None:
            raise ConfigError(
                f"'!{self.part}:{self.area}': a negation names a part type only ('!{self.part}')"
            )

    def __str__(self) -> str:
        if self.never:
            return f"!{self.part}"
        return self.part if self.area is None else f"{self.part}:{self.area}"

    @property
    def kind(self) -> str:
        """``"pickup"``, ``"delivery"`` or ``"never"``."""
        return "never" if self.never else "pickup" if self.area is None else "delivery"

    @property
    def metrics(self) -> tuple[str, ...]:
        """The metrics that must be above zero for this goal (the paper's rule; none for a
        negation)."""
        if self.never:
            return ()
        picked = f"{self.part}_parts_picked_up"
        return (picked,) if self.area is None else (picked, f"{self.part}_parts_in_{self.area}")

    def score(self, metrics: Mapping[str, Any]) -> float:
        """This goal's score in [0, 1] before side effects (see the module docstring; 0 for a
        negation, which only has side effects)."""
        if self.never:
            return 0.0
        picked = _share(metrics, f"{self.part}_parts_picked_up", self.part)
        if self.area is None:
            return picked
        delivered = _share(metrics, f"{self.part}_parts_in_{self.area}", self.part)
        progress = _clip(_number(metrics.get(f"{self.part}_progress_to_{self.area}", 0.0)))
        return DELIVERED_WEIGHT * delivered + PICKED_WEIGHT * picked + PROGRESS_WEIGHT * progress

    def met(self, metrics: Mapping[str, Any]) -> bool:
        """Whether the goal is done: :data:`GOAL_SHARE` of the type's parts picked up (a
        pick-up) or in the area (a delivery); a negation is met when nothing was picked up."""
        if self.never:
            return _number(metrics.get(f"{self.part}_parts_picked_up", 0)) <= 0
        key = f"{self.part}_parts_picked_up" if self.area is None else self.metrics[1]
        n = _number(metrics.get(f"n_{self.part}_parts", 0))
        done = _number(metrics.get(key, 0))
        return n > 0 and done > 0 and done >= GOAL_SHARE * n

    def describe(self) -> str:
        if self.never:
            return f"leave the {self.part} parts alone"
        if self.area is None:
            return f"pick up {self.part} parts"
        return f"bring {self.part} parts to the {self.area}"


def composition(goals: Sequence[Goal]) -> str:
    """The canonical composition string of ``goals`` (sorted by part)."""
    return ",".join(str(g) for g in sorted(goals))


def side_effect(part: str, goal: Goal | None, metrics: Mapping[str, Any]) -> float:
    """The share of ``part``'s parts moved against ``goal`` (None: the task does not name the
    type), per the module docstring."""
    n = _number(metrics.get(f"n_{part}_parts", 0))
    if n <= 0:
        return 0.0

    def count(key: str) -> float:
        if key not in metrics:
            raise ConfigError(
                f"the metrics lack {key!r}: they come from an environment version without the "
                "per-part outcomes the exact rules read (Foraging-v1 has them)"
            )
        return _number(metrics[key])

    if goal is None or goal.never:
        bad = count(f"{part}_parts_picked_up")
    elif goal.area is None:
        bad = count(f"{part}_parts_placed")
    else:
        placed = count(f"{part}_parts_placed")
        inside = count(f"{part}_parts_in_{goal.area}")
        bad = max(0.0, placed - inside) + count(f"{part}_parts_on_floor")
    return _clip(bad / n)


def _metric_parts(metrics: Mapping[str, Any]) -> list[str]:
    out = []
    for key in metrics:
        if key.startswith("n_") and key.endswith("_parts") and len(key) > len("n__parts"):
            part = key[2 : -len("_parts")]
            if _WORD.fullmatch(part):
                out.append(part)
    return out


@dataclass(frozen=True)
class Task:
    """A task: one goal per part type, its two success rules and its score."""

    name: str
    goals: tuple[Goal, ...]
    description: str = ""

    def __post_init__(self) -> None:
        goals = tuple(self.goals)
        if not goals or not all(isinstance(g, Goal) for g in goals):
            raise ConfigError(f"task {self.name!r} needs at least one Goal")
        parts = [g.part for g in goals]
        twice = sorted({p for p in parts if parts.count(p) > 1})
        if twice:
            raise ConfigError(
                f"task {self.name!r} has more than one goal for {', '.join(twice)}; "
                "a task has one goal per part type"
            )
        if all(g.never for g in goals):
            raise ConfigError(
                f"task {self.name!r} only says what not to do; it needs a goal that is not a "
                "negation ('part' or 'part:area')"
            )
        object.__setattr__(self, "goals", tuple(sorted(goals)))
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError("a task needs a name")
        if not self.description:
            object.__setattr__(self, "description", _describe(self.goals))

    @property
    def composition(self) -> str:
        """The canonical composition string (``"good:storage,scrap:waste"``)."""
        return composition(self.goals)

    @property
    def positive(self) -> tuple[Goal, ...]:
        """The goals that ask for something (not negations)."""
        return tuple(g for g in self.goals if not g.never)

    @property
    def effect(self) -> str:
        """The composition of :attr:`positive`: what must happen. Two tasks with the same effect
        have the same exact rule (``!good,scrap:waste`` and ``clean``); they differ only in
        what their prompts say."""
        return composition(self.positive)

    @property
    def metrics(self) -> tuple[str, ...]:
        """The metrics that must all be above zero for paper success."""
        return tuple(key for goal in self.goals for key in goal.metrics)

    def paper_success(self, metrics: Mapping[str, Any]) -> bool:
        """The paper's rule: each of :attr:`metrics` above zero."""
        return all(_number(metrics.get(key, 0)) > 0 for key in self.metrics)

    def side_effects(self, metrics: Mapping[str, Any]) -> dict[str, float]:
        """Per part type (the task's and every type the metrics count), the share of its parts
        moved against the task (see the module docstring)."""
        by_part = {g.part: g for g in self.goals}
        parts = dict.fromkeys([*by_part, *_metric_parts(metrics)])
        return {p: side_effect(p, by_part.get(p), metrics) for p in parts}

    def goals_met(self, metrics: Mapping[str, Any]) -> bool:
        return all(g.met(metrics) for g in self.positive)

    def exact_success(self, metrics: Mapping[str, Any]) -> bool:
        """Every goal met and no side effect."""
        return self.goals_met(metrics) and not any(self.side_effects(metrics).values())

    def goal_score(self, metrics: Mapping[str, Any]) -> float:
        """The positive goals' scores combined, before side effects: each goal not met counts
        :data:`UNMET_FACTOR` of its score, then half their minimum plus half their mean (one
        goal alone: its score)."""
        values = [g.score(metrics) * (1 if g.met(metrics) else UNMET_FACTOR) for g in self.positive]
        combined = 0.5 * min(values) + 0.5 * sum(values) / len(values)
        return round(_clip(combined), 6)

    def score(self, metrics: Mapping[str, Any]) -> float:
        """The exact score in [0, 1]: :meth:`goal_score` minus :data:`SIDE_EFFECT_WEIGHT` times
        the summed side-effect shares, clipped; at most :data:`SIDE_EFFECT_CAP` with any side
        effect."""
        effects = sum(self.side_effects(metrics).values())
        value = _clip(self.goal_score(metrics) - SIDE_EFFECT_WEIGHT * effects)
        if effects > 0:
            value = min(value, SIDE_EFFECT_CAP)
        return round(value, 6)

    def outcome(self, metrics: Mapping[str, Any]) -> dict[str, Any]:
        """Both rules and the score of one simulation (JSON-able)."""
        return {
            "paper_success": self.paper_success(metrics),
            "exact_success": self.exact_success(metrics),
            "score": self.score(metrics),
            "side_effects": self.side_effects(metrics),
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "composition": self.composition,
            "effect": self.effect,
            "goals": [{"part": g.part, "area": g.area, "never": g.never} for g in self.goals],
            "metrics": list(self.metrics),
            "description": self.description,
        }


def _describe(goals: Sequence[Goal]) -> str:
    ordered = [g for g in goals if not g.never] + [g for g in goals if g.never]
    text = " and ".join(g.describe() for g in ordered)
    return text[0].upper() + text[1:] + "."


def _number(value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return 0.0
    return number if number == number else 0.0  # NaN counts as nothing


def _clip(value: float) -> float:
    return min(1.0, max(0.0, value))


def _share(metrics: Mapping[str, Any], key: str, part: str) -> float:
    n = _number(metrics.get(f"n_{part}_parts", 0))
    return _clip(_number(metrics.get(key, 0)) / n) if n > 0 else 0.0


# -- the registry -------------------------------------------------------------------------------


@dataclass
class _EnvTasks:
    parts: tuple[str, ...]
    areas: tuple[str, ...]
    tasks: dict[str, Task] = field(default_factory=dict)
    """Registered tasks by name, in registration order."""


_ENVS: dict[str, _EnvTasks] = {}


@dataclass(frozen=True)
class TaskSpace:
    """An environment's own task model, for a world whose tasks are not (part, area) goals
    (``Zones-v0``: aggregate, disperse, cover, flock, avoid). ``get`` turns a name or a task into
    one of its tasks (raising :class:`ConfigError` for a bad one), ``tasks`` lists the tasks it
    registers. Its tasks offer the interface of :class:`Task` that scoring and the suites read:
    ``name``, ``goals``, ``effect``, ``description``, ``exact_success``, ``side_effects``,
    ``score``, ``outcome``, ``to_dict`` (``paper_success`` where the paper's rule exists).

    ``implies(a, b)`` (optional) says whether every run that solves ``a`` exactly also solves
    ``b`` (``Zones-v0``: the same positive goal, avoiding at least as much); the suites then
    refuse for training a task that implies a test task, not only one with its effect.

    Two optional hooks serve the datasets, which know no environment's words:
    ``subtasks(task)`` names the simpler tasks a composed task is made of (a search evolves
    them beside it, as donors); ``clauses(task, style, pick)`` writes one clause per goal of
    ``task`` in a prompt style (``layman``, ``technical``, ``spoonfed``), choosing among
    phrasings with ``pick(options)``: the environment's vocabulary, which the dataset templates
    put into their frames."""

    get: Callable[[Any], Any]
    tasks: Callable[[], Sequence[Any]]
    subtasks: Callable[[Any], Sequence[str]] | None = None
    clauses: Callable[[Any, str, Callable[[Sequence[str]], str]], list[str]] | None = None
    implies: Callable[[Any, Any], bool] | None = None


_SPACES: dict[str, TaskSpace] = {}


def register_task_space(
    env: str,
    *,
    get: Callable[[Any], Any],
    tasks: Callable[[], Sequence[Any]],
    subtasks: Callable[[Any], Sequence[str]] | None = None,
    clauses: Callable[[Any, str, Callable[[Sequence[str]], str]], list[str]] | None = None,
    implies: Callable[[Any, Any], bool] | None = None,
) -> None:
    """Give ``env`` a task model of its own (see :class:`TaskSpace`): :func:`get_task` and
    :func:`list_tasks` then answer with it, and the suites of ``env`` name its tasks."""
    if env in _ENVS:
        raise ConfigError(f"{env} already registers (part, area) goals; it has one task model")
    _SPACES[env] = TaskSpace(get, tasks, subtasks, clauses, implies)


def write_goals_prompt(
    goals: Sequence[tuple[str, str | None]],
    style: str,
    rng: Any,
    leave: Sequence[str] = (),
    others: Sequence[str] = (),
) -> str:
    """One prompt for (part, area) goals (:func:`sim.envs.foraging.phrases.write_prompt`: the
    foraging words, and words made from the names of parts and areas it does not know);
    ``others``: the world's part types the task does not name."""
    from .envs.foraging.phrases import write_prompt

    return write_prompt(goals, style, rng, leave, others)


def prompt_writer(env: str = DEFAULT_ENV) -> Callable[[Any, str, Any], str]:
    """``write(task, style, rng) -> str``: one prompt for a task of ``env`` in its words. An
    environment with a task model of its own gives clauses (:class:`TaskSpace`) that
    :func:`sim.phrases.from_clauses` frames; (part, area) goals get :func:`write_goals_prompt`."""
    from .phrases import Pick, from_clauses

    space = _space(env)
    if space is None:
        parts: list[str] = []  # the world's part types, read on first use

        def goals_prompt(task: Any, style: str, rng: Any) -> str:
            t = get_task(task, env=env)
            goals = [(g.part, g.area) for g in t.positive]
            leave = [g.part for g in t.goals if g.never]
            if not parts:
                parts.extend(dict.fromkeys(g.part for x in list_tasks(env) for g in x.goals))
            others = [p for p in parts if p not in {g.part for g in t.goals}]
            return write_goals_prompt(goals, style, rng, leave, others)

        return goals_prompt
    clauses = space.clauses
    if clauses is None:
        raise ConfigError(f"{env} gives no words for its tasks (TaskSpace clauses)")

    def clauses_prompt(task: Any, style: str, rng: Any) -> str:
        return from_clauses(clauses(space.get(task), style, Pick(rng)), style, rng)

    return clauses_prompt


def prompt_styles(env: str = DEFAULT_ENV) -> tuple[str, ...]:
    """The registers :func:`prompt_writer` writes for ``env``: the three styles, and the extra
    registers (:data:`sim.phrases.EXTRA_STYLES`) where its tasks are (part, area) goals."""
    from .phrases import EXTRA_STYLES, STYLES

    return STYLES if _space(env) is not None else STYLES + EXTRA_STYLES


def task_space(env: str) -> TaskSpace | None:
    """The task model of ``env`` when it has one of its own, else None ((part, area) goals)."""
    return _space(env)


def _space(env: str) -> TaskSpace | None:
    """The task space of ``env``, if it has its own (importing the environment registers it)."""
    if env not in _ENVS and env not in _SPACES:
        from .env import registry

        registry[env].env_class()
    return _SPACES.get(env)


def register_goals(env: str, *, parts: Sequence[str], areas: Sequence[str]) -> None:
    """Declare the part types and areas the tasks of ``env`` may name (its metrics carry the
    keys of the module docstring for each). Registering again extends the lists."""
    for word in (*parts, *areas):
        if not isinstance(word, str) or not _WORD.fullmatch(word):
            raise ConfigError(f"part types and areas are lower-case names, got {word!r}")
    if not parts:
        raise ConfigError(f"{env}: register at least one part type")
    known = _ENVS.get(env)
    if known is None:
        _ENVS[env] = _EnvTasks(tuple(dict.fromkeys(parts)), tuple(dict.fromkeys(areas)))
    else:
        known.parts = tuple(dict.fromkeys((*known.parts, *parts)))
        known.areas = tuple(dict.fromkeys((*known.areas, *areas)))


def _env(env: str) -> _EnvTasks:
    if env not in _ENVS:
        from .env import registry

        registry[env].env_class()  # importing the environment registers its tasks
    if env not in _ENVS:
        if env in _SPACES:
            raise ConfigError(
                f"{env}'s tasks are not (part, area) goals: it has a task model of its own "
                "(sim.tasks.get_task and list_tasks answer with it)"
            )
        raise ConfigError(
            f"environment {env!r} registers no tasks; it calls "
            "sim.tasks.register_goals(...) and register_task(...), or register_task_space(...)"
        )
    return _ENVS[env]


def _check_goals(goals: Sequence[Goal], env: str, spaces: _EnvTasks) -> None:
    for goal in goals:
        if goal.part not in spaces.parts:
            raise ConfigError(
                f"unknown part type {goal.part!r} for {env}; part types: {', '.join(spaces.parts)}"
            )
        if goal.area is not None and goal.area not in spaces.areas:
            raise ConfigError(
                f"unknown area {goal.area!r} for {env}; areas: {', '.join(spaces.areas)}"
            )


def register_task(task: Task, *, env: str = DEFAULT_ENV, replace: bool = False) -> Task:
    """Offer ``task`` in ``env`` (after :func:`register_goals`); names and compositions are
    unique per environment."""
    if env not in _ENVS:
        raise ConfigError(f"{env}: call register_goals(...) before register_task(...)")
    spaces = _ENVS[env]
    _check_goals(task.goals, env, spaces)
    if any(c in task.name for c in ",:") and task.name != task.composition:
        raise ConfigError(
            f"task name {task.name!r} reads as a composition but the task is "
            f"{task.composition!r}; name it {task.composition!r} or give it a plain name"
        )
    for other in spaces.tasks.values():
        if replace and other.name == task.name:
            continue
        if other.name == task.name or other.goals == task.goals:
            raise ConfigError(
                f"{env} already has task {other.name!r} ({other.composition}); "
                "pass replace=True to replace it"
            )
    spaces.tasks[task.name] = task
    return task


def unregister_task(name: str, *, env: str = DEFAULT_ENV) -> None:
    """Remove a registered task (no error when it is absent)."""
    if env in _ENVS:
        _ENVS[env].tasks.pop(name, None)


def parse_goals(text: str, *, env: str = DEFAULT_ENV) -> tuple[Goal, ...]:
    """The goals of a composition string (``"good:construction,scrap:waste"``; ``"good"`` = good
    parts picked up; ``"!good"`` = good parts never touched), checked against the part types and
    areas of ``env``."""
    if not isinstance(text, str):
        raise ConfigError(f"a task is a name or a composition string, got {type(text).__name__}")
    spaces = _env(env)
    syntax = (
        "each goal is 'part', 'part:area' or '!part' "
        f"(part types: {', '.join(spaces.parts)}; areas: {', '.join(spaces.areas)})"
    )
    goals: list[Goal] = []
    for item in text.split(","):
        item = item.strip()
        never = item.startswith("!")
        part, sep, area = (s.strip() for s in item.lstrip("!").partition(":"))
        if not part:
            raise ConfigError(f"bad task {text!r}: {syntax}")
        if part not in spaces.parts:
            raise ConfigError(
                f"bad task {text!r}: unknown part type {part!r}; part types: "
                f"{', '.join(spaces.parts)}"
            )
        if never and sep:
            raise ConfigError(
                f"bad task {text!r}: a negation names a part type only ('!{part}'), not an area"
            )
        if sep and area not in spaces.areas:
            raise ConfigError(
                f"bad task {text!r}: unknown area {area!r}; areas: {', '.join(spaces.areas)}"
            )
        goals.append(Goal(part, area if sep else None, never))
    parts = [g.part for g in goals]
    twice = sorted({p for p in parts if parts.count(p) > 1})
    if twice:
        raise ConfigError(f"bad task {text!r}: more than one goal for {', '.join(twice)}")
    if all(g.never for g in goals):
        raise ConfigError(
            f"bad task {text!r}: it only says what not to do; add a goal ('part' or 'part:area')"
        )
    return tuple(sorted(goals))


def get_task(task: str | Task, *, env: str = DEFAULT_ENV) -> Task:
    """A task by registered name (``"maintain"``) or composition string (any composition
    parses; a registered one comes back as registered, with its name and description).
    An environment with a task model of its own (:func:`register_task_space`) answers with one
    of its tasks, which offers the same interface."""
    space = _space(env)
    if space is not None:
        return cast(Task, space.get(task))
    if isinstance(task, Task):
        _check_goals(task.goals, env, _env(env))
        return task
    spaces = _env(env)
    if isinstance(task, str) and task.strip() in spaces.tasks:
        return spaces.tasks[task.strip()]
    try:
        goals = parse_goals(task, env=env)
    except ConfigError as exc:
        names = [t.name for t in spaces.tasks.values() if t.name != t.composition]
        if not names:
            raise
        raise ConfigError(f"{exc}; or a task name: {', '.join(names)}") from None
    for known in spaces.tasks.values():
        if known.goals == goals:
            return known
    return Task(composition(goals), goals)


def list_tasks(env: str = DEFAULT_ENV) -> list[Task]:
    """The tasks ``env`` registered, in registration order."""
    space = _space(env)
    if space is not None:
        return [cast(Task, t) for t in space.tasks()]
    return list(_env(env).tasks.values())


def env_goals(env: str = DEFAULT_ENV) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The part types and areas the tasks of ``env`` may name."""
    spaces = _env(env)
    return spaces.parts, spaces.areas


# -- scoring trees ------------------------------------------------------------------------------


@dataclass(frozen=True)
class TreeScore:
    """A tree's outcome for one task over the seeds."""

    valid: bool
    """The text is exactly one tree that the grammar and the agent's primitives accept."""
    issues: tuple[str, ...] = ()
    """Why the text is not a valid tree (empty when valid)."""
    score: float = 0.0
    """The mean over seeds of the task's score (0 when invalid; a failed seed counts 0)."""
    success_rate: float = 0.0
    """The share of seeds where the task succeeded exactly (goals met, no side effect)."""
    scores: tuple[float, ...] = ()
    """Per seed."""
    metrics: tuple[dict[str, Any], ...] = ()
    """Per seed, the environment's metrics (JSON-able; ``{"error": ...}`` for a failed seed;
    empty when the tree is invalid)."""
    task: str = ""
    seeds: tuple[int, ...] = ()
    errors: tuple[str, ...] = ()
    """One line per failed simulation (``"seed 3: ExecutionError: ..."``)."""
    exact: tuple[bool, ...] = ()
    """Per seed, exact success (False for a failed seed or an invalid tree)."""
    paper: tuple[bool, ...] = ()
    """Per seed, the paper's rule (False for a failed seed or an invalid tree)."""

    @property
    def paper_success_rate(self) -> float:
        """The share of seeds where the paper's rule held."""
        return sum(self.paper) / len(self.paper) if self.paper else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "valid": self.valid,
            "issues": list(self.issues),
            "score": self.score,
            "success_rate": self.success_rate,
            "paper_success_rate": self.paper_success_rate,
            "exact": list(self.exact),
            "paper": list(self.paper),
            "scores": list(self.scores),
            "metrics": [dict(m) for m in self.metrics],
            "task": self.task,
            "seeds": list(self.seeds),
            "errors": list(self.errors),
        }


def completion_text(completion: Any) -> str | None:
    """The text of a completion: a string, a chat message (``{"content": ...}``) or a list of
    messages (the last one's); None for anything else."""
    if isinstance(completion, str):
        return completion
    if isinstance(completion, Mapping):
        content = completion.get("content")
        return content if isinstance(content, str) else None
    if isinstance(completion, Sequence) and not isinstance(completion, bytes) and completion:
        return completion_text(completion[-1])
    return None


class TreeChecker:
    """Says whether a text is exactly one valid tree for a grammar and an agent's primitives."""

    def __init__(self, grammar: Grammar | None, agent: type) -> None:
        self.validator = Validator(grammar or default_grammar(), agent)

    def __call__(self, text: str | None) -> tuple[str, ...]:
        """The issues (empty: valid). Whitespace around the tree is allowed, nothing else:
        no text, comment, declaration or second root before or after it."""
        return self.check(text)[0]

    def check(self, text: str | None) -> tuple[tuple[str, ...], str | None]:
        """The issues and, for a valid tree, its compact canonical XML (else None)."""
        if text is None:
            return ("not text: a completion is a string or chat messages",), None
        body = text.strip()
        if not body.startswith("<"):
            return ("text before the tree: a completion must be the tree alone",), None
        if "<!" in body or "<?" in body:
            return ("comments, CDATA and declarations are not part of a tree",), None
        report = self.validator.validate(body)
        if report.issues or report.tree is None:
            return tuple(str(issue) for issue in report.issues), None
        return (), to_xml(report.tree, pretty=False)


def _resolve_agent(env: str, agent: type | str | None) -> type:
    if isinstance(agent, str):
        return load_agent(agent)
    if agent is not None:
        return agent
    from .env import registry

    cls: type = registry[env].env_class().agent_class
    return cls


def _resolve_grammar(grammar: Grammar | str | None) -> Grammar | None:
    if grammar is None or isinstance(grammar, Grammar):
        return grammar
    return load_grammar(grammar)


def _seeds(seeds: Sequence[int] | int) -> tuple[int, ...]:
    out = (seeds,) if isinstance(seeds, int) else tuple(seeds)
    if not out or not all(isinstance(s, int) and not isinstance(s, bool) for s in out):
        raise ConfigError(f"seeds must be a non-empty sequence of ints, got {seeds!r}")
    return out


def _tasks(task: str | Task | Sequence[str | Task], n: int, env: str) -> list[Task]:
    if not isinstance(task, list | tuple):  # one task (a name, a Task or a task space's task)
        one = get_task(task, env=env)  # type: ignore[arg-type]
        return [one] * n
    items = list(task)
    if len(items) != n:
        raise ConfigError(f"{len(items)} tasks for {n} trees: give one task or one per tree")
    cache: dict[str | Task, Task] = {}
    out = []
    for item in items:
        if item not in cache:
            cache[item] = get_task(item, env=env)
        out.append(cache[item])
    return out


def score_trees(
    trees: Sequence[str | None],
    task: str | Task | Sequence[str | Task],
    *,
    env: str = DEFAULT_ENV,
    seeds: Sequence[int] | int = (0,),
    steps: int = 500,
    workers: int | None = None,
    agent: type | str | None = None,
    grammar: Grammar | str | None = None,
    progress: bool = False,
    executor: str = "process",
    params: Mapping[str, Any] | None = None,
) -> list[TreeScore]:
    """Score each tree (XML text) for its task over ``seeds``: one :class:`TreeScore` per tree.

    ``task`` is one task for every tree or one per tree (names, composition strings or
    :class:`Task`). A text that is not exactly one valid tree for ``agent`` (default: the
    environment's) and ``grammar`` (default: the paper's) scores 0 and is not simulated. The
    simulations run through :func:`sim.evaluate` (``workers`` processes, default: the CPU
    count; a small batch runs in this process); a simulation that fails scores 0 with its error
    and the rest go on, even when a worker process dies (a segfault): only its own simulations
    fail. In this process (``workers=1``, a small batch) Python exceptions are contained, a
    segfault is not. Each distinct (tree, seed) runs once per call. ``params`` are extra
    environment params (``agents``, ``parts``, ...).
    """
    from .batch import Recipe

    trees = [text if isinstance(text, str) else None for text in trees]
    tasks = _tasks(task, len(trees), env)
    seed_list = _seeds(seeds)
    if int(steps) < 0:
        raise ConfigError(f"steps must be >= 0, got {steps}")
    agent_cls = _resolve_agent(env, agent)
    checker = TreeChecker(_resolve_grammar(grammar), agent_cls)
    env_params: dict[str, Any] = {**(params or {}), "steps": int(steps)}
    if agent is not None:
        env_params["agent"] = agent
    checked: dict[str | None, tuple[tuple[str, ...], str | None]] = {}
    jobs: dict[tuple[str, int], int] = {}  # (canonical XML, seed) -> recipe: each runs once
    recipes: list[Recipe] = []
    for text in trees:
        if text not in checked:
            checked[text] = checker.check(text)
        xml = checked[text][1]
        if xml is None:
            continue
        for seed in seed_list:
            if (xml, seed) not in jobs:
                jobs[(xml, seed)] = len(recipes)
                recipes.append(Recipe(xml, env, seed, env_params))
    n_workers = workers or _cpu_count()
    small = workers is None and len(recipes) * max(1, int(steps)) < SERIAL_BELOW
    serial = n_workers == 1 or executor == "serial" or small
    results = _simulate(
        recipes, serial=serial, workers=n_workers, executor=executor, progress=progress
    )
    used: set[int] = set()
    out: list[TreeScore] = []
    for text, t in zip(trees, tasks, strict=True):
        issues, xml = checked[text]
        if xml is None:
            zeros = tuple(0.0 for _ in seed_list)
            no = tuple(False for _ in seed_list)
            out.append(TreeScore(False, issues, 0.0, 0.0, zeros, (), t.name, seed_list, (), no, no))
            continue
        scores: list[float] = []
        metrics: list[dict[str, Any]] = []
        exact: list[bool] = []
        paper: list[bool] = []
        errors: list[str] = []
        for seed in seed_list:
            k = jobs[(xml, seed)]
            result = results[k]
            if result.metrics is None:
                errors.append(f"seed {seed}: {result.error}")
                metrics.append({"error": result.error})
                scores.append(0.0)
                exact.append(False)
                paper.append(False)
                continue
            m = copy.deepcopy(result.metrics) if k in used else result.metrics
            used.add(k)
            metrics.append(m)
            scores.append(t.score(m))
            exact.append(t.exact_success(m))
            # a task without the paper's rule (another world's) reports its exact rule there
            rule = getattr(t, "paper_success", None) or t.exact_success
            paper.append(bool(rule(m)))
        n = len(seed_list)
        out.append(
            TreeScore(
                True,
                (),
                round(sum(scores) / n, 6),
                sum(exact) / n,
                tuple(scores),
                tuple(metrics),
                t.name,
                seed_list,
                tuple(errors),
                tuple(exact),
                tuple(paper),
            )
        )
    return out


def _simulate(
    recipes: list[Recipe], *, serial: bool, workers: int, executor: str, progress: bool
) -> list[Result]:
    from .batch import evaluate

    if serial:
        size = min(64, max(1, len(recipes)))
        return evaluate(recipes, executor="serial", progress=progress, chunk_size=size)
    results = evaluate(
        recipes,
        workers=workers,
        executor=executor,  # type: ignore[arg-type]
        progress=progress,
    )
    if executor != "process":
        return results
    # A worker that died (a hard crash) broke the pool, which failed every chunk still pending:
    # rerun those in pools of their own, 64 then one at a time, so that only the killer fails.
    broken = [k for k, r in enumerate(results) if _broken(r)]
    for size in (64, 1):
        still: list[int] = []
        for lo in range(0, len(broken), size):
            part = broken[lo : lo + size]
            redo = evaluate(
                [recipes[k] for k in part], workers=2, chunk_size=len(part), progress=False
            )
            for k, r in zip(part, redo, strict=True):
                results[k] = r
                if _broken(r):
                    still.append(k)
        broken = still
    return results


def _broken(result: Result) -> bool:
    return bool(result.error) and str(result.error).startswith("BrokenProcessPool")


def _cpu_count() -> int:
    import os

    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


class Reward:
    """A trl-shaped reward (see :func:`make_reward`); ``last`` holds the last call's
    :class:`TreeScore` values (metrics for logs and datasets)."""

    def __init__(
        self,
        task: str | Task | None,
        *,
        seeds: Sequence[int] | int,
        steps: int,
        env: str,
        agent: type | str | None,
        grammar: Grammar | str | None,
        workers: int | None,
        default_task: str,
    ) -> None:
        self.task = None if task is None else get_task(task, env=env)
        self.seeds = _seeds(seeds)
        self.steps = int(steps)
        self.env = env
        self.agent = agent
        self.grammar = _resolve_grammar(grammar)
        self.workers = workers
        self.default_task = default_task
        self.last: list[TreeScore] = []
        self.__name__ = f"sim_reward_{self.task.name if self.task else 'task'}"

    def __call__(self, completions: Sequence[Any], **kwargs: Any) -> list[float]:
        tasks = self._row_tasks(len(completions), kwargs.get("task"))
        texts = [completion_text(c) for c in completions]
        self.last = score_trees(
            texts,
            tasks,
            env=self.env,
            seeds=self.seeds,
            steps=self.steps,
            workers=self.workers,
            agent=self.agent,
            grammar=self.grammar,
        )
        return [s.score for s in self.last]

    def _row_tasks(self, n: int, column: Any) -> list[str | Task]:
        if self.task is not None:
            return [self.task] * n
        if column is None:
            return [self.default_task] * n
        if isinstance(column, str | Task):
            return [column] * n
        rows = list(column)
        if len(rows) != n:
            raise ConfigError(f"the task column has {len(rows)} rows for {n} completions")
        return rows


def make_reward(
    task: str | Task | None = None,
    *,
    seeds: Sequence[int] | int = (0,),
    steps: int = 500,
    env: str = DEFAULT_ENV,
    agent: type | str | None = None,
    grammar: Grammar | str | None = None,
    workers: int | None = None,
    default_task: str = "maintain",
) -> Reward:
    """A trl-shaped reward, ``reward(completions, **kwargs) -> list[float]``: each completion's
    mean exact task score over ``seeds`` (0.0 when it is not exactly one valid tree).

    The task is ``task`` or, per completion, the ``task`` column trl passes from the dataset
    (``kwargs["task"]``), else ``default_task``. The returned object's ``last`` attribute holds
    the last call's :class:`TreeScore` values (metrics beside the scores).
    """
    return Reward(
        task,
        seeds=seeds,
        steps=steps,
        env=env,
        agent=agent,
        grammar=grammar,
        workers=workers,
        default_task=default_task,
    )


reward = make_reward()
"""The default reward: each row's ``task`` (else maintain), seed 0, 500 steps, Foraging-v1."""
