"""Batch evaluation: many (tree, seed) pairs, in parallel, each failure its own.

Work travels as small :class:`Recipe` values (environment id, params, seed, XML), never as
pickled worlds. Recipes with the same environment and params are grouped, cut into chunks, and
each chunk runs in one task through the environment's ``run_many`` (Foraging runs a whole chunk
as one vectorised world). A simulation that raises gives a :class:`Result` with ``error`` set;
the others go on.

Executors: ``"process"`` (a local process pool, the default), ``"serial"`` (this process) and
``"ray"`` (optional: ``pip install 'minions[ray]'``), with the same call.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any, Literal

from minions.core.errors import ConfigError, MissingDependency

from .env import EnvSpec, registry

ExecutorName = Literal["process", "serial", "ray"]
EXECUTORS: tuple[ExecutorName, ...] = ("process", "serial", "ray")


def check_executor(name: str) -> ExecutorName:
    """``name`` as an executor (for configs that pass one through); any other name is a
    :class:`~minions.ConfigError` that lists the three."""
    for known in EXECUTORS:
        if name == known:
            return known
    raise ConfigError(f"executor must be process, serial or ray, got {name!r}")


@dataclass(frozen=True)
class Recipe:
    """One simulation to run: the tree's XML, the environment, its params and the seed."""

    xml: str
    env: str = "Foraging-v1"
    seed: int = 0
    params: Mapping[str, Any] = field(default_factory=dict)
    tag: Any = None
    """Anything the caller wants back with the result (an id, a task name)."""

    def __post_init__(self) -> None:
        if not isinstance(self.xml, str):
            raise ConfigError("a recipe's xml must be a string")
        object.__setattr__(self, "params", dict(self.params))

    @classmethod
    def coerce(cls, item: Recipe | Mapping[str, Any]) -> Recipe:
        if isinstance(item, Recipe):
            return item
        if isinstance(item, Mapping):
            known = {"xml", "env", "seed", "params", "tag"}
            extra = {k: v for k, v in item.items() if k not in known}
            base = {k: v for k, v in item.items() if k in known}
            base["params"] = {**dict(base.get("params", {})), **extra}
            return cls(**base)
        raise ConfigError(f"a recipe must be a Recipe or a dict, got {type(item).__name__}")


@dataclass
class Result:
    """The outcome of one recipe: metrics, or the error that stopped it."""

    recipe: Recipe
    metrics: dict[str, Any] | None = None
    error: str | None = None
    seconds: float = 0.0
    """wall time of the item's share of its chunk"""
    cpu_seconds: float = 0.0
    """CPU time of the item's share of its chunk (in the process that ran it)"""

    @property
    def ok(self) -> bool:
        return self.error is None


_Job = tuple[int, str, int]
_Out = tuple[int, dict[str, Any] | None, str | None, float, float]


def run_chunk(
    env_id: str, params: Mapping[str, Any], jobs: Sequence[_Job], spec: EnvSpec | None = None
) -> list[_Out]:
    """Run one chunk of jobs ``(index, xml, seed)`` of one environment; never raises.

    ``spec`` registers the environment in a worker that does not know it (a spawned process
    does not see environments registered at run time).
    """
    start = time.perf_counter()
    cpu_start = time.process_time()
    try:
        if spec is not None and env_id not in registry:
            registry.register(spec)
        spec = registry[env_id]
        cls = spec.env_class()
        merged = {**spec.kwargs, **params}
        outcomes = cls.run_many([(xml, seed) for _, xml, seed in jobs], merged)
    except Exception as exc:
        message = f"{type(exc).__name__}: {exc}"
        return [(index, None, message, 0.0, 0.0) for index, _, _ in jobs]
    each = (time.perf_counter() - start) / max(1, len(jobs))
    each_cpu = (time.process_time() - cpu_start) / max(1, len(jobs))
    out: list[_Out] = []
    for (index, _, _), outcome in zip(jobs, outcomes, strict=True):
        if isinstance(outcome, BaseException):
            out.append((index, None, f"{type(outcome).__name__}: {outcome}", each, each_cpu))
        else:
            outcome["env"] = env_id
            out.append((index, outcome, None, each, each_cpu))
    return out


def _chunks(
    recipes: Sequence[Recipe], size: int
) -> Iterator[tuple[str, dict[str, Any], list[_Job]]]:
    groups: dict[tuple[str, str], list[int]] = {}
    for index, recipe in enumerate(recipes):
        key = (recipe.env, repr(sorted(recipe.params.items())))
        groups.setdefault(key, []).append(index)
    for indices in groups.values():
        first = recipes[indices[0]]
        for lo in range(0, len(indices), size):
            part = indices[lo : lo + size]
            yield (
                first.env,
                dict(first.params),
                [(i, recipes[i].xml, recipes[i].seed) for i in part],
            )


def _bar_class() -> Any:
    from tqdm import tqdm

    class Bar(tqdm):  # type: ignore[misc,type-arg]
        monitor_interval = 0

    return Bar


def _portable(env_id: str) -> EnvSpec | None:
    spec = registry.get(env_id)
    return None if spec is None else spec.portable()


def _context() -> Any:
    # fork is fast, but forking a process that runs threads (a server, torch) can deadlock
    single = threading.active_count() == 1
    method = "fork" if sys.platform.startswith("linux") and single else "spawn"
    return multiprocessing.get_context(method)


def evaluate(
    recipes: Iterable[Recipe | Mapping[str, Any]],
    *,
    workers: int | None = None,
    executor: ExecutorName = "process",
    progress: bool = True,
    chunk_size: int | None = None,
    mp_context: Any = None,
) -> list[Result]:
    """Run every recipe; results come back in the recipes' order.

    ``workers`` defaults to the CPU count; ``chunk_size`` (simulations per task) defaults to
    an even split into about four tasks per worker, at most 64. ``mp_context`` picks the
    process start method: by default fork on Linux when this process runs no other thread
    (fast), spawn otherwise; either way each task carries its environment's spec, so
    environments registered at run time work when their class is importable.
    """
    items = [Recipe.coerce(r) for r in recipes]
    results = [Result(recipe) for recipe in items]
    if not items:
        return results
    n_workers = max(1, workers or os.cpu_count() or 1)
    size = chunk_size or max(1, min(64, math.ceil(len(items) / (4 * n_workers))))
    chunks = list(_chunks(items, size))
    bars: list[Any] = []

    def progress_bar() -> Any:
        # made after the pool forked its workers; never starts tqdm's monitor thread (a
        # thread alive in this process would make later pools spawn instead of fork)
        if not bars:
            bars.append(
                _bar_class()(total=len(items), disable=not progress, desc="simulate", unit="sim")
            )
        return bars[0]

    def collect(outs: list[_Out]) -> None:
        for index, metrics, error, seconds, cpu in outs:
            results[index].metrics = metrics
            results[index].error = error
            results[index].seconds = seconds
            results[index].cpu_seconds = cpu
        progress_bar().update(len(outs))

    def fail(jobs: list[_Job], exc: BaseException) -> None:
        collect([(i, None, f"{type(exc).__name__}: {exc}", 0.0, 0.0) for i, _, _ in jobs])

    try:
        if executor == "serial" or (executor == "process" and n_workers == 1):
            progress_bar()
            for env_id, params, jobs in chunks:
                collect(run_chunk(env_id, params, jobs))
        elif executor == "process":
            with ProcessPoolExecutor(
                max_workers=min(n_workers, len(chunks)), mp_context=mp_context or _context()
            ) as pool:
                futures: dict[Future[list[_Out]], list[_Job]] = {
                    pool.submit(run_chunk, env_id, params, jobs, _portable(env_id)): jobs
                    for env_id, params, jobs in chunks
                }
                progress_bar()
                try:
                    for future in as_completed(futures):
                        try:
                            collect(future.result())
                        except Exception as exc:  # a worker died: its chunk fails, not the rest
                            fail(futures[future], exc)
                except BaseException:  # Ctrl-C or SIGTERM: no chunk starts after this one
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
        elif executor == "ray":
            progress_bar()
            _evaluate_ray(chunks, collect, fail)
        else:
            check_executor(executor)
    finally:
        for bar in bars:
            bar.close()
    return results


def _evaluate_ray(
    chunks: list[tuple[str, dict[str, Any], list[_Job]]], collect: Any, fail: Any
) -> None:
    """Each chunk one Ray task, on the cluster ``ray.init`` finds (``RAY_ADDRESS``, else a
    local one). A task whose worker died (a hard crash: no Python exception to contain) is
    not retried as it is: its simulations run again one per task, so only the killer fails."""
    try:
        import ray
    except ImportError:
        raise MissingDependency("ray", "ray") from None
    if not ray.is_initialized():
        ray.init(ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(max_retries=0)(run_chunk)
    specs = {env_id: _portable(env_id) for env_id, _, _ in chunks}
    refs: dict[Any, tuple[str, dict[str, Any], list[_Job]]] = {}

    def submit(env_id: str, params: dict[str, Any], jobs: list[_Job]) -> None:
        refs[remote.remote(env_id, params, jobs, specs[env_id])] = (env_id, params, jobs)

    for chunk in chunks:
        submit(*chunk)
    while refs:
        ready, _ = ray.wait(list(refs), num_returns=1)
        for ref in ready:
            env_id, params, jobs = refs.pop(ref)
            try:
                collect(ray.get(ref))
            except Exception as exc:
                if len(jobs) == 1:
                    fail(jobs, exc)
                else:  # alone, so that a crash takes only its own simulation
                    for job in jobs:
                        submit(env_id, params, [job])
