"""The environments that ship with the simulator, each in its own package (as Gymnasium's
``envs/``): :mod:`sim.envs.foraging` (``Foraging-v1``) and :mod:`sim.envs.zones` (``Zones-v0``).
The framework they build on (the ``Env`` protocol and registry, the vectorised executor,
batches, the conformance checker) is :mod:`sim`.
"""

from __future__ import annotations

from ..env import register

register(
    "Foraging-v1",
    "sim.envs.foraging.env:ForagingEnv",
    description="the paper's foraging / base-maintenance arena (10 robots, 20 parts)",
)
# Versions: v0 had the same dynamics; v1 adds where every part ended (P_parts_placed,
# P_parts_on_floor, P_parts_carried), which the exact task rules of sim.tasks read.

register(
    "Zones-v0",
    "sim.envs.zones.env:ZonesEnv",
    description="classic swarm behaviours: zones, home, a hazard and a beacon (15 robots)",
)
