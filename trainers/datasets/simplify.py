"""Simulator-checked simplification: the smallest tree that does a task as well as the one found.

A tree that a search or a sampling model finds for a task often carries children that change
nothing: a ``Sequence`` guarded by a condition that never holds, a second action after one that
already succeeded, a ``Selector`` around a single child. Trained on such trees, a model learns the
noise with the behaviour, and two tasks that share a goal (``flock`` and ``flock,avoid:hazard``)
get trees that share no part, so nothing teaches the model how goals compose.

:func:`simplify` edits a tree one step at a time: it deletes a child of a composite (when the
grammar allows the composite one child fewer) or replaces a composite that has a single child by
that child. An edit is kept when the edited tree succeeds on at least as many of the seeds as the
original and its mean score is at most ``tolerance`` below the original's; of the edits kept in a
round, the smallest tree wins (then the higher score, then the XML, so the result depends only on
the simulations). Rounds repeat until no edit is kept. Every tree of a round, for every task, is
simulated in one batch (:class:`.search.Simulations`, which refuses the benchmark's evaluation
seeds), so the seeds here are training seeds.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from minions import ConfigError, Node, parse_xml, to_xml

from . import tasks as T
from .mutate import Mutator, paths, replace
from .search import Simulations, resolve

SEEDS = (0, 1, 2, 3)
"""Training seeds a simplification is checked on (the adapt loop's own)."""
TOLERANCE = 0.02
"""How far below the original's mean score a simpler tree may fall and still be kept."""


@dataclass(frozen=True)
class Simplified:
    """One tree before and after :func:`simplify`, with both trees' figures on ``seeds``."""

    task: str
    xml: str
    original: str
    nodes: int
    original_nodes: int
    score: float
    original_score: float
    success_rate: float
    original_success_rate: float
    seeds: tuple[int, ...]
    metrics: tuple[dict[str, Any], ...]
    rounds: int

    @property
    def changed(self) -> bool:
        return self.xml != self.original


def edits(tree: Node, mutator: Mutator) -> list[Node]:
    """Every valid one-step simplification of ``tree``: a child deleted, or a composite with a
    single child replaced by that child."""
    out: list[Node] = []
    for path, node in paths(tree):
        if len(node.children) >= 2:
            out += [replace(tree, (*path, i), None) for i in range(len(node.children))]
        if len(node.children) == 1 and path:  # the root (BehaviorTree) stays
            out.append(replace(tree, path, node.children[0]))
    seen: set[str] = set()
    valid = []
    for cand in out:
        xml = to_xml(cand, pretty=False)
        if xml not in seen and mutator.valid(cand):
            seen.add(xml)
            valid.append(cand)
    return valid


def _figures(task: Any, runs: Sequence[Mapping[str, Any]]) -> tuple[float, float]:
    return T.mean_score(task, runs), T.success_rate(task, runs)


def prepared(
    what: str,
    env: str,
    seeds: Sequence[int],
    tolerance: float,
    steps: int | None,
    agent: Any,
    grammar: Any,
    workers: int | None,
    executor: str,
    sims: Simulations | None,
) -> tuple[Mutator, Any, Simulations, bool]:
    """The settings :func:`simplify` and ``regularize.regularize`` share, checked: the mutator
    (validity), the primitives, the simulations (the caller's, or new ones for ``steps``, by
    default the environment's episode length) and whether they are new (the caller closes)."""
    if tolerance < 0:
        raise ConfigError(f"tolerance must be >= 0, got {tolerance}")
    if not seeds:
        raise ConfigError(f"{what} needs at least one seed")
    _, gram, prims = resolve(agent, grammar, env)
    if steps is None:
        import sim

        steps = int(sim.registry[env].make().steps)
    own = sims is None
    sims = sims or Simulations(
        env=env, steps=steps, agent=agent, grammar=grammar, workers=workers, executor=executor
    )
    return Mutator(gram, prims), prims, sims, own


def with_figures(row: dict[str, Any], done: Any) -> None:
    """A dataset row (one with ``metrics``) gets the new tree's metrics and figures on the
    seeds ``done`` (a :class:`Simplified` or ``Regularized``) ran, so it re-simulates to them."""
    if "metrics" in row:
        row.update(
            seeds=list(done.seeds),
            metrics=[dict(m) for m in done.metrics],
            score=done.score,
            success_rate=done.success_rate,
        )


def simplify(
    pairs: Iterable[tuple[str, str]],
    *,
    env: str = "Foraging-v1",
    seeds: Sequence[int] = SEEDS,
    steps: int | None = None,
    tolerance: float = TOLERANCE,
    agent: Any = None,
    grammar: Any = None,
    workers: int | None = None,
    executor: str = "process",
    sims: Simulations | None = None,
    max_rounds: int = 30,
    progress: bool = True,
) -> list[Simplified]:
    """Each ``(task, xml)`` pair simplified (see the module docstring), in the order given.

    A tree whose simulation fails, or that is not valid for the agent and grammar, comes back
    unchanged with zero figures and ``rounds == 0``. ``steps`` defaults to the environment's
    episode length; ``sims`` reuses a caller's simulation cache."""
    pairs = list(pairs)
    mutator, _, sims, own = prepared(
        "simplify", env, seeds, tolerance, steps, agent, grammar, workers, executor, sims
    )
    tasks = {name: T.get_task(name, env) for name, _ in pairs}
    compact = [_compact(xml) for _, xml in pairs]
    unique = sorted(set(zip((n for n, _ in pairs), compact, strict=True)))
    start = dict(zip(unique, sims.run([x for _, x in unique], seeds), strict=True))
    state: dict[tuple[str, str], dict[str, Any]] = {}
    for (name, xml), runs in start.items():
        node = _parse(xml)
        if runs is None or node is None or not mutator.valid(node):
            state[(name, xml)] = {"node": None, "xml": xml, "runs": (), "rounds": 0}
            continue
        score, rate = _figures(tasks[name], runs)
        state[(name, xml)] = {
            "node": node,
            "xml": xml,
            "runs": tuple(runs),
            "score": score,
            "rate": rate,
            "base_score": score,
            "base_rate": rate,
            "rounds": 0,
            "done": False,
        }
    bar = _bar(len(unique), progress)
    try:
        for _ in range(max_rounds):
            active = [k for k, s in state.items() if s["node"] is not None and not s["done"]]
            if not active:
                break
            jobs = [(k, cand) for k in active for cand in edits(state[k]["node"], mutator)]
            xmls = [to_xml(c, pretty=False) for _, c in jobs]
            runs_of = sims.run(xmls, seeds) if xmls else []
            best: dict[tuple[str, str], tuple[tuple[int, float, str], Node, str, Any]] = {}
            for (k, cand), xml, runs in zip(jobs, xmls, runs_of, strict=True):
                if runs is None:
                    continue
                s = state[k]
                score, rate = _figures(tasks[k[0]], runs)
                if rate < s["base_rate"] or score < s["base_score"] - tolerance:
                    continue
                rank = (cand.size, -round(score, 6), xml)
                if k not in best or rank < best[k][0]:
                    best[k] = (rank, cand, xml, (tuple(runs), score, rate))
            for k in active:
                s = state[k]
                if k not in best:
                    s["done"] = True
                    bar.update(1)
                    continue
                _, cand, xml, (runs, score, rate) = best[k]
                s.update(node=cand, xml=xml, runs=runs, score=score, rate=rate)
                s["rounds"] += 1
            bar.set_postfix_str(f"simulated {sims.simulated}", refresh=False)
    finally:
        bar.close()
        if own:
            sims.close()
    out = []
    for name, xml in zip((n for n, _ in pairs), compact, strict=True):
        s = state[(name, xml)]
        ok = s["node"] is not None
        out.append(
            Simplified(
                task=tasks[name].name,
                xml=s["xml"],
                original=xml,
                nodes=s["node"].size if ok else 0,
                original_nodes=_size(xml),
                score=round(s.get("score", 0.0), 6),
                original_score=round(s.get("base_score", 0.0), 6),
                success_rate=s.get("rate", 0.0),
                original_success_rate=s.get("base_rate", 0.0),
                seeds=tuple(int(x) for x in seeds),
                metrics=tuple(s["runs"]),
                rounds=s["rounds"],
            )
        )
    return out


def simplify_rows(
    rows: Sequence[Mapping[str, Any]], *, env: str, **kwargs: Any
) -> tuple[list[dict[str, Any]], list[Simplified]]:
    """Rows with each tree replaced by its simplification, and the simplifications.

    A row needs ``task`` and ``tree``; rows without a task pass unchanged. A dataset row (one
    with ``metrics``) gets the simplified tree's metrics on the simplification's seeds, so it
    can still be re-simulated to the same numbers. Rows that become equal in prompt and tree
    are kept once."""
    todo = [(str(r["task"]), str(r["tree"])) for r in rows if r.get("task")]
    done = simplify(todo, env=env, **kwargs)
    by_pair = {(d.task, d.original): d for d in done}
    out: list[dict[str, Any]] = []
    seen: set[tuple[str, str]] = set()
    for row in rows:
        new = dict(row)
        if row.get("task"):
            task = T.get_task(str(row["task"]), env).name
            d = by_pair.get((task, _compact(str(row["tree"]))))
            if d is not None and d.changed:
                new["tree"] = d.xml
                new["simplified_from"] = d.original
                if "nodes" in new:
                    new["nodes"] = d.nodes
                with_figures(new, d)
        pair = (str(new.get("prompt", "")), str(new["tree"]))
        if pair in seen:
            continue
        seen.add(pair)
        out.append(new)
    return out, done


def _parse(xml: str) -> Node | None:
    try:
        return parse_xml(xml)
    except ValueError:  # TreeParseError: malformed or hostile XML stays as it is
        return None


def _compact(xml: str) -> str:
    node = _parse(xml)
    return xml if node is None else to_xml(node, pretty=False)


def _size(xml: str) -> int:
    node = _parse(xml)
    return 0 if node is None else node.size


def _bar(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    class Bar(tqdm):  # type: ignore[misc,type-arg]
        monitor_interval = 0  # no monitor thread (it would make the process pool spawn)

    return Bar(total=total, disable=not enabled, desc="simplify", unit="tree")
