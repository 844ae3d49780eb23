"""A stand-in for the task compositions of ``sim.tasks`` (issue 8 §3) until they land there.

Same names and rules as the interface the reward helper builds: a :class:`Goal` says what should
happen to one part type (picked up, or delivered to an area), a :class:`Task` is a tuple of goals
whose canonical name is its composition (``"good:storage,scrap:waste"``) unless it is one of the
paper's three. Success is the paper's rule (each metric above zero); the score in [0, 1] is,
per goal, 0.25 x the share picked up + 0.25 x progress toward the area (where the environment
measures it, else the share delivered) + 0.5 x the share delivered, averaged over goals.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

PARTS = ("good", "scrap")
AREAS = ("base", "storage", "construction", "source", "waste")
PAPER = {"find": "good", "clean": "scrap:waste", "maintain": "good:storage,scrap:waste"}


@dataclass(frozen=True)
class Goal:
    part: str
    area: str | None = None

    def __post_init__(self) -> None:
        if self.part not in PARTS:
            raise ValueError(f"unknown part {self.part!r}; parts: {', '.join(PARTS)}")
        if self.area is not None and self.area not in AREAS:
            raise ValueError(f"unknown area {self.area!r}; areas: {', '.join(AREAS)}")

    @property
    def text(self) -> str:
        return self.part if self.area is None else f"{self.part}:{self.area}"

    def metrics(self) -> tuple[str, ...]:
        picked = f"{self.part}_parts_picked_up"
        return (picked,) if self.area is None else (picked, _delivered_key(self))


def _delivered_key(goal: Goal) -> str:
    special = {
        ("good", "storage"): "good_parts_in_storage",
        ("scrap", "waste"): "scrap_parts_in_waste",
    }
    return special.get((goal.part, str(goal.area)), f"{goal.part}_parts_in_{goal.area}")


def _value(metrics: Mapping[str, Any], key: str) -> float:
    if key in metrics:
        return float(metrics[key])
    part, _, area = key.partition("_parts_in_")
    pair = metrics.get(f"parts_dropped_in_{area}")
    if isinstance(pair, Sequence) and len(pair) == 2:
        return float(pair[PARTS.index(part)])
    return 0.0


@dataclass(frozen=True)
class Task:
    name: str
    goals: tuple[Goal, ...]
    description: str = ""

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(k for g in self.goals for k in g.metrics())

    def success(self, metrics: Mapping[str, Any]) -> bool:
        return all(_value(metrics, k) > 0 for k in self.metrics)

    def score(self, metrics: Mapping[str, Any]) -> float:
        n = int(metrics.get("n_parts", 0)) // 2 or 1
        total = 0.0
        for g in self.goals:
            picked = min(1.0, _value(metrics, f"{g.part}_parts_picked_up") / n)
            if g.area is None:
                total += picked
                continue
            delivered = min(1.0, _value(metrics, _delivered_key(g)) / n)
            key = f"{g.part}_progress_to_{g.area}"
            progress = float(metrics[key]) if key in metrics else delivered
            total += 0.25 * picked + 0.25 * progress + 0.5 * delivered
        return round(total / len(self.goals), 6)


def _canonical(goals: Sequence[Goal]) -> str:
    return ",".join(g.text for g in sorted(goals, key=lambda g: (PARTS.index(g.part), g.text)))


def get_task(name: str) -> Task:
    text = PAPER.get(name, name)
    goals = []
    for piece in text.split(","):
        part, _, area = piece.strip().partition(":")
        goals.append(Goal(part, area or None))
    if len({g.part for g in goals}) != len(goals):
        raise ValueError(f"task {name!r} names a part type twice")
    canonical = _canonical(goals)
    paper = {v: k for k, v in PAPER.items()}
    ordered = tuple(sorted(goals, key=lambda g: (PARTS.index(g.part), g.text)))
    return Task(paper.get(canonical, canonical), ordered, canonical)


EXTRA = (
    "scrap",
    "good,scrap",
    "good:storage",
    "good:construction",
    "good:base",
    "good:waste",
    "scrap:source",
    "scrap:construction",
    "good:construction,scrap:waste",
    "good:storage,scrap:source",
    "good:construction,scrap:source",
    "good,scrap:waste",
)


def list_tasks(env: str = "Foraging-v0") -> list[Task]:
    return [get_task(n) for n in (*PAPER, *EXTRA)]


@dataclass(frozen=True)
class TreeScore:
    valid: bool
    issues: tuple[str, ...]
    score: float
    success_rate: float
    scores: tuple[float, ...]
    metrics: tuple[dict[str, Any], ...]


def score_trees(
    trees: Sequence[str],
    task: Any,
    *,
    env: str = "Foraging-v0",
    seeds: Sequence[int] = (0,),
    steps: int = 500,
    workers: int | None = None,
    agent: Any = None,
    grammar: Any = None,
) -> list[TreeScore]:
    import sim
    from minions import Validator, default_grammar, load_agent, load_grammar, parse_xml

    tasks = [task] * len(trees) if isinstance(task, (str, Task)) else list(task)
    agent_cls = load_agent(agent) if isinstance(agent, str) else agent
    if agent_cls is None:
        agent_cls = sim.registry[env].env_class().agent_class
    gram = load_grammar(grammar) if isinstance(grammar, str) else grammar or default_grammar()
    validator = Validator(gram, agent_cls)
    params: dict[str, Any] = {"steps": steps}
    if agent is not None:
        params["agent"] = agent
    out: list[TreeScore | None] = [None] * len(trees)
    recipes = []
    for i, xml in enumerate(trees):
        try:
            report = validator.validate(parse_xml(xml))
            issues = tuple(str(x) for x in report.issues)
        except Exception as exc:
            issues = (str(exc),)
        if issues:
            out[i] = TreeScore(False, issues, 0.0, 0.0, (), ())
            continue
        recipes += [sim.Recipe(xml, env=env, seed=s, params=params, tag=i) for s in seeds]
    runs: dict[int, list[dict[str, Any]]] = {}
    for result in sim.evaluate(recipes, workers=workers, progress=False):
        runs.setdefault(result.recipe.tag, []).append(result.metrics or {})
    for i, ms in runs.items():
        spec: Any = tasks[i]
        t: Any = get_task(spec) if isinstance(spec, str) else spec
        scores = tuple(t.score(m) for m in ms)
        rate = sum(t.success(m) for m in ms) / len(ms)
        out[i] = TreeScore(True, (), sum(scores) / len(scores), rate, scores, tuple(ms))
    return [s for s in out if s is not None]
