"""The minions simulator: fast, reproducible swarm worlds that score behavior trees.

``sim.simulate(xml, seed=0)`` runs a tree in ``Foraging-v0`` and returns its metrics;
``sim.make("Foraging-v0", agents=10)`` builds an environment (``reset``, ``run``, ``step``);
``sim.evaluate(recipes)`` runs many (tree, seed) pairs in parallel; :mod:`sim.render` draws
PNGs and GIFs; :mod:`sim.tasks` holds tasks as data (goals per part type), their scores,
``score_trees`` and a trl-shaped reward.
"""

from __future__ import annotations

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
from .foraging_tasks import task_score as task_score
from .foraging_tasks import task_success as task_success
from .robot import RobotAgent as RobotAgent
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

register(
    "Foraging-v0",
    "sim.foraging:ForagingEnv",
    description="the paper's foraging / base-maintenance arena (10 robots, 20 parts)",
)
