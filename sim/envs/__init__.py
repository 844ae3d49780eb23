"""The environments that ship with the simulator, each in its own package (as Gymnasium's
``envs/``): :mod:`sim.envs.foraging` (``Foraging-v0``). The framework they build on (the ``Env``
protocol and registry, the vectorised executor, batches, the conformance checker) is :mod:`sim`.
"""

from __future__ import annotations

from ..env import register

register(
    "Foraging-v0",
    "sim.envs.foraging.env:ForagingEnv",
    description="the paper's foraging / base-maintenance arena (10 robots, 20 parts)",
)
