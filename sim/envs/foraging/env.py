"""``Foraging-v1``: the paper's foraging / base-maintenance environment.

Ten robots spawn in the base, good parts lie around the source, scrap parts anywhere but the
base; robots carry good parts to the storage and scrap to the waste (see :mod:`~.world` for
the tick semantics and :mod:`~.motion` for the motion modes). Parameters: ``agents`` (10),
``parts`` per type (10, so 20 parts), ``steps`` (1000), ``speed`` (1 px/step),
``detection_radius`` (50 px), ``robot_radius`` (2.5 px), ``seed`` (0), ``agent``
(:class:`~sim.robot.RobotAgent` or a subclass).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from minions.core.errors import ConfigError

from ...env import Env, TreeLike
from ...vectorized import Program
from ...world_batch import run_batch as run_in_one_world
from .robot import RobotAgent
from .world import ForagingWorld


class ForagingEnv(Env):
    """The foraging / base-maintenance environment (one simulation)."""

    agent_class = RobotAgent
    metadata: ClassVar[dict[str, Any]] = {"render_fps": 30}

    @classmethod
    def reference_trees(cls, task: Any) -> dict[str, str]:
        """:func:`~.trees.task_trees` (the paper's tree first, where its task has the effect)."""
        from .trees import task_trees

        return task_trees(task)

    @classmethod
    def composed_trees(cls, task: Any, primitives: Any) -> list[str] | None:
        """:func:`~.compose.candidates` of the task's (part, area) goals."""
        from .compose import candidates

        return candidates([(g.part, g.area) for g in task.positive], primitives)

    prompt_description: ClassVar[str] = (
        "A swarm of robots works in a walled arena. The base, where the robots start, lies at the "
        "bottom centre; its left half is the storage area and its right half the construction "
        "area. The source area, at the light on the left, is where good parts appear; the waste "
        "area is on the right, away from the light. Scrap parts lie scattered everywhere except "
        "the base. A robot can detect parts near it, pick one up, carry it and drop it."
    )

    def __init__(
        self,
        *,
        agents: int = 10,
        parts: int = 10,
        steps: int = 1000,
        speed: float = 1.0,
        detection_radius: float = 50.0,
        robot_radius: float = 2.5,
        seed: int | None = 0,
        agent: type | str | None = None,
    ) -> None:
        super().__init__(steps=steps, seed=seed, agent=agent)
        if int(agents) < 1:
            raise ConfigError(f"agents must be >= 1, got {agents}")
        if int(parts) < 0:
            raise ConfigError(f"parts must be >= 0, got {parts}")
        if not speed >= 0 or not detection_radius >= 0 or not robot_radius > 0:
            raise ConfigError("speed and detection_radius must be >= 0, robot_radius > 0")
        if not issubclass(self.agent, RobotAgent):
            raise ConfigError(f"Foraging needs a RobotAgent subclass, got {self.agent.__name__}")
        self.n_agents = int(agents)
        self.n_parts = int(parts)
        self.speed = float(speed)
        self.detection_radius = float(detection_radius)
        self.robot_radius = float(robot_radius)
        self.world: ForagingWorld | None = None

    def params(self) -> dict[str, Any]:
        return {
            "agents": self.n_agents,
            "parts": self.n_parts,
            "speed": self.speed,
            "detection_radius": self.detection_radius,
            "robot_radius": self.robot_radius,
        }

    def setup(self) -> None:
        self.world = ForagingWorld([self.np_random], **self.params())

    def _world(self) -> ForagingWorld:
        if self.world is None:
            self.reset()
        assert self.world is not None
        return self.world

    def agent_views(self) -> Sequence[object]:
        w = self._world()
        return [self.agent(w, i) for i in range(self.n_agents)]

    def vector_primitives(self) -> Mapping[str, Program] | None:
        return vector_impls(self.agent, self._world())

    def all_agents(self) -> int:
        return self._world().packer.full

    def on_executor(self, executor: str) -> None:
        self._world().set_executor("vector" if executor == "vector" else "reference")

    def begin_tick(self) -> None:
        self._world().begin_tick()

    def end_tick(self) -> None:
        self._world().end_tick()

    def advance(self) -> None:
        self._world().advance()

    def step(self) -> bool:
        world, tick = self.world, self._tick
        cls = type(self)
        if (
            world is None
            or tick is None
            or not (
                cls.begin_tick is ForagingEnv.begin_tick
                and cls.end_tick is ForagingEnv.end_tick
                and cls.advance is ForagingEnv.advance
            )
        ):
            return super().step()  # a subclass hooks a stage: go through the methods
        self._fresh = False
        world.begin_tick()
        tick()
        world.end_tick()
        world.advance()
        self.t += 1
        return self.t >= self.steps

    def metrics(self) -> dict[str, Any]:
        from .tasks import annotate

        out = self._world().metrics(0)
        out["env"] = self.spec.id if self.spec else "Foraging-v1"
        out["seed"] = self.seed
        return annotate(out)

    def observe(self) -> dict[str, Any]:
        w = self._world()
        f = w.frame(0)
        return {
            "positions": f.robots,
            "holding": f.holding,
            "modes": f.modes,
            "part_positions": f.parts,
            "part_types": f.part_types,
            "part_states": f.part_states,
        }

    def frame(self) -> Any:
        return self._world().frame(0)

    @classmethod
    def run_many(
        cls,
        jobs: Sequence[tuple[TreeLike, int]],
        params: Mapping[str, Any],
    ) -> list[dict[str, Any] | BaseException]:
        """Run every ``(tree, seed)`` job in one batched world (one pymunk space each)."""
        return run_batch(jobs, params, env_cls=cls)


def vector_impls(agent: type, world: ForagingWorld) -> dict[str, Program]:
    """The world's mask programs for the primitives ``agent`` inherits unchanged from
    :class:`RobotAgent` (an overridden or added primitive is left out, so trees using it run
    on the reference interpreter)."""
    impls = world.vector_primitives()
    if agent is RobotAgent:
        return impls
    return {
        name: impl
        for name, impl in impls.items()
        if getattr(agent, name, None) is getattr(RobotAgent, name)
    }


def run_batch(
    jobs: Sequence[tuple[TreeLike, int]],
    params: Mapping[str, Any],
    *,
    env_cls: type[ForagingEnv] = ForagingEnv,
) -> list[dict[str, Any] | BaseException]:
    """Simulate many ``(tree, seed)`` pairs with the same params in one vectorised world.

    Each simulation keeps its own generator and pymunk space, so its metrics equal those of a
    lone ``ForagingEnv(seed=seed).run(tree)``. A tree that fails to parse or check gives its
    exception; a tree that cannot be vectorised runs alone on the reference interpreter; if the
    batch raises while running, every job is rerun alone so that only the failing ones fail
    (:func:`sim.world_batch.run_batch`).
    """
    from .tasks import annotate

    return run_in_one_world(
        jobs,
        params,
        env_cls=env_cls,
        make_world=ForagingWorld,
        impls=vector_impls,
        env_id="Foraging-v1",
        finish=annotate,
    )
