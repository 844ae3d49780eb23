"""The vectorised executor equals the per-robot reference interpreter, step by step."""

from __future__ import annotations

import numpy as np
import pytest
from sim_test_trees import random_tree

from minions.core import nodes
from minions.core.execute import TreeRunner
from minions.core.grammar import load_grammar
from minions.core.primitives import primitives_of
from minions.core.sampling import Sampler
from minions.core.tree import Node, parse_xml
from sim import make
from sim.envs.foraging.env import run_batch
from sim.envs.foraging.robot import RobotAgent
from sim.envs.foraging.trees import TREES
from sim.envs.foraging.world import ForagingWorld
from sim.vectorized import NotVectorizable, compile_tree, register_vector_rule

PSET = primitives_of(RobotAgent)


def lockstep(tree: Node, seed: int, steps: int, **params: object) -> int:
    """Run the same world twice (vector, reference); compare every step. Returns events seen."""
    vec = ForagingWorld([np.random.default_rng(seed)], **params)  # type: ignore[arg-type]
    ref = ForagingWorld([np.random.default_rng(seed)], **params)  # type: ignore[arg-type]
    vec.set_executor("vector")
    ref.set_executor("reference")
    program = compile_tree(tree, PSET, vec.vector_primitives())
    runners = [TreeRunner(tree, RobotAgent(ref, g)) for g in range(ref.R)]
    for t in range(steps):
        vec.begin_tick()
        got = vec.packer.unpack(program(vec.packer.full))
        vec.end_tick()
        ref.begin_tick()
        want = np.array([r.tick() for r in runners])
        ref.end_tick()
        assert np.array_equal(got, want), f"step {t}: tree results differ"
        for name in ("held", "mode", "part_state", "part_area", "part_picked", "part_pos"):
            assert np.array_equal(getattr(vec, name), getattr(ref, name)), f"step {t}: {name}"
        vec.advance()
        ref.advance()
        assert np.array_equal(vec.pos, ref.pos), f"step {t}: positions"
    return int(vec.pickup_events.sum() + vec.drop_events.sum())


@pytest.mark.parametrize("seed", range(12))
def test_random_trees_agree(seed: int) -> None:
    # lockstep asserts every step; most random trees never pick a part up, and the trees
    # below show pickups and drops agree too
    rng = np.random.default_rng(1000 + seed)
    for k in range(5):
        lockstep(random_tree(rng), seed * 10 + k, 120, agents=8, parts=6)


HANDLES_PARTS = {"clean", "find", "maintain"}  # "freeze" never moves a part


@pytest.mark.parametrize("name", sorted(TREES))
def test_hand_written_trees_agree(name: str) -> None:
    events = lockstep(parse_xml(TREES[name]), 3, 300)
    assert (events > 0) == (name in HANDLES_PARTS), events  # pickups and drops were compared


def test_crowded_contention_agrees() -> None:
    """Many robots, few parts, big radius: several robots go for the same part each tick."""
    rng = np.random.default_rng(7)
    for k in range(6):
        tree = random_tree(rng)
        lockstep(tree, k, 80, agents=25, parts=2, detection_radius=400.0)
    lockstep(parse_xml(TREES["maintain"]), 1, 200, agents=25, parts=2, detection_radius=400.0)


def test_env_executors_give_same_metrics() -> None:
    rng = np.random.default_rng(5)
    for k in range(4):
        tree = random_tree(rng)
        env = make("Foraging-v1", steps=150, seed=k)
        vec = env.run(tree, executor="vector")
        env.reset(seed=k)
        ref = env.run(tree, executor="reference")
        assert vec == ref


def test_batch_equals_alone() -> None:
    rng = np.random.default_rng(11)
    trees = [random_tree(rng) for _ in range(3)] + [parse_xml(TREES["maintain"])]
    jobs = [(tree, seed) for tree in trees for seed in (0, 1)]
    batched = run_batch(jobs, {"steps": 200})
    for (tree, seed), got in zip(jobs, batched, strict=True):
        alone = make("Foraging-v1", steps=200, seed=seed).run(tree)
        assert got == alone


def test_user_composites_run_vectorised() -> None:
    """A user's node kind runs its scalar rule per robot, or a registered mask rule."""
    name = "InverterSimTest"
    nodes.register_composite(
        name, lambda children, tick: not tick(children[0]), min_children=1, max_children=1
    )
    try:
        tree = parse_xml(f"""<BehaviorTree><Selector>
            <Sequence><{name}><Condition>is_agent_in_base_area</Condition></{name}>
              <Condition>is_good_part_detected</Condition>
              <ActuatorAction>pick_up_part</ActuatorAction></Sequence>
            <Sequence><{name}><Condition>is_agent_holding_good_part</Condition></{name}>
              <StateAction>state_seek_source_area</StateAction></Sequence>
            <StateAction>state_seek_storage_area</StateAction></Selector></BehaviorTree>""")
        lockstep(tree, 0, 200)
        env = make("Foraging-v1", steps=200)
        ref = env.run(tree, executor="reference")
        env.reset(seed=0)
        assert env.run(tree) == ref and env.executor == "vector"
        register_vector_rule(name, lambda children, active: active & ~children[0](active))
        lockstep(tree, 0, 200)
        env.reset(seed=0)
        assert env.run(tree) == ref and env.executor == "vector"
        assert ref["good_parts_picked_up"] > 0
    finally:
        nodes.registry.unregister(name)
        from sim.vectorized import VECTOR_RULES

        VECTOR_RULES.pop(name, None)


def test_missing_vector_primitive_falls_back() -> None:
    tree = parse_xml(TREES["find"])
    with pytest.raises(NotVectorizable, match="pick_up_part"):
        compile_tree(
            tree,
            PSET,
            {
                k: v
                for k, v in ForagingWorld([np.random.default_rng(0)]).vector_primitives().items()
                if k != "pick_up_part"
            },
        )


def test_large_swarm_and_edge_sizes_agree() -> None:
    """Over 62 robots masks take the packbits path; no parts and one robot also work."""
    rng = np.random.default_rng(21)
    for k in range(3):
        lockstep(random_tree(rng), k, 60, agents=70, parts=5)
    lockstep(parse_xml(TREES["maintain"]), 0, 150, agents=70, parts=5)
    lockstep(parse_xml(TREES["maintain"]), 0, 50, agents=3, parts=0)
    lockstep(parse_xml(TREES["maintain"]), 0, 50, agents=1, parts=1)
    m = make("Foraging-v1", agents=1, parts=0, steps=20).run(TREES["maintain"])
    assert m["n_parts"] == 0 and m["task_score"]["maintain"] == 0.0


def test_grammar_sampled_trees_agree() -> None:
    """Trees from the paper's grammar (the dataset's trees) through both executors."""
    sampler = Sampler(load_grammar(None), primitives=RobotAgent)
    for k, sample in enumerate(sampler.sample_many(24, seed=7)):
        lockstep(sample.tree, k, 100, agents=6, parts=4)
