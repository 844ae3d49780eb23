"""The paper's Method A with the simulator filter and hindsight labels.

Structures (placeholder trees from the grammar sampler, deduplicated by shape) are populated
with random primitives of each leaf's node kind; each populated tree is simulated (``seeds``,
500 steps by default, batched over the cores) and kept when the filter accepts it, with the
paper's attempt limit per structure (``attempts`` populations, then the structure is dropped).
A kept tree gets the technical and spoon-fed prompts :func:`minions.core.describe` writes, and a
layman prompt from the teacher rephrasing the technical one (when a teacher is given) or from
the templates of the task the tree accomplishes (its hindsight label). The row's ``task`` is the
best hindsight label (None when it accomplishes none); ``labels`` lists them all. With
``hindsight=True`` each label also gets rows of its own (method ``hindsight``) with template
prompts in the three styles, so a random tree that happens to sort scrap into the waste becomes
a correct example of that task.

Work goes in chunks of ``chunk`` structures; a chunk's rows are written (sorted by structure)
in one batch, so a killed run resumes after its last complete chunk and writes the same file as
an uninterrupted one. Every simulation is cached next to the output.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from minions import ConfigError, GenotypeParams, Node, Sampler, describe, to_xml

from .filters import Filter
from .hindsight import labels as hindsight_labels
from .io import JsonlWriter
from .leakage import without_held_out
from .rows import make_row, tree_id
from .search import Simulations, resolve
from .templates import STYLES, task_prompts

Rephrase = Callable[[Sequence[str]], Sequence[str | None]]
"""Technical prompts in, layman rephrasings out (None where the teacher failed)."""


def populate(shape: Node, primitives: Any, rng: np.random.Generator) -> Node:
    """``shape`` with every placeholder leaf set to a random primitive of its node kind."""
    if not shape.children and shape.kind in primitives.node_types():
        names = primitives.names(shape.kind)
        return shape.with_text(names[int(rng.integers(len(names)))])
    return shape.with_children(tuple(populate(c, primitives, rng) for c in shape.children))


def structures(
    sampler: Sampler, seed: int, *, limit: int = 1_000_000
) -> Iterator[tuple[int, Node]]:
    """Distinct placeholder structures ``(index, tree)``, in a fixed order for a seed."""
    seen: set[str] = set()
    seeds = np.random.default_rng(seed)
    index = 0
    for _ in range(limit):
        shape = sampler.sample(int(seeds.integers(2**63 - 1)), placeholders=True).tree
        key = to_xml(shape, pretty=False)
        if key in seen:
            continue
        seen.add(key)
        yield index, shape
        index += 1


@dataclass
class MethodAStats:
    candidates: int = 0
    accepted: int = 0
    structures: int = 0
    seconds: float = 0.0
    rule_passes: dict[str, int] = field(default_factory=dict)
    rows: int = 0

    @property
    def rate(self) -> float:
        return self.candidates / self.seconds if self.seconds else 0.0


def _rng(seed: int, sid: int, attempt: int) -> np.random.Generator:
    return np.random.default_rng([seed, sid, attempt, zlib.crc32(b"method-a")])


def method_a(
    n: int,
    out: str | Path,
    *,
    seed: int = 0,
    rules: Sequence[str] = (),
    agent: Any = None,
    grammar: Any = None,
    env: str = "Foraging-v1",
    steps: int = 500,
    seeds: Sequence[int] = (0,),
    attempts: int = 10,
    chunk: int = 128,
    sampling: GenotypeParams | None = None,
    rephrase: Rephrase | None = None,
    hindsight: bool = False,
    resume: bool = False,
    progress: bool = True,
    workers: int | None = None,
    executor: str = "process",
    max_structures: int | None = None,
) -> MethodAStats:
    """Write rows for ``n`` accepted trees to ``out`` (see the module docstring).

    Stops after ``max_structures`` structures (default ``max(1000, 100 * n)``) even when fewer
    trees passed the filter; ``stats.accepted`` says how many did. ``seeds`` in the benchmark's
    evaluation range (10^6 up) are a :class:`~minions.ConfigError`.
    """
    if n < 1:
        raise ConfigError(f"n must be >= 1, got {n}")
    if attempts < 1:
        raise ConfigError(f"attempts must be >= 1, got {attempts}")
    from . import tasks as T

    T.check_seeds(seeds, what="Method A seeds")
    filt = Filter.parse(rules)
    agent_cls, gram, prims = resolve(agent, grammar, env)
    sampler = Sampler(gram, sampling or GenotypeParams(max_nodes=30), None)
    agent_name = agent if isinstance(agent, str) else f"{agent_cls.__module__}:{agent_cls.__name__}"
    grammar_name = grammar if isinstance(grammar, str) else "default"
    output = Path(out)
    writer = JsonlWriter(output, resume=resume)
    sims = Simulations(
        env=env,
        steps=steps,
        agent=agent,
        grammar=grammar,
        workers=workers,
        executor=executor,
        cache=output.with_name(output.name + ".cache.jsonl"),
    )
    stats = MethodAStats(rule_passes={r.text: 0 for r in filt.rules})
    done_trees = {str(r.get("structure")) for r in writer.existing if r.get("method") == "a"}
    accepted_before = len(done_trees)
    stats.accepted = accepted_before
    stream = structures(sampler, seed)
    bar = _bar(n, progress, accepted_before)
    start = time.perf_counter()
    checked = False
    try:
        limit = max_structures if max_structures is not None else max(1000, 100 * n)
        while stats.accepted < n and stats.structures < limit:
            batch = [next(stream) for _ in range(min(chunk, limit - stats.structures))]
            stats.structures += len(batch)
            if any(str(s) in done_trees for s, _ in batch):
                continue  # a chunk written before the interruption
            kept: dict[int, tuple[Node, list[dict[str, Any]], int]] = {}
            pending = {sid: shape for sid, shape in batch}
            for attempt in range(attempts):
                if not pending:
                    break
                trees = {
                    sid: populate(shape, prims, _rng(seed, sid, attempt))
                    for sid, shape in pending.items()
                }
                xmls = [to_xml(t, pretty=False) for t in trees.values()]
                runs = sims.run(xmls, seeds)
                stats.candidates += len(xmls)
                for (sid, tree), metrics in zip(trees.items(), runs, strict=True):
                    if metrics is None:
                        continue  # a failed simulation: this attempt is lost, not the run
                    if not checked:
                        filt.check(metrics)
                        checked = True
                    for rule in filt.rules:
                        stats.rule_passes[rule.text] += rule.holds(metrics)
                    if filt.accepts(metrics):
                        kept[sid] = (tree, metrics, attempt)
                        del pending[sid]
            rows: list[dict[str, Any]] = []
            for sid in sorted(kept):
                if stats.accepted >= n:
                    break
                tree, metrics, attempt = kept[sid]
                mine = _rows(
                    tree,
                    metrics,
                    sid,
                    attempt,
                    prims,
                    seed=seed,
                    env=env,
                    steps=steps,
                    seeds=seeds,
                    rephrase=rephrase,
                    hindsight=hindsight,
                    agent=agent_name,
                    grammar=grammar_name,
                )
                if not mine:
                    continue  # every prompt of it copies evaluation text: not a row, not kept
                rows += mine
                stats.accepted += 1
                bar.update(1)
            stats.rows += writer.write_batch(rows)
            stats.seconds = time.perf_counter() - start
            bar.set_postfix_str(
                f"candidates {stats.candidates} ({stats.rate:.0f}/s) accepted "
                f"{stats.accepted - accepted_before}/{stats.candidates}",
                refresh=False,
            )
    finally:
        stats.seconds = time.perf_counter() - start
        bar.close()
        writer.close()
        sims.close()
    return stats


def _rows(
    tree: Node,
    metrics: list[dict[str, Any]],
    sid: int,
    attempt: int,
    prims: Any,
    *,
    seed: int,
    env: str,
    steps: int,
    seeds: Sequence[int],
    rephrase: Rephrase | None,
    hindsight: bool,
    agent: str,
    grammar: str,
) -> list[dict[str, Any]]:
    xml = to_xml(tree, pretty=False)
    labels = hindsight_labels(metrics, env=env)
    task = labels[0][0] if labels else None
    prompts = {style: describe(tree, prims, style) for style in ("technical", "spoonfed")}
    layman: str | None = None
    if rephrase is not None:
        layman = (list(rephrase([prompts["technical"]])) or [None])[0]
    if layman is None and task is not None:
        from . import tasks as T

        t = T.get_task(task, env)
        found = task_prompts(
            T.goals_of(t), "layman", 1, seed=seed * 7919 + sid, leave=T.left_alone(t)
        )
        layman = found[0] if found else None
    if layman is not None:
        prompts["layman"] = layman
    prompts = without_held_out(prompts)
    common: dict[str, Any] = dict(
        tree=xml,
        env=env,
        steps=steps,
        seeds=seeds,
        metrics=metrics,
        agent=agent,
        grammar=grammar,
        structure=sid,
        attempt=attempt,
        labels=[name for name, _ in labels],
    )
    rows = [
        make_row(task=task, style=style, prompt=text, method="a", key=f"a/{sid}/{style}", **common)
        for style, text in sorted(prompts.items())
    ]
    if hindsight:
        from . import tasks as T

        for name, _ in labels:
            t = T.get_task(name, env)
            goals, leave = T.goals_of(t), T.left_alone(t)
            for style in STYLES:
                found = task_prompts(goals, style, 1, seed=seed * 7919 + sid, leave=leave)
                for j, text in enumerate(found):
                    rows.append(
                        make_row(
                            task=name,
                            style=style,
                            prompt=text,
                            method="hindsight",
                            key=f"hindsight/{sid}/{name}/{style}/{j}",
                            **common,
                        )
                    )
    return rows


def _bar(total: int, enabled: bool, initial: int) -> Any:
    from tqdm import tqdm

    class Bar(tqdm):  # type: ignore[misc,type-arg]
        monitor_interval = 0

    return Bar(total=total, initial=initial, disable=not enabled, desc="method a", unit="tree")


__all__ = ["MethodAStats", "method_a", "populate", "structures", "tree_id"]
