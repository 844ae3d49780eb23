"""Enrichment (the paper's): user-given layman task / tree pairs appended to a dataset, with the
technical and spoon-fed prompts :func:`minions.describe` writes.

The examples file has the format of ``minions/data/examples.json``
(``{"examples": [{"task": "...", "tree": "<BehaviorTree>..."}]}``; a task may also be a dict of
styles). Each tree must be valid for the agent and grammar; it is simulated like every row
(``seeds``, ``steps``) so its row carries metrics, and its ``task`` is its hindsight label. A
layman text that copies one of the paper's evaluation prompts, or shares a run of five words
with any evaluation prompt (:func:`~trainers.datasets.leakage.shared_run`: the paper's nine and
the benchmark suites' test prompts), is an error, and so are seeds in the evaluation range.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from minions import ConfigError, Validator, describe, parse_xml, to_xml
from minions.generation.prompts import ExampleSet

from . import leakage
from .hindsight import labels as hindsight_labels
from .io import JsonlWriter, read_rows
from .rows import make_row, tree_id
from .search import Simulations, resolve


def enrich(
    source: str | Path | None,
    examples: str | Path,
    out: str | Path,
    *,
    agent: Any = None,
    grammar: Any = None,
    env: str = "Foraging-v1",
    steps: int = 500,
    seeds: Sequence[int] = (0,),
    resume: bool = False,
) -> int:
    """Write ``source``'s rows then the examples' rows to ``out``; returns the rows added."""
    from . import tasks as T

    T.check_seeds(seeds, what="enrich seeds")
    agent_cls, gram, prims = resolve(agent, grammar, env)
    validator = Validator(gram, prims)
    items = ExampleSet.load(examples).examples
    if not items:
        raise ConfigError(f"{examples}: no examples")
    trees = []
    for i, example in enumerate(items):
        node = parse_xml(example.tree)
        report = validator.validate(node)
        if not report.valid:
            raise ConfigError(f"{examples}: example {i}: {report.summary()}")
        for style, text in example.task.items():
            held = leakage.leaks(text)
            if held is not None:
                raise ConfigError(
                    f"{examples}: example {i}: its {style} task copies the paper's "
                    f"{held.task}/{held.style} evaluation prompt"
                )
            shared = leakage.shared_run(text)
            if shared is not None:
                words, item = shared
                raise ConfigError(
                    f"{examples}: example {i}: its {style} task shares the words {words!r} "
                    f"with the {item.task}/{item.style} evaluation prompt {item.text!r}"
                )
        trees.append(node)
    xmls = [to_xml(t, pretty=False) for t in trees]
    sims = Simulations(env=env, steps=steps, agent=agent, grammar=grammar)
    runs = sims.run(xmls, seeds)
    agent_name = agent if isinstance(agent, str) else f"{agent_cls.__module__}:{agent_cls.__name__}"
    rows: list[dict[str, Any]] = []
    for i, (example, node, xml, metrics) in enumerate(zip(items, trees, xmls, runs, strict=True)):
        if metrics is None:
            raise ConfigError(f"{examples}: example {i}: its simulation failed")
        labels = hindsight_labels(metrics, env=env)
        prompts = {style: describe(node, prims, style) for style in ("technical", "spoonfed")}
        prompts = leakage.without_held_out(prompts)  # the user's own texts are checked above
        prompts.update(example.task)
        for style, text in sorted(prompts.items()):
            rows.append(
                make_row(
                    tree=xml,
                    task=labels[0][0] if labels else None,
                    style=style,
                    prompt=text,
                    method="enrich",
                    env=env,
                    steps=steps,
                    seeds=seeds,
                    metrics=metrics,
                    key=f"enrich/{i}/{tree_id(xml)}/{style}",
                    agent=agent_name,
                    grammar=grammar if isinstance(grammar, str) else "default",
                    labels=[name for name, _ in labels],
                )
            )
    before = read_rows(source) if source is not None else []
    with JsonlWriter(out, resume=resume) as writer:
        done = {str(r.get("key")) for r in writer.existing}
        if not writer.existing:
            writer.write_batch(before)
        writer.write_batch(r for r in rows if r["key"] not in done)
    return len(rows)
