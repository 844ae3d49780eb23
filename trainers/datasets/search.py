"""Simulator-guided search for high-scoring trees, many tasks at once.

One simulation's metrics score a tree for every task, so all tasks share one pool of simulated
trees: each task keeps an elite (its best distinct trees), every generation mutates each task's
elite (:mod:`trainers.datasets.mutate`, donors from every task's elite, so a tree that cleans and
one that stores can be combined into one that maintains), and all mutants are simulated in one
large batch (``sim.tasks.score_trees``, both cores). A single task also tracks its goals as
tasks of their own, for the same reason.

Diversity: an elite keeps one tree per behaviour (the same score on every seed), the shortest.
At the end each task's best candidates are pruned (a child deleted while the score does not
drop), re-simulated on fresh seeds, and ranked by mean score, then size: shorter trees are
cheaper training rows. Search depends only on its seed and the simulation results, which a
cache (JSONL, optional) keeps; a resumed search replays to the same result without simulating
again.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from minions import (
    ConfigError,
    GenotypeParams,
    Grammar,
    Node,
    PrimitiveSet,
    default_grammar,
    load_agent,
    load_grammar,
    parse_xml,
    primitives_of,
    sample_trees,
    to_xml,
)

from . import tasks as T
from .io import JsonlWriter
from .mutate import Mutator, paths, replace


@dataclass(frozen=True)
class SearchConfig:
    """How hard to search; defaults find the paper's three tasks' reference scores here."""

    steps: int = 500
    seeds: tuple[int, ...] = (0,)
    """seeds every candidate is simulated on during the search"""
    select_seeds: tuple[int, ...] = (1, 2)
    """seeds the whole elite is re-simulated on to pick the trees kept (less luck of seed 0)"""
    final_seeds: tuple[int, ...] = (100, 101, 102, 103)
    """fresh seeds the kept trees are re-simulated on (their rows' seeds and reported scores)"""
    initial: int = 800
    generations: int = 24
    children: int = 32
    """mutants per task per generation"""
    elite: int = 12
    keep: int = 3
    """distinct trees returned per task"""
    max_nodes: int = 40
    prune_rounds: int = 2
    workers: int | None = None
    executor: str = "process"
    """where the simulations run: ``process`` (a local pool of ``workers``), ``serial`` or
    ``ray`` (the cluster at ``RAY_ADDRESS``, else a local one); the results are the same"""

    def __post_init__(self) -> None:
        from sim.batch import check_executor

        check_executor(self.executor)
        for name in ("initial", "elite", "keep", "max_nodes"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"search {name} must be >= 1")
        if not self.seeds or not self.final_seeds:
            raise ConfigError("search needs at least one seed and one final seed")
        if self.steps < 1:
            raise ConfigError("search steps must be >= 1")
        for name in ("seeds", "select_seeds", "final_seeds"):
            T.check_seeds(getattr(self, name), what=f"search {name}")


@dataclass(frozen=True)
class Found:
    """A tree the search found for a task, with its metrics on the final seeds."""

    task: str
    xml: str
    score: float
    success_rate: float
    seeds: tuple[int, ...]
    metrics: tuple[dict[str, Any], ...]
    nodes: int
    search_score: float = 0.0


@dataclass
class _Entry:
    xml: str
    node: Node
    score: float
    signature: tuple[float, ...]


@dataclass
class SearchResult:
    found: dict[str, list[Found]]
    evaluated: int
    simulations: int
    seconds: float
    history: dict[str, list[float]] = field(default_factory=dict)


def resolve(
    agent: Any = None, grammar: Any = None, env: str = "Foraging-v1"
) -> tuple[type, Grammar, PrimitiveSet]:
    """The agent class (default: the environment's), grammar and primitive set."""
    import sim

    if env not in sim.registry:
        raise ConfigError(f"unknown environment {env!r}; registered: {', '.join(sim.list_envs())}")
    agent_cls = load_agent(agent) if isinstance(agent, str) else agent
    if agent_cls is None:
        agent_cls = sim.registry[env].env_class().agent_class
    if not isinstance(agent_cls, type):
        agent_cls = type(agent_cls)
    gram = grammar if isinstance(grammar, Grammar) else load_grammar(grammar)
    return agent_cls, gram or default_grammar(), primitives_of(agent_cls)


class Simulations:
    """Metrics of (tree, seed) pairs, simulated in batches, cached (optionally in a file)."""

    def __init__(
        self,
        *,
        env: str = "Foraging-v1",
        steps: int = 500,
        agent: Any = None,
        grammar: Any = None,
        workers: int | None = None,
        executor: str = "process",
        cache: str | Path | None = None,
    ) -> None:
        import sim
        from sim.batch import check_executor

        if env not in sim.registry:
            raise ConfigError(
                f"unknown environment {env!r}; registered: {', '.join(sim.list_envs())}"
            )
        self.env = env
        self.steps = steps
        self.agent = agent
        self.grammar = grammar
        self.workers = workers
        self.executor = check_executor(executor)
        self.memo: dict[tuple[str, int], dict[str, Any] | None] = {}
        self.simulated = 0
        self._file: JsonlWriter | None = None
        if cache is not None:
            self._file = JsonlWriter(cache, resume=True)
            for row in self._file.existing:
                if row.get("steps") == steps and row.get("env") == env:
                    self.memo[(row["xml"], int(row["seed"]))] = row.get("metrics")

    def _probe(self) -> Any:
        """Any task of the environment: score_trees needs one; the metrics serve every task."""
        listed = T.list_tasks(self.env)
        if not listed:
            raise ConfigError(f"environment {self.env!r} registers no tasks")
        return listed[0]

    def close(self) -> None:
        if self._file is not None:
            self._file.close()

    def run(self, xmls: Sequence[str], seeds: Sequence[int]) -> list[list[dict[str, Any]] | None]:
        """Per tree: its metrics on each seed, or None when a simulation failed or it is
        invalid. Dataset simulations never run on the benchmark's evaluation seeds."""
        T.check_seeds(seeds, what="dataset simulation seeds")
        todo = sorted(
            {x for x in xmls if any((x, s) not in self.memo for s in seeds)},
            key=list(xmls).index,
        )
        if todo:
            scores = T.api().score_trees(
                todo,
                self._probe(),
                env=self.env,
                seeds=tuple(seeds),
                steps=self.steps,
                workers=self.workers,
                executor=self.executor,
                agent=self.agent,
                grammar=self.grammar,
            )
            fresh = []
            for xml, ts in zip(todo, scores, strict=True):
                ok = bool(ts.valid) and len(ts.metrics) == len(seeds)
                for k, seed in enumerate(seeds):
                    m = _plain(ts.metrics[k]) if ok else None
                    if m is not None and m.get("error"):
                        m = None
                    self.memo[(xml, seed)] = m
                    fresh.append(
                        {
                            "xml": xml,
                            "seed": seed,
                            "steps": self.steps,
                            "env": self.env,
                            "metrics": m,
                        }
                    )
            self.simulated += len(todo) * len(seeds)
            if self._file is not None:
                self._file.write_batch(fresh)
        out: list[list[dict[str, Any]] | None] = []
        for xml in xmls:
            runs = [self.memo.get((xml, s)) for s in seeds]
            out.append(None if any(r is None for r in runs) else [r for r in runs if r])
        return out


def _plain(metrics: Mapping[str, Any]) -> dict[str, Any]:
    return dict(json.loads(json.dumps(dict(metrics), default=str)))


class Search:
    """The search (see the module docstring)."""

    def __init__(
        self,
        tasks: Sequence[Any],
        *,
        agent: Any = None,
        grammar: Any = None,
        env: str = "Foraging-v1",
        config: SearchConfig | None = None,
        seed: int = 0,
        cache: str | Path | None = None,
        progress: bool = True,
        sampling: GenotypeParams | None = None,
        helpers: str = "goals",
        initial_trees: Sequence[str] = (),
        specs: bool = False,
    ) -> None:
        """``helpers``: ``"goals"`` tracks each goal of a composed task as a task of its own;
        ``"all"`` tracks every train task the environment registers too (more donors, more
        diverse elites; each helper gets a quarter of a task's mutants). A benchmark suite's
        test task is never searched for: as a task it is a :class:`~minions.ConfigError`, as a
        goal helper it is left out. ``initial_trees``: XML trees
        added to the sampled initial population (e.g. :func:`.compose.candidates`, so the search
        starts from the readable trees and mutates them); an invalid one is a ConfigError.
        ``specs``: the tasks are a task-adaptive run's specs (``minions train adapt``), which
        may be a suite's test tasks; searched on training seeds only, as the run samples for
        them, and never a dataset's rows."""
        if not tasks:
            raise ConfigError("search needs at least one task")
        if helpers not in ("goals", "all"):
            raise ConfigError(f"helpers must be goals or all, got {helpers!r}")
        self.config = config or SearchConfig()
        self.tasks = [T.get_task(t, env) for t in tasks]
        if not specs:
            T.refuse_test(self.tasks, env, what="dataset search")
        names = [t.name for t in self.tasks]
        extra: list[Any] = []
        for task in self.tasks:  # each goal of a composed task, as a task of its own
            for sub_name in T.subtasks(task, env):
                sub = T.get_task(sub_name, env)
                if sub.name in names or sub.name in [h.name for h in extra]:
                    continue
                if not T.is_test(sub, env):  # never evolved, not even as a donor
                    extra.append(sub)
        if helpers == "all":
            known = set(names) | {h.name for h in extra}
            extra += [t for t in T.train_tasks(env) if t.name not in known]
        self.all_tasks = self.tasks + extra
        self.agent, self.grammar, self.primitives = resolve(agent, grammar, env)
        self.agent_arg = agent
        self.grammar_arg = grammar
        self.env = env
        self.seed = seed
        self.progress = progress
        self.sampling = sampling or GenotypeParams(max_nodes=self.config.max_nodes)
        self.mutator = Mutator(self.grammar, self.primitives)
        self.initial_trees: list[Node] = []
        for xml in initial_trees:
            node = parse_xml(xml)
            if not self.mutator.valid(node):
                raise ConfigError(f"initial tree is not valid for this agent and grammar: {xml}")
            self.initial_trees.append(node)
        self.sims = Simulations(
            env=env,
            steps=self.config.steps,
            agent=agent,
            grammar=grammar,
            workers=self.config.workers,
            executor=self.config.executor,
            cache=cache,
        )
        self.elites: dict[str, list[_Entry]] = {t.name: [] for t in self.all_tasks}
        self.seen: set[str] = set()
        self.evaluated = 0
        self._bar: Any = None

    # -- the loop -----------------------------------------------------------------------------

    def _score(self, xmls: Sequence[str], nodes: Sequence[Node]) -> None:
        runs = self.sims.run(xmls, self.config.seeds)
        self.evaluated += len(xmls)
        for xml, node, metrics in zip(xmls, nodes, runs, strict=True):
            if metrics is None:
                continue
            for task in self.all_tasks:
                sig = tuple(round(T.score(task, m), 6) for m in metrics)
                self._admit(task.name, _Entry(xml, node, sum(sig) / len(sig), sig))

    def _admit(self, name: str, entry: _Entry) -> None:
        elite = self.elites[name]
        for i, other in enumerate(elite):
            if other.signature == entry.signature:
                if (entry.node.size, entry.xml) < (other.node.size, other.xml):
                    elite[i] = entry
                    elite.sort(key=_rank)
                return
        if len(elite) >= self.config.elite and _rank(entry) >= _rank(elite[-1]):
            return
        elite.append(entry)
        elite.sort(key=_rank)
        del elite[self.config.elite :]

    def _blocks(self, rng: np.random.Generator, n: int) -> list[Any]:
        """Small sampled trees: their subtrees are the building blocks insertions use."""
        try:
            return sample_trees(
                n,
                seed=int(rng.integers(2**31)),
                grammar=self.grammar,
                params=GenotypeParams(max_nodes=6, max_attempts=400),
                primitives=self.primitives,
            )
        except ConfigError:  # a grammar whose trees are never that small
            return []

    def _new(self, nodes: Sequence[Node]) -> tuple[list[str], list[Node]]:
        xmls, out = [], []
        for node in nodes:
            xml = to_xml(node, pretty=False)
            if xml not in self.seen:
                self.seen.add(xml)
                xmls.append(xml)
                out.append(node)
        return xmls, out

    def run(self, on_generation: Callable[[int, SearchResult], None] | None = None) -> SearchResult:
        cfg = self.config
        start = time.perf_counter()
        rng = np.random.default_rng(self.seed)
        samples = sample_trees(
            cfg.initial,
            seed=self.seed,
            grammar=self.grammar,
            params=self.sampling,
            primitives=self.primitives,
        )
        xmls, nodes = self._new([*self.initial_trees, *(s.tree for s in samples)])
        bar = _bar(cfg.generations + 1 + cfg.prune_rounds + 2, self.progress)
        self._bar = bar
        history: dict[str, list[float]] = {t.name: [] for t in self.tasks}
        try:
            self._score(xmls, nodes)
            self._tick(bar, history, start)
            for _gen in range(cfg.generations):
                donors = [e.node for elite in self.elites.values() for e in elite[:3]]
                donors += [s.tree for s in self._blocks(rng, 16)]
                children: list[Node] = []
                for task in self.all_tasks:
                    elite = self.elites[task.name]
                    if not elite:
                        continue
                    share = cfg.children if task in self.tasks else max(4, cfg.children // 4)
                    for _ in range(share):
                        parent = _tournament(elite, rng)
                        child = self.mutator.mutate(
                            parent.node, rng, donors, max_nodes=cfg.max_nodes
                        )
                        if child is not None:
                            children.append(child)
                xmls, nodes = self._new(children)
                self._score(xmls, nodes)
                self._tick(bar, history, start)
            found = self._finish_all()
        finally:
            bar.close()
            self.sims.close()
        return SearchResult(
            found, self.evaluated, self.sims.simulated, time.perf_counter() - start, history
        )

    def _tick(self, bar: Any, history: dict[str, list[float]], start: float) -> None:
        best = {
            name: (self.elites[name][0].score if self.elites[name] else 0.0) for name in history
        }
        for name, value in best.items():
            history[name].append(value)
        worst = min(best.items(), key=lambda kv: kv[1])
        rate = self.sims.simulated / max(1e-9, time.perf_counter() - start)
        bar.set_postfix_str(
            f"trees {self.evaluated} sims/s {rate:.0f} mean best {np.mean(list(best.values())):.3f}"
            f" lowest {worst[0]}={worst[1]:.3f}",
            refresh=False,
        )
        bar.update(1)

    # -- the end --------------------------------------------------------------------------------

    def _variants(self, node: Node) -> list[Node]:
        out = []
        for p, sub in paths(node):
            if len(sub.children) >= 2:
                for i in range(len(sub.children)):
                    v = replace(node, (*p, i), None)
                    if self.mutator.valid(v):
                        out.append(v)
        return out

    def _finish_all(self) -> dict[str, list[Found]]:
        """Prune each task's best candidates (all tasks in one batch a round), then simulate
        them on the final seeds (one batch) and keep the best ``keep`` distinct per task."""
        cfg = self.config
        current = {t.name: list(self.elites[t.name][: cfg.keep + 1]) for t in self.tasks}
        by_name = {t.name: t for t in self.tasks}
        bar = self._bar
        for round_ in range(cfg.prune_rounds):
            bar.set_description_str(f"prune {round_ + 1}/{cfg.prune_rounds}", refresh=False)
            bar.update(1)
            jobs: list[tuple[str, int, Node]] = []
            for name, entries in current.items():
                for k, entry in enumerate(entries):
                    jobs += [(name, k, v) for v in self._variants(entry.node)]
            if not jobs:
                break
            xmls = [to_xml(v, pretty=False) for _, _, v in jobs]
            runs = self.sims.run(xmls, cfg.seeds)
            changed = False
            best = {name: list(entries) for name, entries in current.items()}
            for (name, k, node), xml, metrics in zip(jobs, xmls, runs, strict=True):
                if metrics is None:
                    continue
                sig = tuple(round(T.score(by_name[name], m), 6) for m in metrics)
                cand = _Entry(xml, node, sum(sig) / len(sig), sig)
                if cand.score >= current[name][k].score and _rank(cand) < _rank(best[name][k]):
                    best[name][k] = cand
                    changed = True
            current = best
            if not changed:
                break
        # the whole elite (pruned where pruning helped) on the selection seeds, then keep the
        # best ``keep`` by their mean over search and selection seeds, then size
        pool: dict[str, dict[str, _Entry]] = {}
        for name, entries in current.items():
            rest = self.elites[name][len(entries) :]
            pool[name] = {e.xml: e for e in [*entries, *rest]}
        xmls = sorted({x for members in pool.values() for x in members})
        bar.set_description_str(f"select ({len(xmls)} trees)", refresh=False)
        bar.update(1)
        picked = dict(zip(xmls, self.sims.run(xmls, cfg.select_seeds), strict=True))
        unique: dict[str, list[_Entry]] = {}
        for name, members in pool.items():
            ranked = []
            for entry in members.values():
                chosen = picked[entry.xml]
                if chosen is None:
                    continue
                extra = [T.score(by_name[name], m) for m in chosen]
                mean = (entry.score * len(cfg.seeds) + sum(extra)) / (len(cfg.seeds) + len(extra))
                ranked.append((-round(mean, 6), entry.node.size, entry.xml, entry))
            ranked.sort(key=lambda r: r[:3])
            unique[name] = [r[3] for r in ranked[: cfg.keep]]
        all_xmls = sorted({e.xml for entries in unique.values() for e in entries})
        bar.set_description_str(f"final seeds ({len(all_xmls)} trees)", refresh=False)
        bar.update(1)
        final = dict(zip(all_xmls, self.sims.run(all_xmls, cfg.final_seeds), strict=True))
        out: dict[str, list[Found]] = {}
        for name, entries in unique.items():
            task = by_name[name]
            found = []
            for entry in entries:
                metrics = final[entry.xml]
                if metrics is None:
                    continue
                found.append(
                    Found(
                        task=name,
                        xml=entry.xml,
                        score=round(T.mean_score(task, metrics), 6),
                        success_rate=T.success_rate(task, metrics),
                        seeds=cfg.final_seeds,
                        metrics=tuple(metrics),
                        nodes=entry.node.size,
                        search_score=entry.score,
                    )
                )
            found.sort(key=lambda f: (-f.score, f.nodes, f.xml))
            out[name] = found[: cfg.keep]
        return out


def _rank(entry: _Entry) -> tuple[float, int, str]:
    return (-entry.score, entry.node.size, entry.xml)


def _tournament(elite: Sequence[_Entry], rng: np.random.Generator) -> _Entry:
    i, j = rng.integers(len(elite), size=2)
    return elite[min(int(i), int(j))]


def _bar(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    class Bar(tqdm):  # type: ignore[misc,type-arg]
        monitor_interval = 0  # no monitor thread (it would make the process pool spawn)

    return Bar(total=total, disable=not enabled, desc="search", unit="gen")


def reference_scores(
    task: Any, seeds: Sequence[int], *, steps: int = 500, env: str = "Foraging-v1"
) -> float | None:
    """The mean score of the environment's first hand-written tree for ``task``
    (:meth:`sim.env.Env.reference_trees`: a yardstick in the summary, never a row), or None."""
    import sim

    t = T.get_task(task, env)
    trees = sim.registry[env].env_class().reference_trees(t)
    xml = next(iter(trees.values()), None) if trees else None
    if xml is None:
        return None
    compact = to_xml(parse_xml(xml), pretty=False)
    runs = Simulations(env=env, steps=steps).run([compact], seeds)[0]
    return None if runs is None else T.mean_score(t, runs)
