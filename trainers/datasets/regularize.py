"""Trees that share their parts across tasks: one answer per family of tasks, checked by the
simulator.

A search (or a sampling model) finds each task's tree alone, so sibling tasks get unrelated
trees: ``cover:north`` keeps a branch at the beacon, ``cover:south`` one at the hazard, and
``aggregate:south,avoid:hazard`` is written as a sequence where ``aggregate:north,avoid:hazard``
is a selector with a flee branch in front. No prompt names those differences, so a model taught
on them cannot tell from the words which tree to write, and it learns no rule for how a task's
parts map onto a tree's parts (the diagnosis in ``docs/zones.md``: the cover tasks' taught trees
are never fitted).

:func:`regularize` replaces such trees by trees built from other tasks' trees, where the
simulator says they do the task as well:

1. **Renaming within a family.** Tasks with the same goal kinds in the same order and other
   arguments (``cover:north`` / ``cover:south``; ``good:waste`` / ``good:storage``) form a family.
   Every member's tree is renamed into every other member (each argument token of a primitive's
   name, split on ``_``, swapped for the member's: ``is_in_north_zone`` -> ``is_in_south_zone``;
   a name that does not exist drops the candidate). The tree that does the most members' tasks
   becomes theirs.
2. **Composition.** For a task ``S`` with goal ``g`` whose rest ``S - g`` is another task of the
   rows, every top-level branch that a tree of a task holding ``g`` has is tried in front of the
   rest's tree (``Selector(piece, *branches(tree(S - g)))``). The piece that composes the most
   such tasks becomes the tree of every one it composes.

A candidate replaces a task's tree when it succeeds on at least as many of the seeds as the
task's best tree and its mean score is at most ``tolerance`` below it (the rule of
:mod:`.simplify`). Every candidate of a stage is simulated in one batch
(:class:`.search.Simulations`, which refuses the benchmark's evaluation seeds). Nothing here
names an environment: goals, arguments and primitives come from the rows and the agent.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from minions import Node, parse_xml, to_xml

from . import tasks as T
from .mutate import Mutator
from .search import Simulations
from .simplify import SEEDS, TOLERANCE, _parse, prepared, with_figures

ROOT = "BehaviorTree"


@dataclass(frozen=True)
class Regularized:
    """One task's tree before and after :func:`regularize`, with the figures of each."""

    task: str
    xml: str
    original: str
    source: str
    """``own``, ``renamed from TASK`` or ``composed: TASK + a branch of TASK``."""
    score: float
    original_score: float
    success_rate: float
    original_success_rate: float
    seeds: tuple[int, ...]
    metrics: tuple[dict[str, Any], ...]

    @property
    def changed(self) -> bool:
        return self.xml != self.original


def split_goal(goal: str) -> tuple[str, str | None]:
    kind, sep, arg = goal.partition(":")
    return kind, (arg if sep else None)


def shape(task: str) -> tuple[tuple[str, bool], ...]:
    """A task's family: its goal kinds in order, with whether each takes an argument."""
    return tuple((k, a is not None) for k, a in map(split_goal, task.split(",")))


def renaming(source: str, target: str) -> dict[str, str] | None:
    """The argument tokens that turn ``source`` into ``target`` (same family), or None."""
    if shape(source) != shape(target):
        return None
    mapping: dict[str, str] = {}
    for a, b in zip(source.split(","), target.split(","), strict=True):
        (_, x), (_, y) = split_goal(a), split_goal(b)
        if x is None or y is None:
            continue
        if mapping.get(x, y) != y:
            return None  # one argument would have to become two (kept ones count)
        mapping[x] = y
    return {x: y for x, y in mapping.items() if x != y}


def rename(tree: Node, mapping: Mapping[str, str], primitives: set[str]) -> Node | None:
    """``tree`` with every leaf's name tokens renamed; None when a new name is no primitive."""
    if tree.text is not None and not tree.children:
        name = "_".join(mapping.get(t, t) for t in tree.text.split("_"))
        if name != tree.text and name not in primitives:
            return None
        return Node(tree.kind, (), name, tree.attrs)
    children = []
    for child in tree.children:
        new = rename(child, mapping, primitives)
        if new is None:
            return None
        children.append(new)
    return Node(tree.kind, tuple(children), tree.text, tree.attrs)


def branches(tree: Node) -> tuple[Node, ...]:
    """A tree's top-level branches: the children of its top ``Selector``, else its top node."""
    top = tree.children[0] if tree.kind == ROOT and len(tree.children) == 1 else tree
    return top.children if top.kind == "Selector" else (top,)


def compose(piece: Node, rest: Node) -> Node:
    """``piece`` tried first, then ``rest``'s branches."""
    return Node(ROOT, (Node("Selector", (piece, *branches(rest))),))


def regularize(
    trees: Iterable[tuple[str, str]],
    *,
    env: str = "Foraging-v1",
    seeds: Sequence[int] = SEEDS,
    steps: int | None = None,
    tolerance: float = TOLERANCE,
    agent: Any = None,
    grammar: Any = None,
    workers: int | None = None,
    sims: Simulations | None = None,
    compose_goals: bool = True,
) -> dict[str, Regularized]:
    """One tree per task for the ``(task, xml)`` pairs (a task may come with several trees: its
    best on ``seeds`` stands for it), regularized as the module docstring says. Tasks whose
    trees all fail to parse, validate or simulate are left out of the answer."""
    mutator, prims, sims, own = prepared(
        "regularize", env, seeds, tolerance, steps, agent, grammar, workers, "process", sims
    )
    names = {p.name for p in prims}
    try:
        return _regularize(
            list(trees), env, tuple(seeds), tolerance, sims, mutator, names, compose_goals
        )
    finally:
        if own:
            sims.close()


def _regularize(
    pairs: list[tuple[str, str]],
    env: str,
    seeds: tuple[int, ...],
    tolerance: float,
    sims: Simulations,
    mutator: Mutator,
    names: set[str],
    compose_goals: bool,
) -> dict[str, Regularized]:
    tasks = {name: T.get_task(name, env) for name, _ in pairs}
    # keyed by the composition string (its goals): a named task (``maintain``) joins the
    # families and compositions of the goals it is made of
    canon = {name: str(getattr(t, "composition", t.name)) for name, t in tasks.items()}
    by_task: dict[str, list[str]] = {}
    for name, xml in pairs:
        node = _parse(xml)
        if node is not None and mutator.valid(node):
            xml = to_xml(node, pretty=False)
            if xml not in by_task.setdefault(canon[name], []):
                by_task[canon[name]].append(xml)
    task_of = {canon[n]: t for n, t in tasks.items()}

    # each task's best own tree is its bar (every task's trees in one batch)
    jobs = [(task, task, xml) for task, xmls in sorted(by_task.items()) for xml in xmls]
    scored: dict[str, list[tuple[tuple[float, float, tuple[Any, ...]], str]]] = {}
    for (_, task, xml), fig in zip(jobs, _batch(sims, jobs, seeds, task_of), strict=True):
        if fig is not None:
            scored.setdefault(task, []).append((fig, xml))
    best: dict[str, dict[str, Any]] = {}
    for task, options in scored.items():
        (rate, score, runs), xml = max(options, key=lambda p: (p[0][0], p[0][1], -len(p[1])))
        best[task] = {"xml": xml, "rate": rate, "score": score, "runs": runs, "source": "own"}
    bar = {t: (b["rate"], b["score"]) for t, b in best.items()}
    bar_xml = {t: str(b["xml"]) for t, b in best.items()}

    def passes(task: str, fig: tuple[float, float, tuple[Any, ...]] | None) -> bool:
        return fig is not None and fig[0] >= bar[task][0] and fig[1] >= bar[task][1] - tolerance

    def adopt(task: str, xml: str, fig: Any, source: str) -> None:
        best[task] = {"xml": xml, "rate": fig[0], "score": fig[1], "runs": fig[2], "source": source}

    # 1. one renamed tree per family; 2. a goal's piece in front of the rest's tree; then 1
    # again, so that a family member whose rest is missing takes a composed sibling's tree
    _families(best, sims, seeds, task_of, mutator, names, passes, adopt)
    if compose_goals:
        _compose(best, sims, seeds, task_of, mutator, passes, adopt)
        _families(best, sims, seeds, task_of, mutator, names, passes, adopt)

    out = {}
    for task, b in best.items():
        out[task] = Regularized(
            task=task,
            xml=b["xml"],
            original=bar_xml[task],
            source=b["source"],
            score=round(float(b["score"]), 6),
            original_score=round(float(bar[task][1]), 6),
            success_rate=float(b["rate"]),
            original_success_rate=float(bar[task][0]),
            seeds=seeds,
            metrics=tuple(b["runs"]),
        )
    return out


def _families(
    best: dict[str, dict[str, Any]],
    sims: Simulations,
    seeds: tuple[int, ...],
    task_of: Any,
    mutator: Mutator,
    names: set[str],
    passes: Any,
    adopt: Any,
) -> None:
    """Each family's members get the one member's tree, renamed, that does most of their tasks
    (ties: the higher success and score summed over them, a tree already built from others',
    the shorter)."""
    families: dict[tuple[tuple[str, bool], ...], list[str]] = {}
    for task in sorted(best):
        families.setdefault(shape(task), []).append(task)
    for members in families.values():
        if len(members) < 2:
            continue
        jobs: list[tuple[str, str, str]] = []  # (template's task, member, xml)
        for src in members:
            tree = parse_xml(best[src]["xml"])
            for dst in members:
                mapping = renaming(src, dst)
                new = rename(tree, mapping or {}, names) if mapping is not None else None
                if new is not None and mutator.valid(new):
                    jobs.append((src, dst, to_xml(new, pretty=False)))
        wins = _wins(sims, jobs, seeds, task_of, passes)
        if not wins:
            continue
        src = max(sorted(wins), key=lambda s: _rank(wins[s], best[s]))
        if len(wins[src]) < 2:
            continue  # a template that only does its own task changes nothing
        origin = best[src]["source"]
        for dst, xml, fig in wins[src]:
            if xml != best[dst]["xml"]:
                via = (
                    src if origin == "own" or origin.startswith("renamed") else f"{src} ({origin})"
                )
                adopt(dst, xml, fig, f"renamed from {via}")


def _tokens(tree: Node) -> set[str]:
    return {t for n in tree.walk() if n.text and not n.children for t in n.text.split("_")}


def _rank(wins: list[tuple[str, str, Any]], template: Mapping[str, Any]) -> tuple[Any, ...]:
    return (
        len(wins),
        round(sum(fig[0] for _, _, fig in wins), 6),
        round(sum(fig[1] for _, _, fig in wins), 6),
        template["source"] != "own",
        -len(template["xml"]),
    )


def _wins(
    sims: Simulations,
    jobs: list[tuple[str, str, str]],
    seeds: tuple[int, ...],
    task_of: Any,
    passes: Any,
) -> dict[str, list[tuple[str, str, Any]]]:
    """Per source (a template's task, a piece), the ``(task, xml, figures)`` of its candidates
    that pass their task's bar, every job ``(source, task, xml)`` simulated in one batch."""
    wins: dict[str, list[tuple[str, str, Any]]] = {}
    for (src, task, xml), fig in zip(jobs, _batch(sims, jobs, seeds, task_of), strict=True):
        if passes(task, fig):
            wins.setdefault(src, []).append((task, xml, fig))
    return wins


def _batch(
    sims: Simulations, jobs: list[tuple[str, str, str]], seeds: tuple[int, ...], task_of: Any
) -> list[tuple[float, float, tuple[Any, ...]] | None]:
    runs_of = sims.run([x for _, _, x in jobs], seeds) if jobs else []
    out: list[tuple[float, float, tuple[Any, ...]] | None] = []
    for (_, dst, _), runs in zip(jobs, runs_of, strict=True):
        t = task_of[dst]
        out.append(
            None if runs is None else (T.success_rate(t, runs), T.mean_score(t, runs), tuple(runs))
        )
    return out


def _compose(
    best: dict[str, dict[str, Any]],
    sims: Simulations,
    seeds: tuple[int, ...],
    task_of: Any,
    mutator: Mutator,
    passes: Any,
    adopt: Any,
) -> None:
    by_goals = {frozenset(t.split(",")): t for t in best}
    targets: dict[str, list[tuple[str, str]]] = {}  # goal -> [(task, rest)]
    for task in sorted(best):
        goals = task.split(",")
        if len(goals) < 2:
            continue
        for g in goals:
            rest = by_goals.get(frozenset(goals) - {g})
            if rest is not None:
                targets.setdefault(g, []).append((task, rest))
    for g, pairs in sorted(targets.items()):
        pieces: dict[str, Node] = {}
        for task in sorted(best):
            goals = task.split(",")
            if g in goals:
                # a branch that names another goal's argument is that goal's, not g's
                others = {a for k, a in map(split_goal, goals) if a and (k, a) != split_goal(g)}
                for b in branches(parse_xml(best[task]["xml"])):
                    if not others & _tokens(b):
                        pieces.setdefault(to_xml(b, pretty=False), b)
        jobs: list[tuple[str, str, str]] = []
        for key, piece in sorted(pieces.items()):
            for task, rest in pairs:
                cand = compose(piece, parse_xml(best[rest]["xml"]))
                if mutator.valid(cand):
                    jobs.append((key, task, to_xml(cand, pretty=False)))
        wins = _wins(sims, jobs, seeds, task_of, passes)
        if not wins:
            continue
        key = max(sorted(wins), key=lambda k: (len(wins[k]), -len(k)))  # then the shorter
        rests = dict(pairs)
        for task, xml, fig in wins[key]:
            if xml != best[task]["xml"]:
                adopt(task, xml, fig, f"composed: {rests[task]} + the {g} branch")


def regularize_rows(
    rows: Sequence[Mapping[str, Any]], *, env: str, **kwargs: Any
) -> tuple[list[dict[str, Any]], dict[str, Regularized]]:
    """Rows with each task's tree replaced by its regularized tree (every row of a task gets
    the same tree), and the per-task results (keyed by the task's composition string). Rows
    without a task or a tree, or of a task left out, pass unchanged; a dataset row (one with
    ``metrics``) gets the new tree's metrics on the seeds, a sampled row (``reward``,
    ``success``) the new tree's figures. A rewritten row equal in prompt and tree to a row
    already kept is dropped; the input's own rows are never."""
    todo = [(str(r["task"]), str(r["tree"])) for r in rows if r.get("task") and r.get("tree")]
    done = regularize(todo, env=env, **kwargs)
    out: list[dict[str, Any]] = []
    seen: set[tuple[str, str]] = set()
    for row in rows:
        new = dict(row)
        d = None
        if row.get("task") and row.get("tree"):
            t = T.get_task(str(row["task"]), env)
            d = done.get(str(getattr(t, "composition", t.name)))
        if d is not None and d.changed:
            new["regularized_from"] = str(row["tree"])
            new["regularized"] = d.source
            new["tree"] = d.xml
            for key, value in (("reward", d.score), ("success", d.success_rate)):
                if key in new:  # a sampled row's figures are the new tree's
                    new[key] = value
            with_figures(new, d)
            pair = (str(new.get("prompt", "")), str(new["tree"]))
            if pair in seen:  # a rewritten row equal to one kept already
                continue
            seen.add(pair)
        elif row.get("tree"):
            seen.add((str(row.get("prompt", "")), str(row["tree"])))
        out.append(new)
    return out, done
