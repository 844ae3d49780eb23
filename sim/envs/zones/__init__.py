"""``Zones-v0``: classic swarm behaviours (aggregation, dispersion, coverage, homing, hazard
avoidance, flocking) in a square arena with named zones.

:mod:`~.env` is the environment (``ZonesEnv``, ``run_batch``); :mod:`~.world` the batched
state and the tick semantics; :mod:`~.robot` the 27 primitives for one robot (the reference)
and :mod:`~.swarm` the same as mask programs over every robot; :mod:`~.motion` and
:mod:`~.geometry` the motion modes and the arena's layout; :mod:`~.metrics` what an episode
measured; :mod:`~.tasks` the world's tasks as data (goals, exact rules, side effects, scores)
and :mod:`~.suite` its benchmark suite; :mod:`~.oracles` hand-written trees that prove each test
task solvable; :mod:`~.floors` the suite's floors and ceiling; :mod:`~.render` pictures
(Pillow) and :mod:`~.bench` its speed.
"""
