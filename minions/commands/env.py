"""``minions env list | show ID``: the registered simulation environments.

For every environment: its id, the agent whose primitives its trees use, those primitives by node
type, the part types and areas its tasks may name, the tasks it registers (``sim.tasks``; those a
benchmark suite holds out marked ``test``) and its suites (``sim.suites``).
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "env",
        help="list the simulation environments, or show one's primitives, tasks and suites",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("action", choices=("list", "show"), help="list every env, or show one")
    parser.add_argument("id", nargs="?", default=None, help="the environment to show")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.set_defaults(func=run)


def describe_env(env_id: str) -> dict[str, Any]:
    """What ``minions env`` prints for one environment, as a dict."""
    from minions.core.errors import ConfigError
    from minions.core.primitives import class_spec, primitives_of
    from sim.env import registry
    from sim.suites import suites_of, test_effects
    from sim.tasks import env_goals, list_tasks

    spec = registry[env_id]
    cls = spec.env_class()
    agent = cls.agent_class
    prims = primitives_of(agent)
    suites = suites_of(env_id)
    held = test_effects(env_id)
    try:
        parts, areas = env_goals(env_id)
    except ConfigError:  # a task model of its own (Zones-v0), or no tasks at all
        parts, areas = (), ()
    try:
        tasks = list_tasks(env_id)
    except ConfigError:
        tasks = []
    return {
        "id": spec.id,
        "description": spec.description or next(iter((cls.__doc__ or "").strip().splitlines()), ""),
        "agent": class_spec(agent),
        "primitives": [{"name": p.name, "type": p.node_type} for p in prims],
        "parts": list(parts),
        "areas": list(areas),
        "tasks": [
            {"name": t.name, "split": "test" if t.effect in held else "train"} for t in tasks
        ],
        "suites": [s.name for s in suites],
        "prompt_description": cls.prompt_description,
    }


def run(args: argparse.Namespace) -> int:
    from sim.env import list_envs

    from ..core.errors import ConfigError

    if args.action == "list":
        envs = [describe_env(e) for e in list_envs()]
        if args.json:
            print(json.dumps(envs, indent=2))
            return 0
        for e in envs:
            test = sum(t["split"] == "test" for t in e["tasks"])
            suites = ", ".join(e["suites"]) or "-"
            print(
                f"{e['id']:14s} agent {e['agent']}  {len(e['primitives'])} primitives  "
                f"{len(e['tasks'])} tasks ({test} held out)  suites: {suites}"
            )
        return 0
    if not args.id:
        raise ConfigError("env show needs an environment id (see `minions env list`)")
    e = describe_env(args.id)
    if args.json:
        print(json.dumps(e, indent=2))
        return 0
    print(f"{e['id']}: {e['description']}")
    print(f"  agent: {e['agent']}")
    print(f"  parts: {', '.join(e['parts']) or '-'}; areas: {', '.join(e['areas']) or '-'}")
    by_type: dict[str, list[str]] = {}
    for p in e["primitives"]:
        by_type.setdefault(p["type"], []).append(p["name"])
    print("  primitives:")
    for kind, names in by_type.items():
        print(f"    {kind}: {', '.join(names)}")
    for split in ("train", "test"):
        names = [t["name"] for t in e["tasks"] if t["split"] == split]
        print(f"  {split} tasks ({len(names)}): {'; '.join(names) or '-'}")
    print(f"  suites: {', '.join(e['suites']) or '-'}")
    print(f"  prompt description: {e['prompt_description']}")
    return 0
