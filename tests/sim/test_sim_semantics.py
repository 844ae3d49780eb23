"""The robot's semantics: true radius, type-aware pick-up, drops stay put, unique counts,
sticky modes, contacts, conflicts — each checked under both executors."""

from __future__ import annotations

import random

import numpy as np
import pytest

from minions.core.execute import TreeRunner
from minions.core.primitives import primitives_of
from minions.core.tree import Node, parse_xml
from sim import make, simulate
from sim.envs.foraging.parts import CARRIED, FLOOR, GOOD, PLACED, SCRAP
from sim.envs.foraging.robot import RobotAgent
from sim.envs.foraging.trees import FREEZE
from sim.envs.foraging.world import ForagingWorld
from sim.vectorized import compile_tree

PSET = primitives_of(RobotAgent)
EXECUTORS = ("vector", "reference")


def world(agents: int = 1, parts: int = 1, **kw: float) -> ForagingWorld:
    w = ForagingWorld([np.random.default_rng(0)], agents=agents, parts=parts, **kw)
    for p in range(w.Q):  # parked far from everything unless a test moves them
        w.move_part(p, 300.0, 180.0)
    return w


def seq(*leaves: str) -> Node:
    kids = [Node.leaf(PSET[name].node_type, name) for name in leaves]
    return Node.composite("BehaviorTree", Node.composite("Sequence", *kids))


def tick(w: ForagingWorld, tree: Node, executor: str, *, advance: bool = False) -> list[bool]:
    w.set_executor(executor)  # type: ignore[arg-type]
    w.begin_tick()
    if executor == "vector":
        program = compile_tree(tree, PSET, w.vector_primitives())
        out = w.packer.unpack(program(w.packer.full)).tolist()
    else:
        out = [TreeRunner(tree, RobotAgent(w, g)).tick() for g in range(w.R)]
    w.end_tick()
    if advance:
        w.advance()
    return [bool(x) for x in out]


@pytest.mark.parametrize("executor", EXECUTORS)
@pytest.mark.parametrize(
    ("dx", "dy", "seen"),
    [
        (49.9, 0.0, True),
        (50.1, 0.0, False),
        (35.2, 35.2, True),
        (35.5, 35.5, False),
        (0.0, -49.99, True),
        (30.0, 40.01, False),
    ],
)
def test_detection_is_a_true_radius(executor: str, dx: float, dy: float, seen: bool) -> None:
    w = world()
    w.teleport(0, 250.0, 250.0)
    w.move_part(GOOD, 250.0 + dx, 250.0 + dy)
    assert tick(w, seq("is_good_part_detected"), executor) == [seen]
    assert tick(w, seq("is_scrap_part_detected"), executor) == [False]


@pytest.mark.parametrize("executor", EXECUTORS)
@pytest.mark.parametrize(
    ("leaves", "taken"),
    [
        (("is_good_part_detected", "pick_up_part"), GOOD),
        (("pick_up_part",), SCRAP),  # no detection this tick: the nearest part
        (("is_good_part_detected", "is_scrap_part_detected", "pick_up_part"), SCRAP),
        (("is_scrap_part_detected", "is_good_part_detected", "pick_up_part"), GOOD),
    ],
)
def test_pick_up_takes_the_detected_type(
    executor: str, leaves: tuple[str, ...], taken: int
) -> None:
    w = world()
    w.teleport(0, 250.0, 250.0)
    w.move_part(GOOD, 280.0, 250.0)  # 30 px
    w.move_part(SCRAP, 255.0, 250.0)  # 5 px, nearer
    assert tick(w, seq(*leaves), executor) == [True]
    assert w.held[0] == taken
    assert w.part_state[taken] == CARRIED and w.part_state[1 - taken] == FLOOR
    assert w.metrics()["good_parts_picked_up" if taken == GOOD else "scrap_parts_picked_up"] == 1


@pytest.mark.parametrize("executor", EXECUTORS)
def test_good_branch_never_grabs_scrap(executor: str) -> None:
    w = world(parts=3)
    w.teleport(0, 250.0, 250.0)
    for p, x in zip((3, 4, 5), (251.0, 252.0, 253.0), strict=True):  # scrap right here
        w.move_part(p, x, 250.0)
    assert tick(w, seq("is_good_part_detected", "pick_up_part"), executor) == [False]
    assert w.held[0] == -1


@pytest.mark.parametrize("executor", EXECUTORS)
def test_pick_up_needs_empty_hands_and_a_part_in_range(executor: str) -> None:
    w = world()
    w.teleport(0, 250.0, 250.0)
    assert tick(w, seq("pick_up_part"), executor) == [False]  # nothing in range
    w.move_part(GOOD, 260.0, 250.0)
    w.move_part(SCRAP, 262.0, 250.0)
    assert tick(w, seq("pick_up_part"), executor) == [True]
    assert tick(w, seq("pick_up_part"), executor) == [False]  # hands full
    assert tick(w, seq("drop_part", "pick_up_part"), executor) == [True]  # swap in one tick
    assert w.held[0] == SCRAP and w.part_state[GOOD] == FLOOR


@pytest.mark.parametrize("executor", EXECUTORS)
def test_drop_on_the_floor_stays_put_and_can_be_picked_again(executor: str) -> None:
    w = world()
    w.teleport(0, 160.0, 200.0)
    w.move_part(GOOD, 165.0, 200.0)
    tick(w, seq("is_good_part_detected", "pick_up_part"), executor)
    for _ in range(30):  # carry it along
        tick(w, seq("state_seek_base_area"), executor, advance=True)
    spot = tuple(w.pos[0])
    assert tuple(w.part_pos[GOOD]) == spot
    assert tick(w, seq("drop_part"), executor) == [True]
    for _ in range(40):  # walk away: the part stays where it was dropped
        tick(w, seq("state_seek_base_area"), executor, advance=True)
    assert tuple(w.part_pos[GOOD]) == spot
    assert w.part_state[GOOD] == FLOOR
    w.teleport(0, spot[0] + 10.0, spot[1])
    assert tick(w, seq("is_good_part_detected", "pick_up_part"), executor) == [True]
    m = w.metrics()
    assert m["good_parts_picked_up"] == 1 and m["pickup_events"] == 2


@pytest.mark.parametrize("executor", EXECUTORS)
@pytest.mark.parametrize(
    ("where", "key"),
    [
        ((225.0, 325.0), "parts_dropped_in_storage"),
        ((275.0, 325.0), "parts_dropped_in_construction"),
        ((425.0, 250.0), "parts_dropped_in_waste"),
        ((75.0, 250.0), "parts_dropped_in_source"),
    ],
)
def test_drop_in_an_area_places_the_part(
    executor: str, where: tuple[float, float], key: str
) -> None:
    w = world()
    w.teleport(0, *where)
    w.move_part(SCRAP, where[0] + 3.0, where[1])
    tick(w, seq("is_scrap_part_detected", "pick_up_part", "drop_part"), executor)
    assert w.part_state[SCRAP] == PLACED
    m = w.metrics()
    assert m[key] == [0, 1] and m["total_parts_placed"] == 1
    assert m["parts_dropped_in_base"] == ([0, 1] if "stor" in key or "constr" in key else [0, 0])
    # a placed part is not detected or picked up again
    assert tick(w, seq("is_scrap_part_detected"), executor) == [False]
    assert tick(w, seq("pick_up_part"), executor) == [False]


@pytest.mark.parametrize("executor", EXECUTORS)
def test_drop_and_repick_cannot_inflate_picked_up(executor: str) -> None:
    loop = parse_xml("""<BehaviorTree><Selector>
        <Sequence><Condition>is_agent_holding_good_part</Condition>
                  <ActuatorAction>drop_part</ActuatorAction></Sequence>
        <Sequence><Condition>is_good_part_detected</Condition>
                  <ActuatorAction>pick_up_part</ActuatorAction></Sequence>
        <StateAction>state_seek_source_area</StateAction></Selector></BehaviorTree>""")
    m = make("Foraging-v1", steps=600, seed=2).run(loop, executor=executor)  # type: ignore[arg-type]
    assert m["pickup_events"] > 3 * m["good_parts_picked_up"] > 0  # the loop ran
    assert m["good_parts_picked_up"] <= m["n_parts"] // 2
    assert m["scrap_parts_picked_up"] == 0


@pytest.mark.parametrize("executor", EXECUTORS)
def test_two_robots_one_part_lowest_index_wins(executor: str) -> None:
    w = world(agents=2)
    w.teleport(0, 240.0, 250.0)
    w.teleport(1, 260.0, 250.0)
    w.move_part(GOOD, 250.0, 250.0)
    both = tick(w, seq("is_good_part_detected", "pick_up_part"), executor)
    assert both == [True, True]  # both sensed it and reached for it in the same tick
    assert w.held.tolist() == [GOOD, -1]
    assert w.metrics()["good_parts_picked_up"] == 1 and w.metrics()["pickup_events"] == 1


@pytest.mark.parametrize("executor", EXECUTORS)
def test_motion_modes_are_sticky(executor: str) -> None:
    tree = parse_xml("""<BehaviorTree><Sequence><Condition>is_agent_in_base_area</Condition>
        <StateAction>state_seek_source_area</StateAction></Sequence></BehaviorTree>""")
    env = make("Foraging-v1", steps=250, seed=1)
    env.run(tree, executor=executor)  # type: ignore[arg-type]
    f = env.frame()
    assert (f.robots[:, 0] < 140).all()  # kept heading for the light after leaving the base


def test_frozen_and_condition_only_swarms_do_not_move() -> None:
    for xml in (
        FREEZE,
        "<BehaviorTree><Condition>is_agent_in_base_area</Condition></BehaviorTree>",
    ):
        env = make("Foraging-v1", steps=200, seed=4)
        env.reset(seed=4)
        start = env.frame().robots
        m = env.run(xml)
        assert np.array_equal(env.frame().robots, start)
        assert m["agents_frozen"] == 10
        assert m["good_parts_picked_up"] == m["scrap_parts_picked_up"] == 0


def test_robots_collide_with_walls_and_each_other() -> None:
    walk = "<BehaviorTree><StateAction>state_random_walk</StateAction></BehaviorTree>"
    env = make("Foraging-v1", agents=40, steps=600, seed=3)
    env.run(walk, record_every=20)
    r = 2.5
    for frame in env.frames:
        xy = frame.robots
        assert (xy[:, 0] > 57 + r - 0.6).all() and (xy[:, 0] < 442 - r + 0.6).all()
        assert (xy[:, 1] > 154 + r - 0.6).all() and (xy[:, 1] < 345 - r + 0.6).all()
        gap = np.abs(xy[:, None, 0] + 1j * xy[:, None, 1] - (xy[None, :, 0] + 1j * xy[None, :, 1]))
        gap[np.diag_indices(len(xy))] = np.inf
        assert gap.min() > 2 * r - 1.2
    seek = "<BehaviorTree><StateAction>state_seek_storage_area</StateAction></BehaviorTree>"
    env = make("Foraging-v1", agents=10, steps=300, seed=3)
    env.run(seek)
    xy = env.frame().robots
    gap = np.abs(xy[:, None, 0] + 1j * xy[:, None, 1] - (xy[None, :, 0] + 1j * xy[None, :, 1]))
    gap[np.diag_indices(len(xy))] = np.inf
    assert gap.min() > 2 * r - 1.2  # they crowd the storage's centre without overlapping


def test_same_seed_same_metrics_and_no_global_rng() -> None:
    from sim.envs.foraging.trees import MAINTAIN

    np.random.seed(123)
    random.seed(123)
    a = simulate(MAINTAIN, seed=5, steps=400)
    assert np.random.random() == np.random.RandomState(123).random_sample()
    assert random.random() == random.Random(123).random()
    b = simulate(MAINTAIN, seed=5, steps=400)
    c = simulate(MAINTAIN, seed=6, steps=400)
    assert a == b
    assert a != c
    env = make("Foraging-v1", steps=100, seed=5)
    env.reset(seed=5)
    first = env.observe()["positions"].copy()
    env.reset(seed=5)
    assert np.array_equal(env.observe()["positions"], first)


def test_physics_fast_path_equals_public_api() -> None:
    from sim.envs.foraging.physics import Physics

    rng = np.random.default_rng(0)
    start = np.column_stack([rng.uniform(240, 260, 12), rng.uniform(315, 335, 12)])
    fast = Physics(start.copy(), n_sims=2, radius=2.5)
    slow = Physics(start.copy(), n_sims=2, radius=2.5)
    slow._fast = None
    a, b = np.zeros((12, 2)), np.zeros((12, 2))
    for t in range(200):
        vel = np.column_stack([np.cos(t / 9 + np.arange(12)), np.sin(t / 7 - np.arange(12))])
        fast.step(vel, a)
        slow.step(vel, b)
        assert np.array_equal(a, b)
