"""Dataset rows: one JSON object per (prompt, style, tree), and their checks.

Every row has at least ``tree`` (compact canonical XML, what the constrained decoder emits and
what SFT targets must be), ``task`` (a task name; None when a Method A tree accomplishes no
task), ``style``, ``prompt`` (the task text only, not the system prompt), ``method``, ``env``
(id with version), ``steps``, ``seeds`` and ``metrics`` (one dict per seed, same order), so
anyone can re-simulate a row and get the same numbers. Generators add ``key`` (what made the
row, for resuming), ``score`` and ``success_rate`` for ``task``, ``nodes``, ``agent`` and
``grammar``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

from minions import Validator, load_agent, load_grammar, parse_xml, to_xml

STYLES = ("layman", "technical", "spoonfed")
METHODS = ("a", "b", "search", "compose", "enrich", "hindsight")
REQUIRED = ("tree", "task", "style", "prompt", "method", "env", "steps", "seeds", "metrics")
DEFAULT_AGENT = "sim.robot:RobotAgent"


def tree_id(xml: str) -> str:
    """A short stable id of a tree's XML."""
    return hashlib.sha1(xml.encode("utf-8")).hexdigest()[:12]


def make_row(
    *,
    tree: str,
    task: str | None,
    style: str,
    prompt: str,
    method: str,
    env: str,
    steps: int,
    seeds: Sequence[int],
    metrics: Sequence[Mapping[str, Any]],
    key: str,
    agent: str = DEFAULT_AGENT,
    grammar: str = "default",
    **extra: Any,
) -> dict[str, Any]:
    """A row (see the module docstring); ``tree`` is re-serialised compactly."""
    from . import tasks as T

    if task is not None:
        T.refuse_test([task], env, what="dataset")
    xml = to_xml(parse_xml(tree), pretty=False)
    row: dict[str, Any] = {
        "key": key,
        "tree": xml,
        "task": task,
        "style": style,
        "prompt": prompt,
        "method": method,
        "env": env,
        "steps": int(steps),
        "seeds": [int(s) for s in seeds],
        "metrics": [dict(m) for m in metrics],
        "nodes": parse_xml(xml).size,
        "agent": agent,
        "grammar": grammar,
    }
    if task is not None and metrics:
        t = T.get_task(task, env)
        row["score"] = round(T.mean_score(t, metrics), 6)
        row["success_rate"] = T.success_rate(t, metrics)
    row.update(extra)
    return row


class RowChecker:
    """Checks rows: required fields and types, the tree compact, canonical and valid for the
    row's agent and grammar, one metrics dict per seed."""

    def __init__(self) -> None:
        self._validators: dict[tuple[str, str], Validator] = {}

    def _validator(self, agent: str, grammar: str) -> Validator:
        key = (agent, grammar)
        if key not in self._validators:
            gram = load_grammar(None if grammar in ("", "default") else grammar)
            self._validators[key] = Validator(gram, load_agent(agent))
        return self._validators[key]

    def issues(self, row: Mapping[str, Any]) -> list[str]:
        out = [f"missing field {name!r}" for name in REQUIRED if name not in row]
        if out:
            return out
        if row["style"] not in STYLES:
            out.append(f"style {row['style']!r} is not one of {', '.join(STYLES)}")
        if not isinstance(row["prompt"], str) or not row["prompt"].strip():
            out.append("prompt is empty")
        if row["method"] not in METHODS:
            out.append(f"method {row['method']!r} is not one of {', '.join(METHODS)}")
        if row["task"] is not None:
            try:
                from . import tasks as T

                T.get_task(str(row["task"]), str(row["env"]))
            except Exception as exc:
                out.append(f"task {row['task']!r}: {exc}")
        seeds, metrics = row["seeds"], row["metrics"]
        if not isinstance(seeds, list) or not all(isinstance(s, int) for s in seeds):
            out.append("seeds must be a list of integers")
        elif not isinstance(metrics, list) or len(metrics) != len(seeds):
            out.append("metrics must be a list with one dict per seed")
        if not isinstance(row["steps"], int) or row["steps"] < 1:
            out.append("steps must be a positive integer")
        xml = row["tree"]
        if not isinstance(xml, str):
            return [*out, "tree must be XML text"]
        try:
            node = parse_xml(xml)
        except Exception as exc:
            return [*out, f"tree: {exc}"]
        if to_xml(node, pretty=False) != xml:
            out.append("tree is not compact canonical XML (minions.to_xml(node, pretty=False))")
        try:
            validator = self._validator(
                str(row.get("agent") or DEFAULT_AGENT), str(row.get("grammar") or "default")
            )
        except Exception as exc:
            return [*out, f"agent/grammar: {exc}"]
        report = validator.validate(node)
        out += [f"tree: {issue}" for issue in report.issues]
        return out
