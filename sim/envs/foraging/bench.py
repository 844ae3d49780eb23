"""Simulator benchmark: robot-steps per second, alone, batched, and as the swarm grows.

Figures (Foraging-v1 defaults: 10 robots, 20 parts), over the reference trees the README names:
the hand-written maintain, clean and find trees of :mod:`sim.trees` and a tree sampled from the
paper's grammar for the robot (seed 0), each named in the output:

* ``trees`` — one simulation of 1,000 steps of each tree on one core (median of ``repeat``);
* ``robot_steps_per_s`` — the same over all of them: robot-steps over the summed median times;
* ``batched_robot_steps_per_s`` — many simulations at once through :func:`sim.evaluate`
  (process pool over every core; each task runs a chunk as one batched world), the trees in turn;
* ``scaling`` — one simulation of the maintain tree with 10, 100 and 1,000 robots: CPU
  microseconds per robot-step (and wall).

Wall-clock figures suffer when other processes share the cores; the CPU-time figures beside
them are what an idle machine gives.

Ratios are against the paper's reference implementation measured on this kind of machine:
1.9×10^4 robot-steps/s (10 robots, 20 parts, 1,000 steps in 0.53 s, headless).
"""

from __future__ import annotations

import os
import statistics
import time
from typing import Any

from ...batch import Recipe, evaluate
from ...env import make
from .env import run_batch
from .trees import CLEAN, FIND, MAINTAIN

REFERENCE_ROBOT_STEPS_PER_S = 1.9e4
TARGETS = {"robot_steps_per_s": 1.9e5, "batched_robot_steps_per_s": 1.0e6}


def sampled_tree(seed: int = 0) -> str:
    """A tree sampled from the paper's grammar for the foraging robot (genotype sampling)."""
    from minions.core.sampling import sample_trees
    from minions.core.tree import to_xml

    from .robot import RobotAgent

    return to_xml(sample_trees(1, seed=seed, primitives=RobotAgent)[0].tree, pretty=False)


def reference_trees() -> dict[str, str]:
    """The trees the benchmark times, by name."""
    return {"maintain": MAINTAIN, "clean": CLEAN, "find": FIND, "sampled (seed 0)": sampled_tree()}


def one_sim(
    tree: str = MAINTAIN, *, agents: int = 10, steps: int = 1000, repeat: int = 3, seed: int = 0
) -> tuple[float, float]:
    """Median wall time and median CPU time (s) of one simulation of ``tree``."""
    walls, cpus = [], []
    for k in range(repeat):
        env = make("Foraging-v1", agents=agents, steps=steps, seed=seed + k)
        env.reset(seed=seed + k)
        start, cpu = time.perf_counter(), time.process_time()
        env.run(tree)
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    return statistics.median(walls), statistics.median(cpus)


def measure(
    *,
    steps: int = 1000,
    sims: int = 128,
    workers: int | None = None,
    scaling: tuple[int, ...] = (10, 100, 1000),
    repeat: int = 5,
) -> dict[str, Any]:
    """Run every figure; returns them as a JSON-able dict."""
    agents = 10
    trees = reference_trees()
    names = list(trees)
    per_tree: list[dict[str, Any]] = []
    walls: list[float] = []
    cpus: list[float] = []
    for name, tree in trees.items():
        secs, cpu_s = one_sim(tree, agents=agents, steps=steps, repeat=repeat)
        walls.append(secs)
        cpus.append(cpu_s)
        per_tree.append(
            {
                "tree": name,
                "seconds": secs,
                "cpu_seconds": cpu_s,
                "robot_steps_per_s": agents * steps / secs,
                "robot_steps_per_cpu_s": agents * steps / cpu_s if cpu_s else 0.0,
                "robot_steps_per_s_vs_reference": agents
                * steps
                / secs
                / REFERENCE_ROBOT_STEPS_PER_S,
            }
        )
    one_s = sum(walls) / len(walls)
    one_cpu = sum(cpus) / len(cpus)
    single = agents * steps / one_s

    chunk = 32
    start, cpu = time.perf_counter(), time.process_time()
    run_batch([(trees[names[s % len(names)]], s) for s in range(chunk)], {"steps": steps})
    core_batched = chunk * agents * steps / (time.perf_counter() - start)
    core_batched_cpu = chunk * agents * steps / (time.process_time() - cpu)

    n_workers = workers or os.cpu_count() or 1
    recipes = [
        Recipe(trees[names[s % len(names)]], seed=s, params={"steps": steps}) for s in range(sims)
    ]
    start = time.perf_counter()
    results = evaluate(
        recipes, workers=n_workers, progress=False, chunk_size=max(1, -(-sims // (2 * n_workers)))
    )
    wall = time.perf_counter() - start
    failed = sum(not r.ok for r in results)
    batched = sims * agents * steps / wall
    cpu_total = sum(r.cpu_seconds for r in results)
    batched_cpu = sims * agents * steps / (cpu_total / n_workers) if cpu_total else 0.0

    rows = []
    for n in scaling:
        n_steps = max(50, min(steps, 100_000 // n))
        secs, cpu = one_sim(MAINTAIN, agents=n, steps=n_steps, repeat=1 if n > 100 else repeat)
        rows.append(
            {
                "agents": n,
                "steps": n_steps,
                "seconds": secs,
                "cpu_seconds": cpu,
                "us_per_robot_step": cpu / (n * n_steps) * 1e6,
                "us_per_robot_step_wall": secs / (n * n_steps) * 1e6,
                "robot_steps_per_s": n * n_steps / secs,
            }
        )
    base = rows[0]["us_per_robot_step"] if rows else 1.0
    for row in rows:
        row["cost_vs_10_robots"] = row["us_per_robot_step"] / base

    return {
        "tree": "mean over " + ", ".join(names) + " (sim.trees; scaling: maintain)",
        "trees": per_tree,
        "sampled_tree_xml": trees[names[-1]],
        "repeat": repeat,
        "steps": steps,
        "one_simulation_s": one_s,
        "robot_steps_per_s": single,
        "robot_steps_per_cpu_s": agents * steps / one_cpu,
        "robot_steps_per_s_vs_reference": single / REFERENCE_ROBOT_STEPS_PER_S,
        "batched_one_core_robot_steps_per_s": core_batched,
        "batched_one_core_robot_steps_per_cpu_s": core_batched_cpu,
        "batched_robot_steps_per_s": batched,
        "batched_robot_steps_per_s_cpu_bound": batched_cpu,
        "batched_vs_reference": batched / REFERENCE_ROBOT_STEPS_PER_S,
        "batched_sims": sims,
        "batched_workers": n_workers,
        "batched_failed": failed,
        "scaling": rows,
        "reference_robot_steps_per_s": REFERENCE_ROBOT_STEPS_PER_S,
        "targets": TARGETS,
    }


def report(figures: dict[str, Any]) -> str:
    """The figures as a few lines of text."""
    ref = figures["reference_robot_steps_per_s"]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    lines = [
        f"{row['tree']:19s} {row['robot_steps_per_s']:12,.0f} robot-steps/s  "
        f"({row['robot_steps_per_s_vs_reference']:.1f}x the reference)   "
        f"{row['seconds'] * 1e3:.1f} ms per simulation (median of {figures['repeat']}); "
        f"CPU time: {row['robot_steps_per_cpu_s']:,.0f}/s"
        for row in figures["trees"]
    ]
    lines += [
        f"one simulation      {figures['robot_steps_per_s']:12,.0f} robot-steps/s  "
        f"({figures['robot_steps_per_s_vs_reference']:.1f}x the reference's {ref:,.0f}; "
        f"target 10x)   {figures['one_simulation_s'] * 1e3:.1f} ms per simulation, the mean "
        f"over the {len(figures['trees'])} trees",
        f"batched, one core   {figures['batched_one_core_robot_steps_per_s']:12,.0f} "
        f"robot-steps/s  "
        f"({figures['batched_one_core_robot_steps_per_s'] / ref:.1f}x)",
        f"batched, {figures['batched_workers']} workers "
        f"{figures['batched_robot_steps_per_s']:12,.0f} robot-steps/s  "
        f"({figures['batched_vs_reference']:.1f}x; target 1,000,000/s)"
        f"   {figures['batched_sims']} simulations, the trees in turn",
    ]
    lines.append(
        f"CPU-time figures (what an idle machine would give): one simulation "
        f"{figures['robot_steps_per_cpu_s']:,.0f}/s, batched one core "
        f"{figures['batched_one_core_robot_steps_per_cpu_s']:,.0f}/s, batched "
        f"{figures['batched_workers']} workers "
        f"{figures['batched_robot_steps_per_s_cpu_bound']:,.0f}/s "
        f"(load average now {load:.1f})"
    )
    for row in figures["scaling"]:
        lines.append(
            f"{row['agents']:5d} robots, maintain {row['us_per_robot_step']:8.2f} us CPU "
            f"per robot-step  ({row['cost_vs_10_robots']:.2f}x the 10-robot cost; "
            f"wall {row['us_per_robot_step_wall']:.2f} us)"
        )
    return "\n".join(lines)
