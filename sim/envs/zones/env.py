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

import numpy as np

from minions.core.errors import ConfigError, ExecutionError

from ...env import Env, TreeLike, as_tree
from ...masks import range_mask
from ...vectorized import NotVectorizable, Program, check_tree, compile_tree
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
    batch raises while running, every job is rerun alone so that only the failing ones fail.
    """
    proto = env_cls(**{**params, "seed": 0})
    results: list[dict[str, Any] | BaseException | None] = [None] * len(jobs)
    batch: list[tuple[int, Any, int]] = []
    for k, (tree, seed) in enumerate(jobs):
        try:
            node = as_tree(tree)
            check_tree(node, proto.primitives)
            batch.append((k, node, seed))
        except Exception as exc:
            results[k] = exc
    if batch:
        try:
            done = _run_world(batch, proto, env_cls, params)
        except Exception:
            done = {k: _run_alone(env_cls, params, node, seed) for k, node, seed in batch}
        for k, result in done.items():
            results[k] = result
    return [r if r is not None else ExecutionError("job did not run") for r in results]


def _run_alone(
    env_cls: type[ZonesEnv], params: Mapping[str, Any], tree: Any, seed: int
) -> dict[str, Any] | BaseException:
    try:
        return env_cls(**{**params, "seed": seed}).run(tree)
    except Exception as exc:
        return exc


def _run_world(
    batch: list[tuple[int, Any, int]],
    proto: ZonesEnv,
    env_cls: type[ZonesEnv],
    params: Mapping[str, Any],
) -> dict[int, dict[str, Any] | BaseException]:
    world = ZonesWorld([np.random.default_rng(seed) for _, _, seed in batch], **proto.params())
    world.set_executor("vector")
    impls = vector_impls(proto.agent, world)
    programs: dict[Any, tuple[Program, int]] = {}
    alone: list[int] = []
    n = world.agents
    for s, (_k, node, _seed) in enumerate(batch):
        mask = range_mask(s * n, (s + 1) * n)
        if node in programs:
            prog, m = programs[node]
            programs[node] = (prog, m | mask)
            continue
        try:
            programs[node] = (compile_tree(node, proto.primitives, impls), mask)
        except NotVectorizable:
            alone.append(s)
    ticks = list(programs.values())
    for _ in range(proto.steps):
        world.begin_tick()
        for prog, mask in ticks:
            prog(mask)
        world.end_tick()
        world.advance()
    spec_id = proto.spec.id if proto.spec else ENV_ID
    out: dict[int, dict[str, Any] | BaseException] = {}
    for s, (k, node, seed) in enumerate(batch):
        if s in alone:
            out[k] = _run_alone(env_cls, params, node, seed)
            continue
        metrics = world.metrics(s)
        metrics["env"] = spec_id
        metrics["seed"] = seed
        out[k] = metrics
    return out
