"""``Foraging-v1``: the paper's foraging / base-maintenance arena.

Ten robots, good parts and scrap, four areas (storage, construction, source with its light,
waste). :mod:`~.env` is the environment (``ForagingEnv``, ``run_batch``);
:mod:`~.world` the batched state and the tick semantics;
:mod:`~.robot` the 18 primitives for one robot (the reference) and
:mod:`~.swarm` the same as mask programs over every robot;
:mod:`~.motion`, :mod:`~.physics` and
:mod:`~.geometry` move robots inside the arena's layout;
:mod:`~.metrics` counts what happened; :mod:`~.trees` holds
hand-written reference trees, :mod:`~.render` pictures (Pillow) and
:mod:`~.bench` the figures of ``minions bench sim``.
"""
