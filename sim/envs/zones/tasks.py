"""The zones world's tasks as data: goals, exact rules, side effects and scores.

A task is one *positive* goal and, optionally, the constraint ``avoid:hazard``:

* ``aggregate:T`` (``T`` in north, south, east, west, home, beacon): gather there: at least
  :data:`AGGREGATE_SHARE` of the robots in the zone or home at the end (for the beacon: within
  15 units of it), bunched (cohesion at most :data:`AGGREGATE_COHESION`, so a patrol spread
  over a zone is not an aggregation) and settled (at most :data:`AGGREGATE_MOVING` of the robots
  moving, so a flock sweeping through is not one either);
* ``disperse``: spread out and hold position: mean nearest-neighbour distance at least
  :data:`DISPERSE_NN` of the arena's side and at most :data:`DISPERSE_MOVING` of the robots
  still moving at the end;
* ``cover:Z`` (``Z`` a zone): patrol the zone: :data:`COVER_ZONE` of its grid cells visited and
  at least :data:`COVER_STAY` of the robots in it at the end; ``cover:arena``: explore:
  :data:`COVER_ARENA` of the arena's cells visited;
* ``flock``: move as one group: alignment at least :data:`FLOCK_ALIGNMENT`, cohesion at most
  :data:`FLOCK_COHESION`, at least :data:`FLOCK_MOVING` of the robots moving at the end;
* ``avoid:hazard``: no robot ever enters the hazard.

The canonical name lists the positive goal, then ``avoid:hazard``:
``"aggregate:north,avoid:hazard"``.
**Exact success**: the positive goal met and every side effect zero. Side effects, each a share
of the robots: ``left_in_hazard`` (robots in the hazard at the end: every task),
``entered_hazard`` (robots that ever entered it: tasks with ``avoid:hazard``), ``crowded``
(robots with another closer than 16 units at the end: ``disperse``).
**Score** in [0, 1]: the positive goal's progress (a goal not met counts
:data:`UNMET_FACTOR` of it) minus the summed side effects, at most :data:`SIDE_EFFECT_CAP` with
any side effect. The method names mirror :class:`sim.tasks.Task` (``name``, ``effect``,
``exact_success``, ``side_effects``, ``score``, ``outcome``, ``to_dict``); there is no paper rule.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from minions.core.errors import ConfigError

AGGREGATE_SHARE = 0.8
AGGREGATE_COHESION = 0.08
AGGREGATE_MOVING = 0.2
DISPERSE_NN = 0.17
DISPERSE_MOVING = 0.2
COVER_ZONE = 0.9
COVER_STAY = 0.5
COVER_ARENA = 0.6
FLOCK_ALIGNMENT = 0.9
FLOCK_COHESION = 0.06
FLOCK_MOVING = 0.8
UNMET_FACTOR = 0.5
"""A positive goal that is not met scores this share of its progress."""
SIDE_EFFECT_CAP = 0.25
"""The most a run with any side effect can score."""

ZONE_NAMES = ("north", "south", "east", "west")
TARGETS: dict[str, tuple[str | None, ...]] = {
    "aggregate": (*ZONE_NAMES, "home", "beacon"),
    "disperse": (None,),
    "cover": (*ZONE_NAMES, "arena"),
    "flock": (None,),
    "avoid": ("hazard",),
}
"""Each goal kind and the targets it takes (None: no target)."""
KIND_ORDER = tuple(TARGETS)
SYNONYMS = {"gather": "aggregate", "spread": "disperse", "patrol": "cover", "explore": "cover"}
"""Kind words the parser also reads (``explore`` alone is ``cover:arena``)."""


def _number(value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return 0.0
    return number if number == number else 0.0  # NaN counts as nothing


def _clip(value: float) -> float:
    return min(1.0, max(0.0, value))


def _share_key(target: str) -> str:
    return "share_near_beacon" if target == "beacon" else f"share_in_{target}"


@dataclass(frozen=True)
class ZoneGoal:
    """One goal: a kind and its target (see the module docstring)."""

    kind: str
    target: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in TARGETS:
            raise ConfigError(f"unknown goal kind {self.kind!r}; kinds: {', '.join(KIND_ORDER)}")
        allowed = TARGETS[self.kind]
        if self.target not in allowed:
            names = ", ".join(str(t) for t in allowed if t) or "none"
            raise ConfigError(f"goal {self.kind!r} takes target(s) {names}, got {self.target!r}")

    def __str__(self) -> str:
        return self.kind if self.target is None else f"{self.kind}:{self.target}"

    @property
    def positive(self) -> bool:
        """Whether the goal asks for something (every kind but ``avoid``)."""
        return self.kind != "avoid"

    @property
    def sort_key(self) -> tuple[int, str]:
        return (KIND_ORDER.index(self.kind), self.target or "")

    @property
    def metrics(self) -> tuple[str, ...]:
        """The metrics the goal's rule reads."""
        t = self.target or ""
        if self.kind == "aggregate":
            return (_share_key(t), "cohesion", "moving_share", f"mean_dist_to_{t}")
        if self.kind == "disperse":
            return ("nn_distance", "moving_share", "share_crowded")
        if self.kind == "cover":
            return ("coverage",) if t == "arena" else (f"coverage_{t}", f"share_in_{t}")
        if self.kind == "flock":
            return ("alignment", "cohesion", "moving_share")
        return ("share_entered_hazard",)

    def met(self, metrics: Mapping[str, Any]) -> bool:
        """Whether the goal's threshold is reached (an ``avoid`` goal: nobody entered)."""
        m = {key: _number(metrics.get(key)) for key in self.metrics}
        t = self.target or ""
        if self.kind == "aggregate":
            return (
                m[_share_key(t)] >= AGGREGATE_SHARE
                and m["cohesion"] <= AGGREGATE_COHESION
                and m["moving_share"] <= AGGREGATE_MOVING
            )
        if self.kind == "disperse":
            return m["nn_distance"] >= DISPERSE_NN and m["moving_share"] <= DISPERSE_MOVING
        if self.kind == "cover":
            if t == "arena":
                return m["coverage"] >= COVER_ARENA
            return m[f"coverage_{t}"] >= COVER_ZONE and m[f"share_in_{t}"] >= COVER_STAY
        if self.kind == "flock":
            return (
                m["alignment"] >= FLOCK_ALIGNMENT
                and m["cohesion"] <= FLOCK_COHESION
                and m["moving_share"] >= FLOCK_MOVING
            )
        return m["share_entered_hazard"] <= 0.0

    def progress(self, metrics: Mapping[str, Any]) -> float:
        """How far toward the goal, in [0, 1] (1 when met or beyond); 1 for ``avoid``."""
        m = {key: _number(metrics.get(key)) for key in self.metrics}
        t = self.target or ""
        if self.kind == "aggregate":
            share = min(1.0, m[_share_key(t)] / AGGREGATE_SHARE)
            near = _clip(1.0 - m[f"mean_dist_to_{t}"] / 0.5)
            bunched = min(1.0, AGGREGATE_COHESION / max(m["cohesion"], 1e-9))
            settled = _clip(1.0 - (m["moving_share"] - AGGREGATE_MOVING) / (1 - AGGREGATE_MOVING))
            return _clip(0.6 * share + 0.2 * near + 0.1 * bunched + 0.1 * settled)
        if self.kind == "disperse":
            spread = min(1.0, m["nn_distance"] / DISPERSE_NN)
            still = _clip(1.0 - (m["moving_share"] - DISPERSE_MOVING) / (1 - DISPERSE_MOVING))
            return _clip(0.7 * spread + 0.3 * still)
        if self.kind == "cover":
            if t == "arena":
                return _clip(m["coverage"] / COVER_ARENA)
            cells = min(1.0, m[f"coverage_{t}"] / COVER_ZONE)
            return _clip(0.5 * cells + 0.5 * min(1.0, m[f"share_in_{t}"] / COVER_STAY))
        if self.kind == "flock":
            parts = (
                min(1.0, m["alignment"] / FLOCK_ALIGNMENT),
                min(1.0, FLOCK_COHESION / max(m["cohesion"], 1e-9)),
                min(1.0, m["moving_share"] / FLOCK_MOVING),
            )
            return _clip(sum(parts) / len(parts))
        return 1.0

    def side_effects(self, metrics: Mapping[str, Any]) -> dict[str, float]:
        """The goal's own side effects, as shares of the robots."""
        if self.kind == "avoid":
            return {"entered_hazard": _clip(_number(metrics.get("share_entered_hazard")))}
        if self.kind == "disperse":
            return {"crowded": _clip(_number(metrics.get("share_crowded")))}
        return {}

    def describe(self) -> str:
        t = self.target
        if self.kind == "aggregate":
            where = (
                "at the beacon"
                if t == "beacon"
                else "at home"
                if t == "home"
                else f"in the {t} zone"
            )
            return f"gather {where}"
        if self.kind == "disperse":
            return "spread out and hold position"
        if self.kind == "cover":
            return "explore the whole arena" if t == "arena" else f"patrol the {t} zone"
        if self.kind == "flock":
            return "move together as one flock"
        return "never enter the hazard"


def composition(goals: tuple[ZoneGoal, ...] | list[ZoneGoal]) -> str:
    """The canonical name of ``goals`` (the positive goal first, then ``avoid`` goals)."""
    return ",".join(str(g) for g in sorted(goals, key=lambda g: g.sort_key))


@dataclass(frozen=True)
class ZoneTask:
    """A task: one positive goal and optional ``avoid`` constraints, with their exact rule and
    score (see the module docstring)."""

    name: str
    goals: tuple[ZoneGoal, ...]
    description: str = ""

    def __post_init__(self) -> None:
        goals = tuple(sorted(self.goals, key=lambda g: g.sort_key))
        if not goals or not all(isinstance(g, ZoneGoal) for g in goals):
            raise ConfigError(f"task {self.name!r} needs at least one ZoneGoal")
        positive = [g for g in goals if g.positive]
        if len(positive) != 1:
            raise ConfigError(
                f"task {self.name!r} needs exactly one goal that asks for something "
                f"(aggregate, disperse, cover or flock), got {len(positive)}: "
                f"{composition(goals) or 'none'}"
            )
        if len({str(g) for g in goals}) != len(goals):
            raise ConfigError(f"task {self.name!r} names a goal twice: {composition(goals)}")
        object.__setattr__(self, "goals", goals)
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError("a task needs a name")
        if not self.description:
            text = " and ".join(g.describe() for g in goals)
            object.__setattr__(self, "description", text[0].upper() + text[1:] + ".")

    @property
    def composition(self) -> str:
        """The canonical goal string (``"aggregate:north,avoid:hazard"``)."""
        return composition(self.goals)

    @property
    def effect(self) -> str:
        """What the exact rule asks: every goal counts, ``avoid`` ones too, so the effect is
        the composition (two tasks with the same effect have the same exact rule)."""
        return self.composition

    @property
    def positive(self) -> ZoneGoal:
        """The goal that asks for something."""
        return next(g for g in self.goals if g.positive)

    @property
    def constraints(self) -> tuple[ZoneGoal, ...]:
        """The ``avoid`` goals."""
        return tuple(g for g in self.goals if not g.positive)

    @property
    def metrics(self) -> tuple[str, ...]:
        """Every metric the task's rules read."""
        keys = [key for g in self.goals for key in g.metrics]
        return tuple(dict.fromkeys([*keys, "share_in_hazard"]))

    def side_effects(self, metrics: Mapping[str, Any]) -> dict[str, float]:
        """Every side effect, as shares of the robots (all zero for exact success)."""
        out = {"left_in_hazard": _clip(_number(metrics.get("share_in_hazard")))}
        for goal in self.goals:
            out |= goal.side_effects(metrics)
        return out

    def goals_met(self, metrics: Mapping[str, Any]) -> bool:
        return self.positive.met(metrics)

    def paper_success(self, metrics: Mapping[str, Any]) -> bool:
        """The paper has no rule for this world: its exact rule stands in, so a table's paper
        column equals its exact column here."""
        return self.exact_success(metrics)

    def exact_success(self, metrics: Mapping[str, Any]) -> bool:
        """The positive goal met and no side effect."""
        return self.goals_met(metrics) and not any(self.side_effects(metrics).values())

    def goal_score(self, metrics: Mapping[str, Any]) -> float:
        """The positive goal's progress (times :data:`UNMET_FACTOR` when not met)."""
        goal = self.positive
        value = goal.progress(metrics) * (1.0 if goal.met(metrics) else UNMET_FACTOR)
        return round(_clip(value), 6)

    def score(self, metrics: Mapping[str, Any]) -> float:
        """The score in [0, 1]: :meth:`goal_score` minus the summed side effects, at most
        :data:`SIDE_EFFECT_CAP` with any side effect."""
        effects = sum(self.side_effects(metrics).values())
        value = _clip(self.goal_score(metrics) - effects)
        if effects > 0:
            value = min(value, SIDE_EFFECT_CAP)
        return round(value, 6)

    def outcome(self, metrics: Mapping[str, Any]) -> dict[str, Any]:
        """Both rules (the paper's is the exact one here) and the score of one simulation
        (JSON-able)."""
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
            "goals": [{"kind": g.kind, "target": g.target} for g in self.goals],
            "metrics": list(self.metrics),
            "description": self.description,
        }


def implies(a: ZoneTask, b: ZoneTask) -> bool:
    """Whether every run that solves ``a`` exactly also solves ``b`` (same positive goal and
    ``a`` avoids at least what ``b`` avoids): a training task may not imply a test task."""
    return a.positive == b.positive and set(b.constraints) <= set(a.constraints)


# -- the parser and the registry -------------------------------------------------------------


def parse_goal(text: str) -> ZoneGoal:
    """One goal from ``kind`` or ``kind:target`` (synonyms: gather, spread, patrol, explore)."""
    word, _, target = text.strip().lower().partition(":")
    word, target = word.strip(), target.strip()
    if word == "explore" and not target:
        return ZoneGoal("cover", "arena")
    kind = SYNONYMS.get(word, word)
    if kind not in TARGETS:
        raise ConfigError(
            f"unknown goal {text.strip()!r}; kinds: {', '.join(KIND_ORDER)} "
            f"(also {', '.join(SYNONYMS)})"
        )
    return ZoneGoal(kind, target or None)


def parse_task(text: str) -> ZoneTask:
    """A task from its canonical name (``"aggregate:north,avoid:hazard"``, any order and
    spacing) or a registered task's name."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError("a task needs at least one goal, e.g. 'aggregate:north'")
    goals = tuple(parse_goal(part) for part in text.split(",") if part.strip())
    name = composition(goals)
    return _REGISTRY.get(name) or ZoneTask(name, goals)


def get_task(task: str | ZoneTask) -> ZoneTask:
    """A :class:`ZoneTask` from itself or its text (see :func:`parse_task`)."""
    return task if isinstance(task, ZoneTask) else parse_task(task)


def _all_tasks() -> list[ZoneTask]:
    out = []
    for kind in ("aggregate", "disperse", "cover", "flock"):
        for target in TARGETS[kind]:
            goal = ZoneGoal(kind, target)
            out.append(ZoneTask(str(goal), (goal,)))
            both = (goal, ZoneGoal("avoid", "hazard"))
            out.append(ZoneTask(composition(both), both))
    return out


_REGISTRY: dict[str, ZoneTask] = {t.name: t for t in _all_tasks()}


def list_tasks() -> list[ZoneTask]:
    """Every task of ``Zones-v0``: each positive goal alone and with ``avoid:hazard`` (26)."""
    return list(_REGISTRY.values())


def _register() -> None:
    """Offer these tasks and the suite through :mod:`sim.tasks` and :mod:`sim.suites`."""
    from pathlib import Path

    from ...suites import register_suite
    from ...tasks import _SPACES, register_task_space
    from .phrases import clauses, subtasks

    if ENV not in _SPACES:
        register_task_space(
            ENV, get=get_task, tasks=list_tasks, subtasks=subtasks, clauses=clauses, implies=implies
        )
    register_suite("zones-v0", Path(__file__).parent / "suites" / "zones-v0.json")


ENV = "Zones-v0"
_register()
