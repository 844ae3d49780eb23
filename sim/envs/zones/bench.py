"""``Zones-v0`` speed: robot-steps per CPU-second, against the reference executor in the same
process.

Over a few trees (oracles of a homing, a flocking, a patrolling and a dispersing task, and a
tree sampled from the default grammar), 15 robots, 600 steps:

* ``reference`` — one simulation at a time, every robot ticked by the reference interpreter
  (:class:`minions.core.execute.TreeRunner` per robot): the baseline;
* ``vector`` — one simulation at a time, the tree compiled into mask programs;
* ``batched`` — ``sims`` simulations in one world (:func:`~.env.run_batch`), the trees in turn.

CPU time (``time.process_time``) is the figure: wall time on a shared machine is printed beside
it. ``python -m sim.envs.zones.bench [--sims 64] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

from ...env import Executor, make
from .env import ENV_ID, run_batch
from .oracles import oracle

TARGET = 1e5
"""Batched robot-steps per CPU-second this environment aims at."""


def bench_trees() -> dict[str, str]:
    """The trees the benchmark times, by name."""
    from minions.core.sampling import sample_trees
    from minions.core.tree import to_xml

    from .robot import ZoneRobot

    sampled = to_xml(sample_trees(1, seed=0, primitives=ZoneRobot)[0].tree, pretty=False)
    return {
        "aggregate:home,avoid:hazard": oracle("aggregate:home,avoid:hazard"),
        "flock,avoid:hazard": oracle("flock,avoid:hazard"),
        "cover:north,avoid:hazard": oracle("cover:north,avoid:hazard"),
        "disperse": oracle("disperse"),
        "sampled (seed 0)": sampled,
    }


def _timed(fn: Callable[[], object]) -> tuple[float, float]:
    start, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - start, time.process_time() - cpu


def measure(*, sims: int = 64, steps: int = 600, agents: int = 15) -> dict[str, Any]:
    """Every figure of the module docstring, JSON-able."""
    trees = bench_trees()
    names = list(trees)
    rows = []
    totals = {"reference": [0.0, 0.0], "vector": [0.0, 0.0]}
    for name, tree in trees.items():
        row: dict[str, Any] = {"tree": name}
        executors: tuple[Executor, ...] = ("reference", "vector")
        for executor in executors:
            env = make(ENV_ID, agents=agents, steps=steps, seed=0)
            env.reset(seed=0)
            wall, cpu = _timed(partial(env.run, tree, executor=executor))
            totals[executor][0] += wall
            totals[executor][1] += cpu
            row[f"{executor}_robot_steps_per_cpu_s"] = agents * steps / max(cpu, 1e-9)
        rows.append(row)
    jobs = [(trees[names[s % len(names)]], s) for s in range(sims)]
    params = {"agents": agents, "steps": steps}
    b_wall, b_cpu = _timed(lambda: run_batch(jobs, params))
    work = agents * steps
    out: dict[str, Any] = {
        "env": ENV_ID,
        "agents": agents,
        "steps": steps,
        "trees": rows,
        "reference_robot_steps_per_cpu_s": len(trees) * work / max(totals["reference"][1], 1e-9),
        "reference_robot_steps_per_s": len(trees) * work / max(totals["reference"][0], 1e-9),
        "vector_robot_steps_per_cpu_s": len(trees) * work / max(totals["vector"][1], 1e-9),
        "vector_robot_steps_per_s": len(trees) * work / max(totals["vector"][0], 1e-9),
        "batched_sims": sims,
        "batched_robot_steps_per_cpu_s": sims * work / max(b_cpu, 1e-9),
        "batched_robot_steps_per_s": sims * work / max(b_wall, 1e-9),
        "target_batched_robot_steps_per_cpu_s": TARGET,
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0,
    }
    ref = out["reference_robot_steps_per_cpu_s"]
    out["vector_vs_reference"] = out["vector_robot_steps_per_cpu_s"] / ref
    out["batched_vs_reference"] = out["batched_robot_steps_per_cpu_s"] / ref
    return out


def report(f: dict[str, Any]) -> str:
    """The figures as text."""
    lines = [
        f"{f['env']}: {f['agents']} robots, {f['steps']} steps; robot-steps per CPU-second "
        f"(wall clock beside it; load average {f['load_average']:.1f})",
    ]
    for row in f["trees"]:
        lines.append(
            f"  {row['tree']:30s} reference {row['reference_robot_steps_per_cpu_s']:10,.0f}   "
            f"vector {row['vector_robot_steps_per_cpu_s']:10,.0f}"
        )
    lines += [
        f"reference executor, one simulation  {f['reference_robot_steps_per_cpu_s']:12,.0f}/s "
        f"(wall {f['reference_robot_steps_per_s']:,.0f}/s)",
        f"vectorised, one simulation          {f['vector_robot_steps_per_cpu_s']:12,.0f}/s "
        f"(wall {f['vector_robot_steps_per_s']:,.0f}/s)  {f['vector_vs_reference']:.1f}x",
        f"batched, {f['batched_sims']} simulations in one world "
        f"{f['batched_robot_steps_per_cpu_s']:10,.0f}/s "
        f"(wall {f['batched_robot_steps_per_s']:,.0f}/s)  {f['batched_vs_reference']:.1f}x the "
        f"reference; target {f['target_batched_robot_steps_per_cpu_s']:,.0f}/s",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim.envs.zones.bench", description=__doc__)
    parser.add_argument("--sims", type=int, default=64, help="simulations in the batched world")
    parser.add_argument("--steps", type=int, default=600, help="steps per simulation")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    figures = measure(sims=args.sims, steps=args.steps)
    print(json.dumps(figures, indent=1) if args.json else report(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
