"""The environment standard: the paper's ``setup()`` / ``run() -> metrics`` with Gymnasium's shapes.

An environment subclasses :class:`Env` and writes five methods:

* ``setup()`` builds the world (areas, agents, objects) with ``self.np_random`` only;
* ``agent_views()`` returns one object per agent whose primitives act on that agent (the
  reference interpreter ticks a tree against each);
* ``advance()`` moves the world one step after every agent ticked;
* ``metrics()`` returns the episode's JSON-able metrics;
* optionally ``vector_primitives()`` (mask programs, see :mod:`sim.vectorized`) for fast runs,
  and ``begin_tick()`` / ``end_tick()`` hooks around each tick.

Then :meth:`Env.run` ticks a tree for ``steps`` steps and returns :meth:`metrics`. Environments
are registered under versioned names (``register("Foraging-v1", ...)``, ``make("Foraging-v1")``);
bump the version when dynamics or metrics change, since datasets and rewards record it.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Literal

import numpy as np

from minions.core.errors import ConfigError, ExecutionError
from minions.core.execute import TreeRunner
from minions.core.primitives import PrimitiveSet, load_agent, primitives_of
from minions.core.tree import Node, parse_xml

from .vectorized import NotVectorizable, Program, check_tree, compile_tree

Executor = Literal["auto", "vector", "reference"]
TreeLike = Node | str


def as_tree(tree: TreeLike) -> Node:
    """A tree from a :class:`Node` or XML text (raises ``TreeParseError``)."""
    return tree if isinstance(tree, Node) else parse_xml(tree)


class Env(ABC):
    """Base class of simulation environments (see the module docstring)."""

    agent_class: ClassVar[type]
    """The agent whose primitives trees may use (overridable per instance with ``agent=``)."""
    spec: EnvSpec | None = None
    metadata: ClassVar[dict[str, Any]] = {}
    prompt_description: ClassVar[str] = ""
    """The environment in a few sentences, as the LLM's system prompt gives it (what the agents
    are, the areas and objects their primitives name); empty when the env has none."""

    @classmethod
    def reference_trees(cls, task: Any) -> dict[str, str]:
        """Honest trees for ``task`` (one of this environment's tasks) by variant name: what the
        benchmark's ceiling (the oracle) and the constant-tree floor's candidates are made of.
        They prove a task solvable and are never training data. None by default."""
        return {}

    @classmethod
    def composed_trees(cls, task: Any, primitives: Any) -> list[str] | None:
        """Readable trees for ``task`` written from its goals with ``primitives`` (a
        :class:`~minions.PrimitiveSet`), canonical first: training data the ``compose`` dataset
        recipe simulates and keeps when they work. None: the environment has no composer (its
        trees come from the simulator-guided search)."""
        return None

    def __init__(
        self, *, steps: int = 1000, seed: int | None = 0, agent: type | str | None = None
    ) -> None:
        if int(steps) < 0:
            raise ConfigError(f"steps must be >= 0, got {steps}")
        self.steps = int(steps)
        self.seed = seed
        if isinstance(agent, str):
            agent = load_agent(agent)
        self.agent: type = agent or type(self).agent_class
        self.t = 0
        self._np_random: np.random.Generator | None = None
        self._tick: Callable[[], None] | None = None
        self.executor: str = ""
        self.frames: list[Any] = []
        self._fresh = False
        self._was_reset = False

    # -- randomness and reset -------------------------------------------------------------

    @property
    def np_random(self) -> np.random.Generator:
        """The environment's only source of randomness."""
        if self._np_random is None:
            self._np_random = np.random.default_rng(self.seed)
        return self._np_random

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode; ``seed`` reseeds the generator (else it continues). Returns
        ``(observation, info)``."""
        if seed is not None:
            self.seed = seed
            self._np_random = np.random.default_rng(seed)
        if options:
            for key, value in options.items():
                if key != "steps":
                    raise ConfigError(f"unknown reset option {key!r}; allowed: steps")
                self.steps = int(value)
        self.t = 0
        self._tick = None
        self.frames = []
        _ = self.np_random
        self.setup()
        self._fresh = True
        self._was_reset = True
        return self.observe(), {"seed": self.seed, "t": self.t}

    # -- what a subclass writes ---------------------------------------------------------

    @abstractmethod
    def setup(self) -> None:
        """Build the world with ``self.np_random``."""

    @abstractmethod
    def agent_views(self) -> Sequence[object]:
        """One agent object per agent, for the reference interpreter."""

    @abstractmethod
    def advance(self) -> None:
        """Move the world one step after every agent ticked."""

    @abstractmethod
    def metrics(self) -> dict[str, Any]:
        """The episode's metrics so far (JSON-able)."""

    def vector_primitives(self) -> Mapping[str, Program] | None:
        """Mask programs for the agent's primitives, or None (runs use the reference)."""
        return None

    def begin_tick(self) -> None:
        """Called before the agents tick."""
        return None

    def end_tick(self) -> None:
        """Called after the agents ticked, before :meth:`advance`."""
        return None

    def all_agents(self) -> int:
        """The mask of every agent (for vectorised programs)."""
        return (1 << len(self.agent_views())) - 1

    def observe(self) -> dict[str, Any]:
        """An observation of the world (arrays by name)."""
        return {}

    def frame(self) -> Any:
        """What :mod:`sim.render` draws of the current step, or None."""
        return None

    def on_executor(self, executor: str) -> None:
        """Called when a tree is loaded, with ``"vector"`` or ``"reference"``."""
        return None

    # -- running trees ------------------------------------------------------------------

    @property
    def primitives(self) -> PrimitiveSet:
        return primitives_of(self.agent)

    def load(self, tree: TreeLike, *, executor: Executor = "auto") -> str:
        """Compile ``tree`` for every agent; returns the executor used (vector or reference).

        Raises ``TreeParseError`` for bad XML and ``ExecutionError`` for a tree the agent cannot
        run (unknown primitive, wrong node type), with the node's path.
        """
        if executor not in ("auto", "vector", "reference"):
            raise ConfigError(f"executor must be auto, vector or reference, got {executor!r}")
        node = as_tree(tree)
        check_tree(node, self.primitives)
        if not self._was_reset:
            self.reset()
        if executor in ("auto", "vector"):
            impls = self.vector_primitives()
            try:
                if impls is None:
                    raise NotVectorizable(f"{type(self).__name__} has no vectorised primitives")
                program = compile_tree(node, self.primitives, impls)
            except NotVectorizable:
                if executor == "vector":
                    raise
            else:
                everyone = self.all_agents()

                def tick_vector() -> None:
                    program(everyone)

                self._tick = tick_vector
                self.executor = "vector"
                self.on_executor("vector")
                return self.executor
        runners = [
            TreeRunner(node, view, primitives=self.primitives) for view in self.agent_views()
        ]

        def tick_all() -> None:
            for runner in runners:
                runner.tick()

        self._tick = tick_all
        self.executor = "reference"
        self.on_executor("reference")
        return self.executor

    def step(self) -> bool:
        """Tick every agent once and advance the world; True once the episode has ended."""
        if self._tick is None:
            raise ExecutionError("no tree loaded: call load(tree) or run(tree) first")
        self._fresh = False
        self.begin_tick()
        self._tick()
        self.end_tick()
        self.advance()
        self.t += 1
        return self.t >= self.steps

    def run(
        self,
        tree: TreeLike | None = None,
        *,
        steps: int | None = None,
        executor: Executor = "auto",
        record_every: int = 0,
    ) -> dict[str, Any]:
        """Run an episode and return its metrics (the paper's ``run()``).

        A fresh environment (just made or reset) runs as it is; one that already stepped is
        reset first (continuing its generator, as ``reset()`` does). ``record_every=k`` keeps
        every k-th :meth:`frame` (and the last) in ``self.frames`` for :mod:`sim.render`.
        """
        if not self._fresh:
            self.reset()
        if steps is not None:
            self.steps = int(steps)
        if tree is not None:
            self.load(tree, executor=executor)
        elif self._tick is None:
            raise ExecutionError("run() needs a tree (or load(tree) first)")
        self.frames = []
        record = bool(record_every) and self.frame() is not None
        if record:
            self.frames.append(self.frame())
        while self.t < self.steps:
            self.step()
            if record and (self.t % record_every == 0 or self.t == self.steps):
                self.frames.append(self.frame())
        self._fresh = False
        return self.metrics()

    def close(self) -> None:
        """Release resources (nothing by default)."""
        return None

    # -- many episodes --------------------------------------------------------------------

    @classmethod
    def run_many(
        cls,
        jobs: Sequence[tuple[TreeLike, int]],
        params: Mapping[str, Any],
    ) -> list[dict[str, Any] | BaseException]:
        """Run ``(tree, seed)`` jobs with the same params; an error is returned, not raised.

        Environments override this to run a batch at once (Foraging runs the whole batch in one
        vectorised world); results never depend on the batch.
        """
        out: list[dict[str, Any] | BaseException] = []
        for tree, seed in jobs:
            try:
                env = cls(**{**params, "seed": seed})
                out.append(env.run(tree))
            except Exception as exc:
                out.append(exc)
        return out


# -- the registry ----------------------------------------------------------------------------

EnvFactory = Callable[..., Env]


@dataclass(frozen=True)
class EnvSpec:
    """A registered environment: a versioned id, what builds it and its default params."""

    id: str
    entry_point: str | type[Env]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        name, sep, version = self.id.rpartition("-v")
        if not sep or not name or not version.isdigit():
            raise ConfigError(f"environment id must look like 'Name-v0', got {self.id!r}")

    @property
    def name(self) -> str:
        return self.id.rpartition("-v")[0]

    @property
    def version(self) -> int:
        return int(self.id.rpartition("-v")[2])

    @property
    def prompt_description(self) -> str:
        """The env class's :attr:`Env.prompt_description` (imports the class)."""
        return self.env_class().prompt_description

    def env_class(self) -> type[Env]:
        if isinstance(self.entry_point, type):
            return self.entry_point
        module, _, attr = self.entry_point.rpartition(":")
        if module.endswith(".py"):  # a user's file (a spawned worker imports it again)
            from minions.core.primitives import import_object

            cls = import_object(self.entry_point, "env")
        else:
            cls = getattr(importlib.import_module(module), attr)
        if not (isinstance(cls, type) and issubclass(cls, Env)):
            raise ConfigError(f"{self.entry_point!r} is not an Env subclass")
        return cls

    def portable(self) -> EnvSpec:
        """This spec as another process can load it: a class from a user's file becomes its
        ``path/to/file.py:Class`` (a class pickles by its module's name, which only this
        process knows)."""
        cls = self.entry_point
        if isinstance(cls, type) and cls.__module__.startswith("_minions_file_"):
            from minions.core.primitives import class_spec

            return replace(self, entry_point=class_spec(cls))
        return self

    def make(self, **params: Any) -> Env:
        cls = self.env_class()
        merged = {**self.kwargs, **params}
        try:
            env = cls(**merged)
        except TypeError as exc:
            raise ConfigError(f"{self.id}: {exc}") from None
        env.spec = self
        return env


class EnvRegistry(Mapping[str, EnvSpec]):
    """Environment specs by id."""

    def __init__(self) -> None:
        self._specs: dict[str, EnvSpec] = {}

    def register(self, spec: EnvSpec, *, replace: bool = False) -> EnvSpec:
        if spec.id in self._specs and not replace:
            raise ConfigError(f"environment {spec.id!r} is already registered")
        self._specs[spec.id] = spec
        return spec

    def unregister(self, env_id: str) -> None:
        self._specs.pop(env_id, None)

    def __getitem__(self, env_id: str) -> EnvSpec:
        try:
            return self._specs[env_id]
        except KeyError:
            raise ConfigError(
                f"unknown environment {env_id!r}; registered: "
                f"{', '.join(sorted(self._specs)) or 'none'}"
            ) from None

    def __contains__(self, env_id: object) -> bool:
        return env_id in self._specs

    def get(self, env_id: str, default: Any = None) -> Any:
        return self._specs.get(env_id, default)

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._specs))

    def __len__(self) -> int:
        return len(self._specs)


registry = EnvRegistry()
"""The process-wide environment registry."""


def register(
    env_id: str,
    entry_point: str | type[Env],
    *,
    description: str = "",
    replace: bool = False,
    **kwargs: Any,
) -> EnvSpec:
    """Register an environment under a versioned id; ``kwargs`` are its default params."""
    return registry.register(
        EnvSpec(env_id, entry_point, dict(kwargs), description), replace=replace
    )


def make(env_id: str, **params: Any) -> Env:
    """Build a registered environment, overriding its default params."""
    return registry[env_id].make(**params)


def load_env(spec: str) -> str:
    """The registered id of ``spec``: a registered id as it is, or a user's environment named
    ``path/to/file.py:MyEnv`` or ``package.module:MyEnv`` (an :class:`Env` subclass), imported
    and registered (under its ``env_id`` class attribute, else ``MyEnv-v0``) unless the module
    registered it itself. A module registers its tasks (``sim.tasks.register_goals`` /
    ``register_task``) and suites (``sim.suites.register_suite``) when it is imported."""
    if spec in registry:
        return spec
    if ":" not in spec:
        raise ConfigError(
            f"unknown environment {spec!r}; registered: {', '.join(registry) or 'none'} "
            "(a user's environment: path/to/file.py:Class)"
        )
    from minions.core.errors import AgentError
    from minions.core.primitives import import_object

    try:
        cls = import_object(spec, "env")
    except AgentError as exc:
        raise ConfigError(str(exc)) from None
    if not (isinstance(cls, type) and issubclass(cls, Env)):
        raise ConfigError(f"{spec!r} is not an Env subclass")
    for env_id in registry:
        if registry[env_id].entry_point is cls:
            return env_id
    env_id = str(getattr(cls, "env_id", "") or f"{cls.__name__}-v0")
    register(env_id, cls)
    return env_id


def list_envs() -> list[str]:
    """The registered environment ids, sorted."""
    return list(registry)
