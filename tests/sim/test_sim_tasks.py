"""Tasks as data: goals, compositions, the registry, success and score; the paper's three."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import pytest

import minions
from minions.core.errors import ConfigError
from minions.core.primitives import actuator_action, condition
from sim import Env, register, registry, simulate, task_score, task_success
from sim.envs.foraging.tasks import AREAS, PARTS
from sim.envs.foraging.trees import CLEAN, FIND, FREEZE, MAINTAIN, task_tree
from sim.tasks import (
    Goal,
    Task,
    get_task,
    list_tasks,
    parse_goals,
    register_goals,
    register_task,
    score_trees,
)

SEEDS = range(6)


@pytest.mark.parametrize(
    ("task", "xml", "steps"),
    [
        ("find", FIND, 500),
        ("clean", CLEAN, 1000),
        ("maintain", MAINTAIN, 1000),
    ],
)
def test_hand_written_trees_reach_their_metrics(task: str, xml: str, steps: int) -> None:
    runs = [simulate(xml, seed=seed, steps=steps) for seed in SEEDS]
    wins = sum(m["task_success"][task] for m in runs)
    assert wins >= len(runs) - 1, [m["task_success"] for m in runs]
    assert sum(m["task_score"][task] > 0.5 for m in runs) >= len(runs) - 1


def test_maintain_is_solved_like_the_reference_tree() -> None:
    """The reference's hand-written maintain tree: 10 good in storage, 8–9 scrap in waste."""
    runs = [simulate(MAINTAIN, seed=seed) for seed in SEEDS]
    assert sum(m["good_parts_in_storage"] >= 9 for m in runs) >= len(runs) - 1
    assert sum(m["scrap_parts_in_waste"] >= 7 for m in runs) >= len(runs) - 1


def test_frozen_swarm_scores_nothing() -> None:
    for seed in (0, 1):
        m = simulate(FREEZE, seed=seed, steps=300)
        assert not any(m["task_success"].values())
        assert all(v == 0.0 for v in m["task_score"].values())
        assert m["good_parts_picked_up"] == m["scrap_parts_picked_up"] == 0
        assert m["total_parts_placed"] == 0 and m["agents_frozen"] == 10
        assert all(t.score(m) == 0.0 and not t.exact_success(m) for t in list_tasks())
        assert not any(t.paper_success(m) for t in list_tasks())


def test_simulate_keeps_the_paper_tasks_keys() -> None:
    m = simulate(FIND, seed=0, steps=300)
    assert set(m["task_success"]) == {"find", "clean", "maintain"} == set(m["task_score"])
    assert all(0.0 <= v <= 1.0 for v in m["task_score"].values())
    assert task_success(m) == m["task_success"] and task_score(m) == m["task_score"]
    assert m["task_score"]["maintain"] == get_task("good:storage,scrap:waste").score(m)


def test_the_paper_tasks_are_compositions() -> None:
    assert get_task("find").goals == (Goal("good"),)
    assert get_task("clean").goals == (Goal("scrap", "waste"),)
    assert get_task("maintain").goals == (Goal("good", "storage"), Goal("scrap", "waste"))
    assert get_task("scrap:waste, good:storage").name == "maintain"
    assert get_task("good").name == "find" and get_task("scrap:waste").name == "clean"
    assert get_task("maintain").metrics == (
        "good_parts_picked_up",
        "good_parts_in_storage",
        "scrap_parts_picked_up",
        "scrap_parts_in_waste",
    )
    assert get_task("clean").metrics == ("scrap_parts_picked_up", "scrap_parts_in_waste")
    assert get_task("find").metrics == ("good_parts_picked_up",)


def test_foraging_registers_the_suite_tasks() -> None:
    from sim.envs.foraging.tasks import NAMED
    from sim.suites import get_suite

    tasks = list_tasks("Foraging-v1")
    names = [t.name for t in tasks]
    assert {"find", "clean", "maintain"} <= set(names)
    assert len(set(names)) == len(names) and len({t.goals for t in tasks}) == len(tasks)
    assert names == [t.name for t in get_suite("foraging-v1").tasks]
    paper = json.loads((Path(minions.__file__).parent / "data" / "paper_prompts.json").read_text())
    texts = {p for spec in paper["tasks"].values() for p in spec["prompts"].values()}
    for t in tasks:
        assert t.description and t.description not in texts  # not the paper's prompts
        if t.name not in NAMED:
            assert t.name == t.composition
            assert get_task(t.name) is t and get_task(t.composition) is t


def test_the_fresh_prompt_set_asks_the_same_test_split() -> None:
    """``foraging-v1-fresh`` is foraging-v1 with a second hand-written prompt set: the same
    tasks, splits, kinds, steps and evaluation seeds, other prompts, none shared."""
    from sim.suites import get_suite

    a, b = get_suite("foraging-v1"), get_suite("foraging-v1-fresh")
    assert [(t.name, t.split, t.kind) for t in a.tasks] == [
        (t.name, t.split, t.kind) for t in b.tasks
    ]
    assert (a.env, a.steps, a.seeds(3)) == (b.env, b.steps, b.seeds(3))
    fresh = [p.text for _, p in b.test_prompts()]
    assert len(fresh) == 3 * len(b.split("test")) and len(set(fresh)) == len(fresh)
    assert not set(fresh) & {p.text for _, p in a.test_prompts()}


def test_any_composition_parses_canonically() -> None:
    t = get_task("scrap:source , good:construction")
    assert t.name == "good:construction,scrap:source" == t.composition
    assert t.goals == (Goal("good", "construction"), Goal("scrap", "source"))
    assert t.description == (
        "Bring good parts to the construction and bring scrap parts to the source."
    )
    assert parse_goals("scrap,good") == (Goal("good"), Goal("scrap"))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("gold", "unknown part type 'gold'; part types: good, scrap"),
        ("good:moon", "unknown area 'moon'; areas: base, storage, construction, source, waste"),
        ("good:", "unknown area ''"),
        ("", "each goal is 'part', 'part:area' or '!part'"),
        ("good,,scrap", "each goal is 'part', 'part:area' or '!part'"),
        ("!good", "only says what not to do"),
        ("!good:waste,scrap", "a negation names a part type only"),
        ("good:storage,good:waste", "more than one goal for good"),
        ("fly", "or a task name: find, clean, maintain"),
    ],
)
def test_bad_compositions_say_what_is_allowed(text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        get_task(text)


def test_goal_and_task_values_are_checked() -> None:
    with pytest.raises(ConfigError, match="lower-case name"):
        Goal("Good")
    with pytest.raises(ConfigError, match="one goal per part type"):
        Task("x", (Goal("good"), Goal("good", "storage")))
    with pytest.raises(ConfigError, match="at least one Goal"):
        Task("x", ())
    with pytest.raises(ConfigError, match="unknown part type 'ore'"):
        register_task(Task("ore-run", (Goal("ore"),)), env="Foraging-v1")
    with pytest.raises(ConfigError, match="already has task 'maintain'"):
        register_task(Task("keep", (Goal("scrap", "waste"), Goal("good", "storage"))))
    with pytest.raises(ConfigError, match="reads as a composition"):
        register_task(Task("good:waste", (Goal("scrap", "waste"),)))
    with pytest.raises(ConfigError, match="unknown environment 'Nowhere-v0'"):
        get_task("find", env="Nowhere-v0")


def test_every_allowed_area_has_its_metrics() -> None:
    m = simulate(MAINTAIN, seed=0, steps=200)
    for part in PARTS:
        assert m[f"n_{part}_parts"] == 10
        for area in AREAS:
            assert isinstance(m[f"{part}_parts_in_{area}"], int)
            assert 0.0 <= m[f"{part}_progress_to_{area}"] <= 1.0
    for area in AREAS:
        good, scrap = m[f"parts_dropped_in_{area}"]
        assert (m[f"good_parts_in_{area}"], m[f"scrap_parts_in_{area}"]) == (good, scrap)
    assert m["good_parts_in_base"] == m["good_parts_in_storage"] + m["good_parts_in_construction"]


def _outcomes(**counts: Any) -> dict[str, Any]:
    """A Foraging-v1 metrics dict: 10 parts of each type, nothing happened unless ``counts``
    says so (``good_parts_in_storage=10`` also places them: in_base and placed follow)."""
    m: dict[str, Any] = {"n_good_parts": 10, "n_scrap_parts": 10}
    for part in PARTS:
        m[f"{part}_parts_picked_up"] = counts.get(f"{part}_parts_picked_up", 0)
        for area in ("storage", "construction", "source", "waste"):
            m[f"{part}_parts_in_{area}"] = counts.get(f"{part}_parts_in_{area}", 0)
        m[f"{part}_parts_in_base"] = (
            m[f"{part}_parts_in_storage"] + m[f"{part}_parts_in_construction"]
        )
        places = ("storage", "construction", "source", "waste")
        m[f"{part}_parts_placed"] = sum(m[f"{part}_parts_in_{a}"] for a in places)
        m[f"{part}_parts_on_floor"] = counts.get(f"{part}_parts_on_floor", 0)
        m[f"{part}_parts_carried"] = counts.get(f"{part}_parts_carried", 0)
        for area in AREAS:
            full = m[f"{part}_parts_in_{area}"] / 10
            m[f"{part}_progress_to_{area}"] = counts.get(f"{part}_progress_to_{area}", full)
    return m


def test_score_and_success_from_metrics() -> None:
    t = get_task("good:construction,scrap:waste")
    assert t.score({}) == 0.0 and not t.exact_success({}) and not t.paper_success({})
    full = _outcomes(
        good_parts_picked_up=10,
        good_parts_in_construction=10,
        scrap_parts_picked_up=10,
        scrap_parts_in_waste=10,
    )
    assert t.score(full) == 1.0 and t.exact_success(full) and t.paper_success(full)
    carried = _outcomes(
        good_parts_picked_up=10,
        good_parts_carried=10,
        good_progress_to_construction=1.0,
        scrap_parts_picked_up=10,
        scrap_parts_carried=10,
        scrap_progress_to_waste=1.0,
    )
    # carried all the way, never dropped: 0.2 per goal, halved for a goal not met
    assert t.score(carried) == pytest.approx(0.1) and not t.exact_success(carried)
    one = {**full, "scrap_parts_in_waste": 1, "scrap_parts_placed": 1, "scrap_parts_carried": 9}
    assert t.paper_success(one)  # the paper's rule: above zero
    assert not t.exact_success(one)  # the exact rule: at least half delivered
    assert t.score(one) < 1.0
    weird = {**full, "good_parts_in_construction": "many", "scrap_progress_to_waste": float("nan")}
    assert 0.0 <= t.score(weird) <= 1.0
    find = get_task("find")
    assert find.score(_outcomes(good_parts_picked_up=4)) == 0.2  # 0.4, halved: not met
    assert not find.exact_success(_outcomes(good_parts_picked_up=4))  # under half
    assert find.exact_success(_outcomes(good_parts_picked_up=5))


@pytest.mark.parametrize(
    ("task", "counts", "side"),
    [
        # a part type the task does not name is never picked up
        ("find", {"good_parts_picked_up": 10, "scrap_parts_picked_up": 3}, {"scrap": 0.3}),
        # a pick-up goal places its parts nowhere
        ("find", {"good_parts_picked_up": 10, "good_parts_in_storage": 10}, {"good": 1.0}),
        # a delivery's parts go to its own area only, never elsewhere or on the floor
        (
            "clean",
            {"scrap_parts_picked_up": 10, "scrap_parts_in_waste": 6, "scrap_parts_in_source": 2},
            {"scrap": 0.2},
        ),
        (
            "clean",
            {"scrap_parts_picked_up": 10, "scrap_parts_in_waste": 6, "scrap_parts_on_floor": 4},
            {"scrap": 0.4},
        ),
        # areas that contain each other are one: the base holds the storage
        (
            "good:base",
            {
                "good_parts_picked_up": 10,
                "good_parts_in_storage": 5,
                "good_parts_in_construction": 5,
            },
            {},
        ),
        (
            "good:storage",
            {
                "good_parts_picked_up": 10,
                "good_parts_in_storage": 8,
                "good_parts_in_construction": 2,
            },
            {"good": 0.2},
        ),
        # a negation: the type is never touched
        (
            "!good,scrap:source",
            {"scrap_parts_picked_up": 8, "scrap_parts_in_source": 8, "good_parts_picked_up": 1},
            {"good": 0.1},
        ),
    ],
)
def test_side_effects(task: str, counts: dict[str, int], side: dict[str, float]) -> None:
    t = get_task(task)
    m = _outcomes(**counts)
    effects = t.side_effects(m)
    assert {p: v for p, v in effects.items() if v} == pytest.approx(side)
    assert t.exact_success(m) == (not side and t.goals_met(m))
    want = max(0.0, t.goal_score(m) - sum(side.values()))
    assert t.score(m) == pytest.approx(min(want, 0.25) if side else want, abs=1e-6)


def test_doing_more_than_asked_costs_a_full_goal() -> None:
    """The maintain outcome on clean and find: every part of the other type moved too, so the
    score drops to 0; the paper's rule still calls both a success."""
    everything = _outcomes(
        good_parts_picked_up=10,
        good_parts_in_storage=10,
        scrap_parts_picked_up=10,
        scrap_parts_in_waste=10,
    )
    for name in ("find", "clean"):
        t = get_task(name)
        assert t.paper_success(everything) and not t.exact_success(everything)
        assert t.score(everything) == 0.0
    assert get_task("maintain").exact_success(everything)
    dumped = _outcomes(
        good_parts_picked_up=10,
        good_parts_in_waste=10,
        scrap_parts_picked_up=10,
        scrap_parts_in_waste=10,
    )
    assert get_task("clean").score(dumped) == 0.0
    assert get_task("maintain").score(dumped) == 0.0  # good parts in the waste


def test_reversal_and_negation_parse_and_score() -> None:
    rev = get_task("scrap:storage , good:waste")
    assert rev.name == "good:waste,scrap:storage" and rev.effect == rev.composition
    neg = get_task("scrap:source,!good")
    assert neg.name == "!good,scrap:source" and neg.effect == "scrap:source"
    assert neg.goals == (Goal("good", never=True), Goal("scrap", "source"))
    assert neg.positive == (Goal("scrap", "source"),)
    assert neg.metrics == ("scrap_parts_picked_up", "scrap_parts_in_source")
    assert neg.description == "Bring scrap parts to the source and leave the good parts alone."
    assert get_task("!good,scrap:waste").effect == get_task("clean").composition
    usual = _outcomes(
        good_parts_picked_up=10,
        good_parts_in_storage=10,
        scrap_parts_picked_up=10,
        scrap_parts_in_waste=10,
    )
    reversed_ = _outcomes(
        good_parts_picked_up=10,
        good_parts_in_waste=10,
        scrap_parts_picked_up=10,
        scrap_parts_in_storage=10,
    )
    assert rev.exact_success(reversed_) and rev.score(reversed_) == 1.0
    assert not rev.exact_success(usual) and rev.score(usual) == 0.0
    only_scrap = _outcomes(scrap_parts_picked_up=10, scrap_parts_in_source=10)
    assert neg.exact_success(only_scrap) and neg.score(only_scrap) == 1.0
    both = _outcomes(scrap_parts_picked_up=10, scrap_parts_in_source=10, good_parts_picked_up=5)
    assert not neg.exact_success(both) and neg.score(both) == pytest.approx(0.25)  # the cap


def test_half_a_task_earns_a_quarter() -> None:
    """Two goals combine as half their minimum plus half their mean: one goal done perfectly
    and the other not at all scores 0.25 (under a third of doing both), and a side effect of
    any size caps the score at 0.25."""
    t = get_task("maintain")
    half = _outcomes(scrap_parts_picked_up=10, scrap_parts_in_waste=10)
    assert t.goal_score(half) == pytest.approx(0.25) and t.score(half) == pytest.approx(0.25)
    both = _outcomes(
        good_parts_picked_up=10,
        good_parts_in_storage=10,
        scrap_parts_picked_up=10,
        scrap_parts_in_waste=10,
    )
    assert t.score(both) == 1.0
    one_extra = _outcomes(
        good_parts_picked_up=10, good_parts_in_storage=10, scrap_parts_picked_up=1
    )
    good = get_task("good:storage")
    assert good.goal_score(one_extra) == 1.0 and good.score(one_extra) == 0.25


def test_metrics_without_outcomes_are_refused() -> None:
    """Metrics of an environment that does not say where parts ended cannot be scored exactly
    (scoring them as free of side effects would reward any tree)."""
    with pytest.raises(ConfigError, match="lack 'good_parts_placed'"):
        get_task("find").score({"n_good_parts": 10, "good_parts_picked_up": 4})


@pytest.mark.parametrize(
    ("name", "tree"), [("find", FIND), ("clean", CLEAN), ("maintain", MAINTAIN)]
)
def test_the_paper_trees_solve_only_their_task(name: str, tree: str) -> None:
    """One tree no longer passes all three paper tasks: each paper tree exactly solves its own
    task and neither of the other two (the paper's rule passes MAINTAIN on all three)."""
    names = ["find", "clean", "maintain"]
    got = score_trees([tree] * 3, names, seeds=(0, 1), steps=1000, workers=1)
    exact = {n: s.success_rate for n, s in zip(names, got, strict=True)}
    assert exact[name] == 1.0
    assert all(exact[n] == 0.0 for n in names if n != name), exact


def test_carrying_toward_the_target_scores_a_little() -> None:
    clean = get_task("clean")
    base = _outcomes(scrap_parts_picked_up=2, scrap_parts_carried=2)
    nearer = clean.score({**base, "scrap_progress_to_waste": 0.5})
    assert nearer > clean.score(base) > 0
    delivered = _outcomes(scrap_parts_picked_up=2, scrap_parts_in_waste=1, scrap_parts_carried=1)
    assert nearer < clean.score(delivered)


@pytest.mark.parametrize("name", ["good:base", "scrap:base", "good:waste,scrap:waste"])
def test_task_trees_do_their_task(name: str) -> None:
    scores = score_trees([task_tree(name)], name, seeds=(0, 1), steps=500)
    assert scores[0].success_rate == 1.0 and scores[0].score > 0.5, scores[0]


# -- an environment of the tests' own registers its tasks ---------------------------------------


class Hauler:
    """One robot that mines ore and unloads it at the depot, as counters."""

    def __init__(self, env: DepotEnv) -> None:
        self.env = env

    @condition(description="Ore is left to mine.")
    def is_ore_left(self) -> bool:
        return self.env.mined < self.env.ore

    @actuator_action(description="Mine one ore.")
    def mine(self) -> bool:
        if self.env.holding or self.env.mined >= self.env.ore:
            return False
        self.env.mined += 1
        self.env.holding = True
        return True

    @actuator_action(description="Unload the ore at the depot.")
    def unload(self) -> bool:
        if not self.env.holding:
            return False
        self.env.holding = False
        self.env.unloaded += 1
        return True


class DepotEnv(Env):
    agent_class: ClassVar[type] = Hauler

    def __init__(self, *, ore: int = 5, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.ore = ore

    def setup(self) -> None:
        self.mined = self.unloaded = 0
        self.holding = False

    def agent_views(self) -> Sequence[object]:
        return [self.agent(self)]

    def advance(self) -> None:
        return None

    def metrics(self) -> dict[str, Any]:
        return {
            "n_ore_parts": self.ore,
            "ore_parts_picked_up": self.mined,
            "ore_parts_in_depot": self.unloaded,
            "ore_progress_to_depot": self.unloaded / self.ore,
            # where the ore ended: the exact rules read these
            "ore_parts_placed": self.unloaded,
            "ore_parts_on_floor": 0,
            "ore_parts_carried": int(self.holding),
        }


def test_an_environment_registers_its_own_tasks() -> None:
    if "Depot-v0" not in registry:
        register("Depot-v0", DepotEnv)
        register_goals("Depot-v0", parts=("ore",), areas=("depot",))
        register_task(Task("haul", (Goal("ore", "depot"),), "Haul the ore."), env="Depot-v0")
    assert [t.name for t in list_tasks("Depot-v0")] == ["haul"]
    assert get_task("ore:depot", env="Depot-v0").name == "haul"
    assert get_task("ore", env="Depot-v0").name == "ore"
    with pytest.raises(ConfigError, match="unknown part type 'good'; part types: ore"):
        get_task("good:depot", env="Depot-v0")
    unload = "<Sequence><ActuatorAction>unload</ActuatorAction></Sequence>"
    mine = "<Sequence><ActuatorAction>mine</ActuatorAction></Sequence>"
    hauls = f"<BehaviorTree><Selector>{unload}{mine}</Selector></BehaviorTree>"
    mines = f"<BehaviorTree>{mine}</BehaviorTree>"
    foraging = MAINTAIN  # the robot's primitives are not the hauler's
    got = score_trees([hauls, mines, foraging], "haul", env="Depot-v0", seeds=(0, 1), steps=20)
    assert got[0].valid and got[0].score == 1.0 and got[0].success_rate == 1.0
    # one ore held, none in: 0.1 x 1/5, halved for a goal not met
    assert got[1].valid and got[1].score == pytest.approx(0.5 * 0.1 * 1 / 5)
    assert got[1].success_rate == 0
    assert not got[2].valid and "unknown-primitive" in got[2].issues[0]
    assert "task_success" not in got[0].metrics[0]  # foraging's annotation stays in foraging
    with pytest.raises(ConfigError, match="registers no tasks"):
        if "Bare-v0" not in registry:
            register("Bare-v0", DepotEnv)
        get_task("ore", env="Bare-v0")
