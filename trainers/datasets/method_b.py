"""The paper's Method B: a teacher fills a placeholder structure and invents its task.

For each structure (placeholder trees from the grammar sampler, deduplicated by shape) the
teacher gets the environment, the agent's primitives and the unpopulated structure, and answers
``TASK: <text>`` then the tree, decoded under :func:`~trainers.datasets.teacher.structure_grammar`:
only the leaf names are free, so the paper's "did the LLM keep the structure" check cannot fail
(it is still made, :func:`same_shape`). The filled tree is simulated and filtered like Method A
(``rules``, the attempt limit per structure); a kept tree gets the teacher's text as its layman
prompt and the technical and spoon-fed prompts from :func:`minions.describe`, its task from its
hindsight label. Rows of a structure are written together; a resumed run skips the structures
already in the file (the teacher is seeded per structure and attempt).
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from minions import (
    ConfigError,
    GenotypeParams,
    Node,
    Sampler,
    Validator,
    describe,
    parse_xml,
    to_xml,
)
from minions.generation.prompts import DEFAULT_ENVIRONMENT, system_prompt

from . import leakage
from .filters import Filter
from .hindsight import labels as hindsight_labels
from .io import JsonlWriter
from .method_a import structures
from .rows import make_row
from .search import Simulations, resolve
from .teacher import Teacher


def same_shape(a: Node, b: Node) -> bool:
    """Same node kinds in the same places (leaf texts aside)."""
    if a.kind != b.kind or len(a.children) != len(b.children):
        return False
    return all(same_shape(x, y) for x, y in zip(a.children, b.children, strict=True))


@dataclass
class MethodBStats:
    structures: int = 0
    calls: int = 0
    failed_calls: int = 0
    changed_structure: int = 0
    accepted: int = 0
    rows: int = 0
    seconds: float = 0.0
    rule_passes: dict[str, int] = field(default_factory=dict)


def method_b(
    n: int,
    out: str | Path,
    teacher: Teacher,
    *,
    seed: int = 0,
    rules: Sequence[str] = (),
    agent: Any = None,
    grammar: Any = None,
    env: str = "Foraging-v1",
    steps: int = 500,
    seeds: Sequence[int] = (0,),
    attempts: int = 3,
    sampling: GenotypeParams | None = None,
    environment: str = DEFAULT_ENVIRONMENT,
    resume: bool = False,
    progress: bool = True,
    max_structures: int | None = None,
) -> MethodBStats:
    """Write rows for ``n`` accepted trees to ``out`` (see the module docstring); ``seeds`` in
    the benchmark's evaluation range (10^6 up) are a :class:`~minions.ConfigError`."""
    if n < 1 or attempts < 1:
        raise ConfigError("n and attempts must be >= 1")
    from . import tasks as T

    T.check_seeds(seeds, what="Method B seeds")
    filt = Filter.parse(rules)
    agent_cls, gram, prims = resolve(agent, grammar, env)
    validator = Validator(gram, prims)
    sampler = Sampler(gram, sampling or GenotypeParams(max_nodes=16), None)
    system = system_prompt(prims, environment=environment)
    agent_name = agent if isinstance(agent, str) else f"{agent_cls.__module__}:{agent_cls.__name__}"
    output = Path(out)
    writer = JsonlWriter(output, resume=resume)
    sims = Simulations(
        env=env,
        steps=steps,
        agent=agent,
        grammar=grammar,
        cache=output.with_name(output.name + ".cache.jsonl"),
    )
    stats = MethodBStats(rule_passes={r.text: 0 for r in filt.rules})
    done = {int(r["structure"]) for r in writer.existing if "structure" in r}
    stats.accepted = len(done)
    limit = max_structures if max_structures is not None else max(100, 20 * n)
    bar = _bar(n, progress, stats.accepted)
    start = time.perf_counter()
    try:
        for sid, shape in structures(sampler, seed):
            if stats.accepted >= n or stats.structures >= limit:
                break
            stats.structures += 1
            if sid in done:
                continue
            rows = _structure(
                sid,
                shape,
                teacher,
                prims,
                validator,
                sims,
                filt,
                stats,
                system,
                seed=seed,
                seeds=seeds,
                attempts=attempts,
                env=env,
                steps=steps,
                agent=agent_name,
                grammar=grammar if isinstance(grammar, str) else "default",
            )
            if rows:
                stats.rows += writer.write_batch(rows)
                stats.accepted += 1
                bar.update(1)
            bar.set_postfix_str(
                f"structures {stats.structures} calls {stats.calls} failed {stats.failed_calls}",
                refresh=False,
            )
    finally:
        stats.seconds = time.perf_counter() - start
        bar.close()
        writer.close()
        sims.close()
    return stats


def _structure(
    sid: int,
    shape: Node,
    teacher: Teacher,
    prims: Any,
    validator: Validator,
    sims: Simulations,
    filt: Filter,
    stats: MethodBStats,
    system: str,
    *,
    seed: int,
    seeds: Sequence[int],
    attempts: int,
    env: str,
    steps: int,
    agent: str,
    grammar: str,
) -> list[dict[str, Any]]:
    for attempt in range(attempts):
        teacher.seed = zlib.crc32(f"b/{seed}/{sid}/{attempt}".encode()) % 2**31
        stats.calls += 1
        answer = teacher.fill(shape, prims, system)
        if answer is None:
            stats.failed_calls += 1
            continue
        text, xml = answer
        try:
            tree = parse_xml(xml)
        except Exception:
            stats.failed_calls += 1
            continue
        if not same_shape(tree, shape) or not validator.validate(tree).valid:
            stats.changed_structure += 1
            continue
        compact = to_xml(tree, pretty=False)
        metrics = sims.run([compact], seeds)[0]
        if metrics is None:
            continue
        for rule in filt.rules:
            stats.rule_passes[rule.text] += rule.holds(metrics)
        if not filt.accepts(metrics):
            continue
        labels = hindsight_labels(metrics, env=env)
        task = labels[0][0] if labels else None
        prompts = {"layman": text}
        prompts.update({s: describe(tree, prims, s) for s in ("technical", "spoonfed")})
        prompts = leakage.without_held_out(prompts)
        return [
            make_row(
                tree=compact,
                task=task,
                style=style,
                prompt=prompt,
                method="b",
                env=env,
                steps=steps,
                seeds=seeds,
                metrics=metrics,
                key=f"b/{sid}/{style}",
                agent=agent,
                grammar=grammar,
                structure=sid,
                attempt=attempt,
                labels=[name for name, _ in labels],
                teacher=teacher.model,
            )
            for style, prompt in sorted(prompts.items())
        ]
    return []


def _bar(total: int, enabled: bool, initial: int) -> Any:
    from tqdm import tqdm

    class Bar(tqdm):  # type: ignore[misc,type-arg]
        monitor_interval = 0

    return Bar(total=total, initial=initial, disable=not enabled, desc="method b", unit="tree")
