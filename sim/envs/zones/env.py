"""``Zones-v0``: a swarm in a square arena with named zones, home, a hazard and a beacon.

Fifteen robots start bunched in a disc at a random place clear of the hazard, outside every
area, heading every way, and stand still until a StateAction moves them (see :mod:`~.world`
for the tick semantics and :mod:`~.motion` for the motion modes). Parameters: ``agents``
(15), ``steps`` (600), ``speed`` (1 unit/step), ``robot_radius`` (2 units), ``seed`` (0), ``agent``
(:class:`~.robot.ZoneRobot` or a subclass).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from minions.core.errors import ConfigError

from ...env import Env, TreeLike
from ...vectorized import Program
from ...world_batch import run_batch as run_in_one_world
from . import tasks as _tasks  # noqa: F401  (registers the world's tasks and suite)
from .robot import ZoneRobot
from .world import ZonesWorld

ENV_ID = "Zones-v0"


class ZonesEnv(Env):
    """The zones environment (one simulation)."""

    agent_class = ZoneRobot
    metadata: ClassVar[dict[str, Any]] = {"render_fps": 20}

    @classmethod
    def reference_trees(cls, task: Any) -> dict[str, str]:
        """The hand-written oracle of :mod:`~.oracles` (the ceiling only, never training data)."""
        from .oracles import oracle

        return {"oracle": oracle(getattr(task, "name", task))}

    prompt_description: ClassVar[str] = (
        "A swarm of robots moves in a square walled arena, north up. Four zones lie in the "
        "middle of the four edges: the north, south, east and west zones. The hazard, a round "
        "danger area, fills the centre of the arena; home, a round nest, is in the south-west "
        "corner. A beacon stands in one of the other three corners and can be seen from nearby. "
        "The robots start bunched together somewhere away from the hazard. A robot senses its "
        "neighbours, the hazard and walls ahead, the beacon, and which area it is in."
    )

    def __init__(
        self,
        *,
        agents: int = 15,
        steps: int = 600,
        speed: float = 1.0,
        robot_radius: float = 2.0,
        seed: int | None = 0,
        agent: type | str | None = None,
    ) -> None:
        super().__init__(steps=steps, seed=seed, agent=agent)
        if int(agents) < 1:
            raise ConfigError(f"agents must be >= 1, got {agents}")
        if not speed >= 0 or not 0 < robot_radius <= 10:
            raise ConfigError("speed must be >= 0 and robot_radius in (0, 10]")
        if not issubclass(self.agent, ZoneRobot):
            raise ConfigError(f"Zones needs a ZoneRobot subclass, got {self.agent.__name__}")
        self.n_agents = int(agents)
        self.speed = float(speed)
        self.robot_radius = float(robot_radius)
        self.world: ZonesWorld | None = None

    def params(self) -> dict[str, Any]:
        return {"agents": self.n_agents, "speed": self.speed, "robot_radius": self.robot_radius}

    def setup(self) -> None:
        self.world = ZonesWorld([self.np_random], **self.params())

    def _world(self) -> ZonesWorld:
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

    def metrics(self) -> dict[str, Any]:
        out = self._world().metrics(0)
        out["env"] = self.spec.id if self.spec else ENV_ID
        out["seed"] = self.seed
        return out

    def observe(self) -> dict[str, Any]:
        f = self._world().frame(0)
        return {"positions": f.robots, "headings": f.headings, "modes": f.modes}

    def frame(self) -> Any:
        return self._world().frame(0)

    @classmethod
    def run_many(
        cls,
        jobs: Sequence[tuple[TreeLike, int]],
        params: Mapping[str, Any],
    ) -> list[dict[str, Any] | BaseException]:
        """Run every ``(tree, seed)`` job in one batched world."""
        return run_batch(jobs, params, env_cls=cls)


def vector_impls(agent: type, world: ZonesWorld) -> dict[str, Program]:
    """The world's mask programs for the primitives ``agent`` inherits unchanged from
    :class:`ZoneRobot` (an overridden or added primitive is left out, so trees using it run
    on the reference interpreter)."""
    impls = world.vector_primitives()
    if agent is ZoneRobot:
        return impls
    return {
        name: impl
        for name, impl in impls.items()
        if getattr(agent, name, None) is getattr(ZoneRobot, name)
    }


def run_batch(
    jobs: Sequence[tuple[TreeLike, int]],
    params: Mapping[str, Any],
    *,
    env_cls: type[ZonesEnv] = ZonesEnv,
) -> list[dict[str, Any] | BaseException]:
    """Simulate many ``(tree, seed)`` pairs with the same params in one vectorised world.

    Each simulation keeps its own generator, so its metrics equal those of a lone
    ``ZonesEnv(seed=seed).run(tree)``. A tree that fails to parse or check gives its
    exception; a tree that cannot be vectorised runs alone on the reference interpreter; if the
    batch raises while running, every job is rerun alone so that only the failing ones fail
    (:func:`sim.world_batch.run_batch`).
    """

    return run_in_one_world(
        jobs,
        params,
        env_cls=env_cls,
        make_world=ZonesWorld,
        impls=vector_impls,
        env_id=ENV_ID,
        finish=None,
    )
