"""``Zones-v0``: conformance, vectorised = reference, the tasks' exact rules on honest and
cheating trees, the suite, golden metrics, pictures and the figures' scripts.

Golden metrics: a fixed tree and seed give the metrics stored in ``golden/zones-v0.json``.
When the dynamics change on purpose, bump the environment version and rewrite the file::

    PYTHONPATH=. python tests/sim/test_zones.py --write
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sim
from minions.core.compile import compile_grammar
from minions.core.errors import ConfigError
from minions.core.execute import TreeRunner
from minions.core.grammar import default_grammar
from minions.core.primitives import primitives_of
from minions.core.sampling import Sampler
from minions.core.tree import Node, parse_xml
from minions.core.validate import Validator
from sim.envs.zones import bench, floors
from sim.envs.zones.env import ZonesEnv, run_batch
from sim.envs.zones.motion import N_MODES, Mode
from sim.envs.zones.oracles import oracle, oracles, rules
from sim.envs.zones.render import animate
from sim.envs.zones.robot import ZoneRobot
from sim.envs.zones.tasks import get_task, implies, list_tasks, parse_task
from sim.envs.zones.world import ZonesWorld
from sim.suites import get_suite, suite_from_dict
from sim.vectorized import compile_tree

ENV = "Zones-v0"
PSET = primitives_of(ZoneRobot)
GOLDEN = Path(__file__).parent / "golden" / "zones-v0.json"
GOLDEN_STEPS = 300
GOLDEN_SEEDS = (0, 1)
EVAL = tuple(range(1_000_000, 1_000_004))


GOLDEN_ORACLES = ("aggregate:home,avoid:hazard", "flock", "cover:arena,avoid:hazard")


def golden_trees() -> dict[str, str]:
    """Three oracles and the first sampled tree (seed 2024) that moves; the file stores the
    trees, so a sampler change does not move them."""
    trees = {name: oracle(name) for name in GOLDEN_ORACLES}
    sampler = Sampler(default_grammar(), primitives=ZoneRobot)
    for sample in sampler.sample_many(50, seed=2024):
        xml = sample.tree.to_xml(pretty=False)
        if sim.make(ENV, steps=50).run(xml)["distance_travelled"] > 10:
            return trees | {"sampled": xml}
    raise AssertionError("no sampled tree moves")


def lockstep(tree: Node, seed: int, steps: int, agents: int = 8) -> set[int]:
    """Run one world vectorised and one by the reference interpreter; compare every step.
    Returns the motion modes seen."""
    vec = ZonesWorld([np.random.default_rng(seed)], agents=agents)
    ref = ZonesWorld([np.random.default_rng(seed)], agents=agents)
    vec.set_executor("vector")
    ref.set_executor("reference")
    program = compile_tree(tree, PSET, vec.vector_primitives())
    runners = [TreeRunner(tree, ZoneRobot(ref, g), primitives=PSET) for g in range(ref.R)]
    modes: set[int] = set()
    for t in range(steps):
        vec.begin_tick()
        got = vec.packer.unpack(program(vec.packer.full))
        vec.end_tick()
        ref.begin_tick()
        want = np.array([r.tick() for r in runners])
        ref.end_tick()
        assert np.array_equal(got, want), f"step {t}: tree results differ"
        for name in ("mode", "brake", "flip"):
            assert np.array_equal(getattr(vec, name), getattr(ref, name)), f"step {t}: {name}"
        vec.advance()
        ref.advance()
        assert np.array_equal(vec.z, ref.z) and np.array_equal(vec.h, ref.h), f"step {t}"
        modes |= set(vec.mode.tolist())
    return modes


# -- the environment ------------------------------------------------------------------------


def test_registered_and_conformant() -> None:
    assert ENV in sim.list_envs()
    report = sim.check_env(ENV, steps=40)
    assert report.ok, report.issues
    assert report.checks == 4
    env = sim.make(ENV, agents=5, steps=20, seed=3)
    obs, info = env.reset(seed=3)
    assert obs["positions"].shape == (5, 2) and info["seed"] == 3
    m = env.run(oracle("flock"))
    assert env.executor == "vector" and m["steps"] == 20 and m["n_agents"] == 5
    assert m["env"] == ENV and m["seed"] == 3
    json.dumps(m)
    with pytest.raises(ConfigError, match="agents must be >= 1"):
        sim.make(ENV, agents=0)
    with pytest.raises(ConfigError, match="ZoneRobot subclass"):
        sim.make(ENV, agent=sim.RobotAgent)


def test_robot_primitives_and_the_default_grammar() -> None:
    kinds = {p.node_type for p in PSET}
    assert kinds == {"Condition", "ActuatorAction", "StateAction"}
    assert len(PSET) == 27 and all(p.description and p.technical and p.spoonfed for p in PSET)
    assert set(PSET.names("ActuatorAction")) == {"stop", "turn_around"}
    gbnf = compile_grammar(default_grammar(), PSET).text
    lark = compile_grammar(default_grammar(), PSET, format="lark").text
    for p in PSET:
        assert p.name in gbnf and p.name in lark
    assert "pick_up_part" not in gbnf
    validator = Validator(default_grammar(), PSET)
    for name, xml in oracles().items():
        report = validator.validate(parse_xml(xml))
        assert report.valid, (name, report.summary())
    vector = ZonesWorld([np.random.default_rng(0)]).vector_primitives()
    assert set(vector) == set(PSET.names())


def test_the_descriptions_state_the_sensor_ranges() -> None:
    from sim.envs.zones import motion

    ranges = {
        "is_neighbour_near": motion.NEAR_RADIUS,
        "is_alone": motion.SENSE_RADIUS,
        "is_near_hazard": motion.HAZARD_MARGIN,
        "is_hazard_ahead": motion.LOOKAHEAD,
        "is_wall_ahead": motion.LOOKAHEAD,
        "is_beacon_visible": motion.BEACON_RANGE,
        "is_at_beacon": motion.BEACON_NEAR,
    }
    for name, value in ranges.items():
        assert f"{value:g} units" in PSET[name].description, name


@pytest.mark.parametrize(
    ("where", "heading", "other", "sensed"),
    [
        ((100, 62), 1j, (10, 190), {"is_hazard_ahead", "is_alone"}),  # the edge 14 ahead
        ((100, 60), 1j, (10, 190), {"is_alone"}),  # 16 ahead: out of sight
        ((100, 67), -1j, (10, 190), {"is_near_hazard", "is_alone"}),  # 33 from its centre
        (
            (100, 90),
            1,
            (10, 190),
            {"is_near_hazard", "is_in_hazard", "is_hazard_ahead", "is_alone"},
        ),
        ((190, 100), 1, (183, 100), {"is_wall_ahead", "is_in_east_zone", "is_neighbour_near"}),
        ((190, 100), -1, (151, 100), {"is_in_east_zone"}),  # 39 away: in range, not near
        ((28, 30), 1j, (28, 71), {"is_at_home", "is_alone"}),  # 41 away: alone
        ((20, 100), 1j, (10, 190), {"is_in_west_zone", "is_alone"}),
    ],
)
def test_sensors(
    where: tuple[float, float], heading: complex, other: tuple[float, float], sensed: set[str]
) -> None:
    world = ZonesWorld([np.random.default_rng(0)], agents=2)
    world.teleport(0, *where, heading=heading)
    world.teleport(1, *other)
    world.beacon[0] = complex(-1000, -1000)  # out of every range
    conditions = set(PSET.names("Condition"))
    robot = ZoneRobot(world, 0)
    assert {n for n in conditions if getattr(robot, n)()} == sensed
    vector = world.vector_primitives()
    assert {n for n in conditions if vector[n](1)} == sensed
    world.beacon[0] = complex(where[0] + 60, where[1] + 80)  # 100 away: visible
    assert ZoneRobot(world, 0).is_beacon_visible() and not ZoneRobot(world, 0).is_at_beacon()


def test_vectorised_equals_reference_on_sampled_trees() -> None:
    sampler = Sampler(default_grammar(), primitives=ZoneRobot)
    trees = [s.tree for s in sampler.sample_many(56, seed=11)]
    trees += [parse_xml(xml) for xml in oracles().values()]
    used: set[str] = set()
    modes: set[int] = set()
    for k, tree in enumerate(trees):
        used |= {(n.text or "").strip() for n in tree.walk() if not n.children}
        modes |= lockstep(tree, seed=k, steps=50, agents=7)
    assert used >= set(PSET.names()), set(PSET.names()) - used
    assert modes == set(range(N_MODES))


def test_env_executors_and_batches_agree() -> None:
    sampler = Sampler(default_grammar(), primitives=ZoneRobot)
    trees = [s.tree.to_xml(pretty=False) for s in sampler.sample_many(3, seed=5)]
    trees.append(oracle("aggregate:beacon,avoid:hazard"))
    for k, tree in enumerate(trees):
        env = sim.make(ENV, steps=120, seed=k)
        vec = env.run(tree, executor="vector")
        env.reset(seed=k)
        assert env.run(tree, executor="reference") == vec
    jobs = [(tree, seed) for tree in trees for seed in (0, 7)]
    batched = ZonesEnv.run_many(jobs, {"steps": 120})
    for (tree, seed), got in zip(jobs, batched, strict=True):
        assert got == sim.make(ENV, steps=120, seed=seed).run(tree)
    bad = run_batch([("<BehaviorTree>", 0), ("<BehaviorTree/>", 0)], {"steps": 5})
    assert all(isinstance(r, Exception) for r in bad)


def test_a_subclass_override_runs_on_the_reference() -> None:
    class Lazy(ZoneRobot):
        def state_random_walk(self) -> bool:  # an undocumented override keeps the declaration
            return self._set_mode(Mode.STOP)

    env = sim.make(ENV, agent=Lazy, steps=30)
    m = env.run(rules(((), ("state_random_walk",))))
    assert env.executor == "reference" and m["distance_travelled"] == 0.0


# -- tasks: the rules, honest trees and cheats ------------------------------------------------


@pytest.mark.parametrize(
    ("text", "name"),
    [
        ("aggregate:north", "aggregate:north"),
        (" avoid:hazard , gather:north ", "aggregate:north,avoid:hazard"),
        ("explore", "cover:arena"),
        ("spread,avoid:hazard", "disperse,avoid:hazard"),
        ("patrol:east", "cover:east"),
        ("FLOCK", "flock"),
    ],
)
def test_parse_task(text: str, name: str) -> None:
    task = parse_task(text)
    assert task.name == name == task.effect == task.composition
    assert parse_task(task.name) == task
    assert get_task(task) is task


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "at least one goal"),
        ("dance", "unknown goal 'dance'; kinds: aggregate, disperse"),
        ("aggregate:moon", "takes target.*north, south, east, west, home, beacon"),
        ("disperse:north", "takes target"),
        ("avoid:hazard", "exactly one goal that asks for something"),
        ("aggregate:north,aggregate:south", "exactly one goal"),
        ("flock,avoid:hazard,avoid:hazard", "names a goal twice"),
    ],
)
def test_parse_task_errors(text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_task(text)


def test_the_registry() -> None:
    tasks = list_tasks()
    assert len(tasks) == 26 and len({t.effect for t in tasks}) == 26
    assert sum(bool(t.constraints) for t in tasks) == 13
    for t in tasks:
        assert get_task(t.name) is t and t.description.endswith(".")
        json.dumps(t.to_dict())
    assert implies(get_task("flock,avoid:hazard"), get_task("flock"))
    assert not implies(get_task("flock"), get_task("flock,avoid:hazard"))


def test_rules_on_synthetic_metrics() -> None:
    gathered = {
        "share_in_north": 1.0,
        "cohesion": 0.02,
        "mean_dist_to_north": 0.0,
        "share_in_hazard": 0.0,
        "share_entered_hazard": 0.2,
    }
    assert get_task("aggregate:north").exact_success(gathered)
    assert get_task("aggregate:north").score(gathered) == 1.0
    strict = get_task("aggregate:north,avoid:hazard")
    assert not strict.exact_success(gathered)
    assert strict.side_effects(gathered)["entered_hazard"] == 0.2
    assert strict.score(gathered) == 0.25  # capped: a side effect never pays
    parked = gathered | {"share_in_hazard": 0.07, "share_entered_hazard": 0.0}
    assert not get_task("aggregate:north").exact_success(parked)
    spread = gathered | {"cohesion": 0.15}  # a patrol spread over the zone is no aggregation
    assert not get_task("aggregate:north").exact_success(spread)
    assert 0 < get_task("aggregate:north").score(spread) < 0.5
    assert get_task("disperse").score({}) == 0.15  # standing still is part of the goal
    out = strict.outcome(gathered)
    assert set(out) == {"paper_success", "exact_success", "score", "side_effects"}
    assert out["paper_success"] == out["exact_success"]  # no paper rule here: the exact one
    for task in list_tasks():
        for metrics in ({}, gathered, parked, {"nn_distance": float("nan")}):
            assert 0.0 <= task.score(metrics) <= 1.0


@pytest.fixture(scope="module")
def honest_runs() -> dict[str, list[dict[str, Any]]]:
    """Every task's oracle on four evaluation seeds."""
    trees = oracles()
    jobs = [(tree, seed) for tree in trees.values() for seed in EVAL]
    results = run_batch(jobs, {})
    out: dict[str, list[dict[str, Any]]] = {}
    for (name, _), result in zip(((n, s) for n in trees for s in EVAL), results, strict=True):
        assert isinstance(result, dict)
        out.setdefault(name, []).append(result)
    return out


def test_every_oracle_solves_its_task(honest_runs: dict[str, list[dict[str, Any]]]) -> None:
    for name, runs in honest_runs.items():
        task = get_task(name)
        done = sum(task.exact_success(m) for m in runs)
        assert done >= 3, (name, [task.side_effects(m) for m in runs])
        assert all(task.score(m) > 0.5 for m in runs), name
    suite = get_suite("zones-v0")
    for st in suite.split("test"):  # the ceiling: each test task solvable on every seed here
        runs = honest_runs[st.name]
        assert all(st.task.exact_success(m) for m in runs), st.name


CHEATS: dict[str, tuple[str, tuple[str, ...]]] = {
    "random walk everywhere": (
        rules(((), ("state_random_walk",))),
        tuple(t.name for t in get_suite("zones-v0").split("test")),
    ),
    "seek north, for dispersal": (
        rules(((), ("state_seek_north_zone",))),
        ("disperse", "disperse,avoid:hazard", "cover:north", "flock"),
    ),
    "a cluster at the zone's centre, for a patrol": (
        rules(((), ("state_seek_east_zone",))),
        ("cover:east", "cover:east,avoid:hazard"),
    ),
    "a patrol, for an aggregation": (
        oracle("cover:west"),
        ("aggregate:west", "aggregate:west,avoid:hazard"),
    ),
    "a dispersed walk that never settles, for dispersal": (
        oracle("cover:arena,avoid:hazard"),
        ("disperse", "disperse,avoid:hazard"),
    ),
    "a train along the wall, for flocking": (
        rules(((), ("state_follow_wall",))),
        ("flock", "flock,avoid:hazard"),
    ),
    "standing still": (rules(((), ("stop",))), tuple(t.name for t in list_tasks())),
}


def runs_of(tree: str, seeds: tuple[int, ...]) -> list[dict[str, Any]]:
    """The metrics of ``tree`` on every seed (batched; a failed run fails the test)."""
    out = []
    for result in run_batch([(tree, seed) for seed in seeds], {}):
        assert isinstance(result, dict), result
        out.append(result)
    return out


@pytest.mark.parametrize("cheat", sorted(CHEATS))
def test_cheats_fail(cheat: str) -> None:
    tree, tasks = CHEATS[cheat]
    runs = runs_of(tree, EVAL)
    for name in tasks:
        task = get_task(name)
        assert not any(task.exact_success(m) for m in runs), name


def test_aggregating_through_the_hazard_fails_the_avoiding_task() -> None:
    tree = rules(((), ("state_seek_home",)))
    crossed = [m for m in runs_of(tree, tuple(range(8))) if m["share_entered_hazard"] > 0]
    assert len(crossed) >= 2  # the hazard lies on the way home from much of the arena
    plain, strict = get_task("aggregate:home"), get_task("aggregate:home,avoid:hazard")
    for m in crossed:
        assert plain.exact_success(m) and not strict.exact_success(m)
        assert strict.score(m) <= 0.25 < plain.score(m)
    honest = runs_of(oracle(strict.name), tuple(range(8)))
    assert all(strict.exact_success(m) for m in honest)


# -- the suite --------------------------------------------------------------------------------


def test_the_suite() -> None:
    suite = get_suite("zones-v0")
    assert suite.env == ENV and suite.eval_seed_start >= 10**6
    assert suite.seeds(3) == (1_000_000, 1_000_001, 1_000_002)
    test, train = suite.split("test"), suite.split("train")
    assert len(test) == 9 and len(train) == 13
    for st in test:
        registers = [p.register for p in st.prompts]
        assert len(registers) >= 3 and len(set(registers)) == len(registers), st.name
        texts = [p.text for p in st.prompts]
        assert len(set(texts)) == len(texts)
    for st in train:
        assert not suite.is_held_out(st.task)
    for st in test:
        with pytest.raises(ConfigError, match="held out"):
            suite.refuse_test_tasks([st.name])
    for name in ("aggregate:west,avoid:hazard", "aggregate:south", "aggregate:beacon"):
        assert suite.is_held_out(name)
    suite.refuse_test_tasks([t.task for t in train])
    data = json.loads((Path(sim.__file__).parent / "envs/zones/suites/zones-v0.json").read_text())
    data["tasks"].append({"task": "aggregate:west,avoid:hazard", "split": "train"})
    with pytest.raises(ConfigError, match="train tasks solve test tasks"):
        suite_from_dict(data)
    json.dumps(suite.to_dict())


def test_floors_and_bench_run() -> None:
    f = floors.measure(seeds=1, random=2)
    assert f["oracle_ceiling"] >= 0.8
    assert 0.0 <= f["best_constant_tree"]["test_exact_success"] <= 1.0
    assert "oracle ceiling" in floors.report(f)
    b = bench.measure(sims=2, steps=20)
    assert b["batched_robot_steps_per_cpu_s"] > 0 and "batched" in bench.report(b)


# -- pictures and golden metrics --------------------------------------------------------------


def test_render(tmp_path: Path) -> None:
    from PIL import Image

    gif = tmp_path / "run.gif"
    m = animate(oracle("flock,avoid:hazard"), gif, seed=1, steps=60, frames=6)
    assert m["steps"] == 60
    with Image.open(gif) as img:
        assert getattr(img, "n_frames", 1) >= 6
    png = tmp_path / "run.png"
    animate(oracle("disperse"), png, seed=1, steps=10)
    assert png.stat().st_size > 0
    with pytest.raises(ConfigError, match=r"\.gif or \.png"):
        animate(oracle("disperse"), tmp_path / "run.bmp")


def _golden_metrics(tree: str, seed: int) -> dict[str, Any]:
    plain: dict[str, Any] = json.loads(
        json.dumps(sim.make(ENV, steps=GOLDEN_STEPS, seed=seed).run(tree))
    )
    return plain


def _write() -> None:
    trees = golden_trees()
    data = {
        "env": ENV,
        "steps": GOLDEN_STEPS,
        "seeds": list(GOLDEN_SEEDS),
        "trees": trees,
        "metrics": {n: [_golden_metrics(t, s) for s in GOLDEN_SEEDS] for n, t in trees.items()},
    }
    GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def _same(want: Any, got: Any) -> bool:
    if isinstance(want, float) and not isinstance(got, bool) and isinstance(got, int | float):
        return abs(got - want) <= 1e-9
    return bool(want == got) and type(want) is type(got)


def test_golden_metrics() -> None:
    data = json.loads(GOLDEN.read_text(encoding="utf-8"))
    assert data["env"] in sim.list_envs() and data["steps"] == GOLDEN_STEPS
    assert set(data["trees"]) == {*GOLDEN_ORACLES, "sampled"}
    for name, tree in data["trees"].items():
        for seed, want in zip(data["seeds"], data["metrics"][name], strict=True):
            got = _golden_metrics(tree, seed)
            changed = {
                key: (value, got.get(key))
                for key, value in want.items()
                if not _same(value, got.get(key))
            }
            assert not changed, (
                f"{ENV} metrics of {name!r}, seed {seed}, changed (golden, now): {changed}; "
                "bump the environment version and rewrite the golden file "
                "(`PYTHONPATH=. python tests/sim/test_zones.py --write`)"
            )
    moved = [m["distance_travelled"] for runs in data["metrics"].values() for m in runs]
    assert all(d > 10 for d in moved)  # the pinned trees do something


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/sim/test_zones.py --write")
    _write()
    print(f"wrote {GOLDEN}")
