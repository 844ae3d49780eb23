"""Arguments and lookups shared by the subcommands."""

from __future__ import annotations

import argparse
from typing import Any

DEFAULT_AGENT = "sim.robot:RobotAgent"
"""The foraging robot of the paper's environment."""


def add_agent_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--agent",
        default=DEFAULT_AGENT,
        metavar="A",
        help=f"agent class as package.module:Class or file.py:Class (default: {DEFAULT_AGENT})",
    )


def add_executor_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--executor",
        choices=("process", "serial", "ray"),
        default="process",
        help="where the simulations run: process (a local pool of --workers), serial, or ray "
        "(the Ray cluster at RAY_ADDRESS, else a local one; pip install 'minions[ray]'); the "
        "results are the same (default: process)",
    )


def add_grammar_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--grammar",
        default=None,
        metavar="G",
        help="grammar as a JSON file or package.module:attr (default: the paper's grammar)",
    )


def resolve_agent(spec: str) -> type:
    from ..core.primitives import load_agent

    return load_agent(spec)


def resolve_grammar(spec: str | None) -> Any:
    from ..core.grammar import load_grammar

    return load_grammar(spec)


def paper_task_lines(metrics: dict[str, Any]) -> list[str]:
    """One line per paper task of a metrics dict: the paper's rule, the exact rule, the exact
    score (what ``simulate`` and ``run`` print)."""
    success = metrics.get("task_success", {})
    exact = metrics.get("task_exact", {})
    score = metrics.get("task_score", {})
    lines = []
    for task in success:
        mark = "yes" if success[task] else "no"
        ex = "yes" if exact.get(task) else "no"
        value = float(score.get(task, 0.0))
        lines.append(f"  task {task:27s} paper {mark:3s}  exact {ex:3s}  score {value:.3f}")
    return lines


def env_agent(env: str, agent: str) -> str:
    """``--agent``, or the environment's own agent where it was left at the foraging robot
    (``--env Zones-v0`` needs no ``--agent``)."""
    from sim.env import registry

    if agent != DEFAULT_AGENT or env not in registry:
        return agent
    from ..core.primitives import class_spec, load_agent

    own = registry[env].env_class().agent_class
    if own is load_agent(DEFAULT_AGENT):  # the foraging robot: keep the name runs record
        return agent
    return class_spec(own)
