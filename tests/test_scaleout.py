"""Scale-out of the simulations: the Ray executor, on a local cluster, gives the local executors'
results (simulation batches, the dataset search, the experiment grid), and a crash stays with
its item. SFT under ``accelerate launch``: ``test_train_accelerate.py``.

Ray is imported unconditionally: CI installs it (the Makefile), so a missing Ray fails here."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
import ray

import sim
from minions.core.errors import ExecutionError
from minions.core.primitives import condition
from sim import Recipe, evaluate, register, registry
from sim.envs.foraging.env import ForagingEnv
from sim.envs.foraging.trees import CLEAN, FIND, MAINTAIN

BAD = "<BehaviorTree><Condition>kill</Condition></BehaviorTree>"
# Ray's workers and spawned processes inherit this from the test process (set before ray.init)
PARENT = int(os.environ.setdefault("MINIONS_SCALEOUT_PARENT", str(os.getpid())))


class CrashyScaleout(ForagingEnv):
    """Foraging, except that seed 13 raises mid-run (a Python exception, contained)."""

    def advance(self) -> None:
        if self.seed == 13 and self.t == 5:
            raise RuntimeError("boom at step 5")
        super().advance()

    @classmethod
    def run_many(cls, jobs: Sequence[tuple[Any, int]], params: Any) -> list[Any]:
        out: list[Any] = []
        for tree, seed in jobs:  # alone, so that advance() above runs
            try:
                out.append(cls(**{**params, "seed": seed}).run(tree))
            except Exception as exc:
                out.append(exc)
        return out


if "CrashyScaleout-v0" not in registry:
    register("CrashyScaleout-v0", CrashyScaleout, description="test: fails for seed 13")


class KillerAgent(sim.RobotAgent):
    """A robot whose condition kills the process it runs in (a hard crash), except the tests'."""

    @condition(description="Kills the process.")
    def is_killing(self) -> bool:
        if os.getpid() == PARENT:
            raise ExecutionError("would kill the test process")
        os._exit(3)


@pytest.fixture(scope="module")
def cluster() -> Iterator[None]:
    """A local Ray cluster of two CPUs for this module (never the one at RAY_ADDRESS)."""
    started = time.perf_counter()
    ray.init(
        address="local",
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        object_store_memory=100 * 2**20,
    )
    print(f"ray.init: {time.perf_counter() - started:.1f} s")
    yield
    ray.shutdown()


def _outcomes(results: Sequence[sim.Result]) -> list[tuple[Any, ...]]:
    # an unknown environment's message lists the environments its process knows: a worker
    # knows those it imported, not the ones this process registered at run time
    return [(r.recipe, r.metrics, r.error and r.error.split("; registered")[0]) for r in results]


@pytest.fixture
def ray_batches(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Chunks per batch that went to Ray (so a test knows its work did not run locally)."""
    import sim.batch

    sent: list[int] = []
    real = sim.batch._evaluate_ray

    def counted(chunks: list[Any], collect: Any, fail: Any) -> None:
        sent.append(len(chunks))
        real(chunks, collect, fail)

    monkeypatch.setattr(sim.batch, "_evaluate_ray", counted)
    return sent


def _same(a: Sequence[sim.Result], b: Sequence[sim.Result]) -> None:
    assert _outcomes(a) == _outcomes(b)


# ----- Ray: the same results as the local executors --------------------------------------------


def test_ray_evaluates_a_batch_as_the_local_executors(cluster: None) -> None:
    trees = [FIND, CLEAN, MAINTAIN, MAINTAIN.replace("state_random_walk", "state_seek_base_area")]
    recipes = [Recipe(t, seed=s, params={"steps": 100}) for t in trees for s in range(8)]
    recipes += [Recipe(FIND, seed=s, params={"steps": 60, "agents": 4}) for s in range(4)]
    serial = evaluate(recipes, executor="serial", progress=False)
    assert all(r.ok for r in serial) and len(serial) == 36
    _same(evaluate(recipes, executor="ray", workers=2, progress=False), serial)
    _same(evaluate(recipes, executor="process", workers=2, progress=False), serial)


def test_ray_keeps_each_failure_with_its_item(cluster: None) -> None:
    """A bad tree, a tree the parser refuses, a simulation that raises, an unknown env."""
    recipes = [Recipe(MAINTAIN, seed=s, params={"steps": 80}) for s in range(4)]
    recipes.insert(1, Recipe(BAD, params={"steps": 80}))
    recipes.insert(3, Recipe("<BehaviorTree><Sel", params={"steps": 80}))
    recipes += [
        Recipe(FIND, env="CrashyScaleout-v0", seed=s, params={"steps": 40}) for s in (13, 12)
    ]
    recipes.append(Recipe(FIND, env="Nope-v0"))
    serial = evaluate(recipes, executor="serial", progress=False, chunk_size=3)
    got = evaluate(recipes, executor="ray", workers=2, progress=False, chunk_size=3)
    _same(got, serial)
    assert [i for i, r in enumerate(got) if not r.ok] == [1, 3, 6, 8]
    assert "boom at step 5" in (got[6].error or "")


def test_ray_loses_only_the_simulations_of_a_dead_worker(cluster: None) -> None:
    """A hard crash kills the worker with its whole chunk; the chunk's other simulations run
    again one per task, so only the killer's simulations fail (as the process pool does)."""
    killing = MAINTAIN.replace("is_agent_in_waste_area", "is_killing")
    params = {"steps": 80, "agent": f"{__name__}:KillerAgent"}
    recipes = [Recipe(t, seed=s, params=params) for s in range(3) for t in (MAINTAIN, killing)]
    got = evaluate(recipes, executor="ray", workers=2, progress=False, chunk_size=2)
    healthy = [r for r in recipes if r.xml == MAINTAIN]
    _same(
        [r for r in got if r.recipe.xml == MAINTAIN],
        evaluate(healthy, executor="serial", progress=False),
    )
    dead = [r for r in got if r.recipe.xml == killing]
    assert len(dead) == 3 and all("WorkerCrashedError" in (r.error or "") for r in dead), [
        r.error for r in dead
    ]


def test_ray_dataset_search_finds_what_the_local_one_finds(
    cluster: None, ray_batches: list[int]
) -> None:
    from dataclasses import replace

    from trainers.datasets.search import Search, SearchConfig

    config = SearchConfig(
        steps=100,
        seeds=(0,),
        select_seeds=(1,),
        final_seeds=(2, 3),
        initial=24,
        generations=2,
        children=8,
        elite=4,
        keep=2,
        prune_rounds=1,
        workers=2,  # a given worker count: score_trees runs every batch on the executor
        executor="serial",
    )
    runs = {}
    for executor in ("serial", "ray"):
        search = Search(["find"], config=replace(config, executor=executor), progress=False)
        runs[executor] = search.run()
        assert bool(ray_batches) is (executor == "ray")
    local, far = runs["serial"], runs["ray"]
    assert far.found == local.found and local.found["find"]
    assert (far.evaluated, far.simulations, far.history) == (
        local.evaluated,
        local.simulations,
        local.history,
    )


@pytest.mark.slow
def test_ray_experiment_grid_writes_the_local_trials(
    cluster: None, ray_batches: list[int], tmp_path: Path
) -> None:
    from trainers.experiment import ExperimentConfig, load_trials, run_experiment

    timing = ("gen_seconds", "sim_seconds", "time")
    trials = {}
    for executor in ("serial", "ray"):
        config = ExperimentConfig(
            out=tmp_path / executor,
            models=("smollm2-135m",),
            conditions=("constrained",),
            tasks=("find", "clean"),
            styles=("layman",),
            shots=(0,),
            seeds=3,
            steps=100,
            max_tokens=160,
            workers=2,
            executor=executor,
            progress=False,
        )
        assert run_experiment(config).ran == 2
        assert bool(ray_batches) is (executor == "ray")
        rows = load_trials(config.out)
        trials[executor] = [{k: v for k, v in r.items() if k not in timing} for r in rows]
    assert trials["ray"] == trials["serial"]
    assert all(r["valid"] and len(r["metrics"]) == 3 for r in trials["ray"])


def test_executor_names_are_checked(tmp_path: Path) -> None:
    from minions import ConfigError
    from trainers.datasets.search import SearchConfig
    from trainers.experiment import ExperimentConfig

    with pytest.raises(ConfigError, match="executor must be process, serial or ray, got 'dask'"):
        SearchConfig(executor="dask")
    with pytest.raises(ConfigError, match="executor must be process, serial or ray"):
        ExperimentConfig(out=tmp_path, executor="threads")
