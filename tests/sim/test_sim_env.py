"""The environment standard: registry, make/reset/run, the conformance checker on every
registered environment, and an environment + agent defined only in this file."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

import sim
from minions.core.errors import ConfigError, ExecutionError, TreeParseError
from minions.core.primitives import actuator_action, condition, state_action
from sim import Env, check_env, evaluate, list_envs, make, register, registry
from sim.check import probe_tree
from sim.env import EnvSpec
from sim.envs.foraging.trees import MAINTAIN

# -- a user's environment and agent, written only here ------------------------------------


class LineWorld(Env):
    """Walkers on a line who must reach x >= goal."""

    def __init__(
        self,
        *,
        agents: int = 4,
        goal: float = 10.0,
        steps: int = 50,
        seed: int | None = 0,
        agent: type | str | None = None,
    ) -> None:
        super().__init__(steps=steps, seed=seed, agent=agent)
        self.n = agents
        self.goal = goal

    def setup(self) -> None:
        self.x = self.np_random.uniform(0.0, 3.0, self.n)
        self.moving = np.zeros(self.n, dtype=bool)
        self.flags = 0

    def agent_views(self) -> Sequence[object]:
        return [Walker(self, i) for i in range(self.n)]

    def advance(self) -> None:
        self.x += self.moving * self.np_random.uniform(0.5, 1.0, self.n)

    def metrics(self) -> dict[str, Any]:
        return {"at_goal": int((self.x >= self.goal).sum()), "flags": self.flags}

    def observe(self) -> dict[str, Any]:
        return {"x": self.x.copy()}


class Walker:
    def __init__(self, env: LineWorld, i: int) -> None:
        self.env = env
        self.i = i

    @condition(
        description="At the goal.",
        technical="the walker is at the goal",
        spoonfed="If you are at the goal",
    )
    def at_goal(self) -> bool:
        return bool(self.env.x[self.i] >= self.env.goal)

    @actuator_action(
        description="Raise a flag.", technical="raise the flag", spoonfed="raise your flag"
    )
    def raise_flag(self) -> bool:
        self.env.flags += 1
        return True

    @state_action(description="Walk right.", technical="walk", spoonfed="walk right")
    def state_walk(self) -> bool:
        self.env.moving[self.i] = True
        return True

    @state_action(description="Stop.", technical="stop", spoonfed="stop")
    def state_stop(self) -> bool:
        self.env.moving[self.i] = False
        return True


LineWorld.agent_class = Walker

GOAL_TREE = """<BehaviorTree><Selector>
  <Sequence><Condition>at_goal</Condition><StateAction>state_stop</StateAction>
            <ActuatorAction>raise_flag</ActuatorAction></Sequence>
  <StateAction>state_walk</StateAction></Selector></BehaviorTree>"""

if "LineWorld-v0" not in registry:
    register("LineWorld-v0", LineWorld, description="test: walkers on a line", goal=10.0)


# -- tests --------------------------------------------------------------------------------


def test_registry() -> None:
    assert "Foraging-v1" in list_envs() and "LineWorld-v0" in list_envs()
    assert list_envs() == sorted(list_envs())
    with pytest.raises(ConfigError, match=r"unknown environment 'Nope-v0'; registered: .*Foraging"):
        make("Nope-v0")
    with pytest.raises(ConfigError, match="Name-v0"):
        EnvSpec("NoVersion", LineWorld)
    with pytest.raises(ConfigError, match="already registered"):
        register("LineWorld-v0", LineWorld)
    spec = registry["Foraging-v1"]
    assert (spec.name, spec.version) == ("Foraging", 1)
    env = make("Foraging-v1", agents=3)
    assert env.spec is spec and env.metrics()["n_agents"] == 3
    with pytest.raises(ConfigError):
        make("Foraging-v1", wings=2)
    with pytest.raises(ConfigError, match="agents must be >= 1"):
        make("Foraging-v1", agents=0)


@pytest.mark.parametrize("env_id", list_envs())
def test_conformance_of_every_registered_env(env_id: str) -> None:
    report = check_env(env_id, steps=40)
    assert report.ok, report.issues
    assert report.checks == 4


def test_checker_reports_a_broken_env() -> None:
    class Forgetful(LineWorld):
        def setup(self) -> None:
            super().setup()
            self._np_random = np.random.default_rng()  # entropy: not reproducible

        def metrics(self) -> dict[str, Any]:
            return {**super().metrics(), "x": float(self.x.sum())}

    report = check_env(Forgetful, steps=20)
    assert not report.ok and any("same seed" in issue for issue in report.issues)
    with pytest.raises(ConfigError, match="fails conformance"):
        report.raise_for_issues()


def test_user_env_runs_through_the_same_api() -> None:
    env = make("LineWorld-v0", steps=40, seed=3)
    obs, info = env.reset(seed=3)
    assert obs["x"].shape == (4,) and info["seed"] == 3
    m = env.run(GOAL_TREE)
    assert env.executor == "reference" and m["at_goal"] == 4 and m["flags"] > 0
    assert make("LineWorld-v0", steps=40, seed=3).run(GOAL_TREE) == m
    with pytest.raises(
        ExecutionError,
        match=r"Sequence\[1\]/Condition\[1\]: Walker has no "
        r"Condition 'is_agent_holding_good_part'; allowed: at_goal",
    ):
        env.run(MAINTAIN)
    results = evaluate(
        [sim.Recipe(GOAL_TREE, env="LineWorld-v0", seed=s, params={"steps": 40}) for s in range(4)],
        workers=2,
        progress=False,
    )
    assert all(r.ok for r in results) and results[3].metrics == make(
        "LineWorld-v0", steps=40, seed=3
    ).run(GOAL_TREE) | {"env": "LineWorld-v0"}
    assert probe_tree(env.primitives).size > 4


def test_foraging_reset_run_step_shapes() -> None:
    env = make("Foraging-v1", agents=5, parts=3, steps=30, seed=1)
    obs, _ = env.reset(seed=1)
    assert obs["positions"].shape == (5, 2) and obs["part_positions"].shape == (6, 2)
    assert isinstance(env.np_random, np.random.Generator)
    env.load(MAINTAIN)
    done = [env.step() for _ in range(30)]
    assert done[-1] and not any(done[:-1])
    m = env.metrics()
    assert m["steps"] == 30 and m["n_parts"] == 6 and m["env"] == "Foraging-v1"
    again = env.run(MAINTAIN)  # a used env resets itself (continuing its generator)
    assert again["steps"] == 30
    with pytest.raises(TreeParseError):
        env.run("<BehaviorTree>")
    with pytest.raises(ExecutionError, match=r"/BehaviorTree/StateAction: .*no StateAction"):
        env.run("<BehaviorTree><StateAction>fly</StateAction></BehaviorTree>")
    with pytest.raises(ExecutionError, match="is a Condition, not a StateAction"):
        env.run("<BehaviorTree><StateAction>is_agent_in_base_area</StateAction></BehaviorTree>")


def test_subclassed_agent_overrides_fall_back_to_the_reference() -> None:
    class Clumsy(sim.RobotAgent):
        def pick_up_part(self) -> bool:  # an undocumented override keeps the declaration
            return False

    env = make("Foraging-v1", agent=Clumsy, steps=300)
    m = env.run(MAINTAIN)
    assert env.executor == "reference" and m["good_parts_picked_up"] == 0
    env = make("Foraging-v1", agent=Clumsy, steps=50)
    env.run("<BehaviorTree><StateAction>state_random_walk</StateAction></BehaviorTree>")
    assert env.executor == "vector"  # the tree does not use the override
