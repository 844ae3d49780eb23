"""The minions simulator: fast, reproducible swarm worlds that score behavior trees.

``sim.simulate(xml, seed=0)`` runs a tree in ``Foraging-v1`` and returns its metrics;
``sim.make("Foraging-v1", agents=10)`` builds an environment (``reset``, ``run``, ``step``);
``sim.evaluate(recipes)`` runs many (tree, seed) pairs in parallel; :mod:`sim.render` draws
PNGs and GIFs; :mod:`sim.tasks` holds tasks as data (goals per part type), their scores,
``score_trees`` and a trl-shaped reward; :mod:`sim.trees` the hand-written reference trees.

The framework (the ``Env`` protocol and registry in :mod:`sim.env`, :mod:`sim.vectorized`,
:mod:`sim.masks`, :mod:`sim.batch`, :mod:`sim.check`, :mod:`sim.api`, :mod:`sim.tasks`) is
apart from the environments in :mod:`sim.envs` (``Foraging-v1`` in :mod:`sim.envs.foraging`,
with its tasks), as Gymnasium keeps ``envs/`` apart from its core. ``sim.robot``, ``sim.trees``
and ``sim.render`` are the foraging modules under the short names the README documents. The
simulator builds on :mod:`minions.core` only.
"""

from __future__ import annotations

import importlib
import sys
import types

from . import envs as envs
from . import tasks as tasks
from .api import simulate as simulate
from .batch import Recipe as Recipe
from .batch import Result as Result
from .batch import evaluate as evaluate
from .check import check_env as check_env
from .env import Env as Env
from .env import EnvSpec as EnvSpec
from .env import list_envs as list_envs
from .env import make as make
from .env import register as register
from .env import registry as registry
from .envs.foraging import robot as _robot
from .envs.foraging import trees as trees
from .envs.foraging.robot import RobotAgent as RobotAgent
from .envs.foraging.tasks import task_score as task_score
from .envs.foraging.tasks import task_success as task_success
from .tasks import reward as reward

__all__ = [
    "Env",
    "EnvSpec",
    "Recipe",
    "Result",
    "RobotAgent",
    "check_env",
    "evaluate",
    "list_envs",
    "make",
    "register",
    "registry",
    "reward",
    "simulate",
    "task_score",
    "task_success",
]

# The short names the README and saved settings use for foraging modules: the agent spec
# ``sim.robot:RobotAgent`` and ``from sim.trees import MAINTAIN`` (``sim.render`` is a module).
sys.modules.setdefault(__name__ + ".robot", _robot)
sys.modules.setdefault(__name__ + ".trees", trees)


def __getattr__(name: str) -> types.ModuleType:
    # ``sim.render`` loads Pillow, so it is imported on first use, not by ``import sim``
    if name == "render":
        return importlib.import_module(".render", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
