"""Batch evaluation: order kept, one failure does not lose the others, executors agree."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import pytest

from minions.core.errors import MissingDependency
from sim import Recipe, evaluate, make, register, registry
from sim.envs.foraging.env import ForagingEnv
from sim.envs.foraging.trees import FIND, MAINTAIN


class Crashy(ForagingEnv):
    """Foraging, except that seed 13 blows up mid-run (batched or alone)."""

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


if "CrashySim-v0" not in registry:
    register("CrashySim-v0", Crashy, description="test: fails for seed 13")

BAD = "<BehaviorTree><Condition>kill</Condition></BehaviorTree>"


def recipes() -> list[Recipe]:
    items = [Recipe(MAINTAIN, seed=s, params={"steps": 150}) for s in range(6)]
    items.insert(2, Recipe(BAD, params={"steps": 150}))
    items.insert(4, Recipe("<BehaviorTree><Sel", params={"steps": 150}))
    items.append(Recipe(FIND, env="CrashySim-v0", seed=13, params={"steps": 50}))
    items.append(Recipe(FIND, env="CrashySim-v0", seed=12, params={"steps": 50}))
    items.append(Recipe(FIND, env="Nope-v0"))
    return items


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_failures_stay_with_their_item(executor: str) -> None:
    items = recipes()
    results = evaluate(
        items,
        executor=executor,
        workers=2,
        progress=False,  # type: ignore[arg-type]
        chunk_size=3,
    )
    assert [r.recipe for r in results] == items
    errors = {i: r.error for i, r in enumerate(results) if not r.ok}
    assert set(errors) == {2, 4, 8, 10}
    assert "has no Condition 'kill'" in (errors[2] or "")
    assert (errors[4] or "").startswith("TreeParseError")
    assert "boom at step 5" in (errors[8] or "")
    assert "unknown environment 'Nope-v0'" in (errors[10] or "")
    ok = [r for r in results if r.ok]
    assert len(ok) == 7 and all(r.metrics and r.seconds >= 0 for r in ok)
    alone = make("Foraging-v1", steps=150, seed=5).run(MAINTAIN)
    assert results[7].metrics == alone


def test_recipes_from_dicts_and_progress(capsys: pytest.CaptureFixture[str]) -> None:
    results = evaluate(
        [
            {"xml": FIND, "seed": 1, "steps": 60, "tag": "a"},
            {"xml": FIND, "seed": 1, "params": {"steps": 60}},
        ],
        executor="serial",
        progress=True,
    )
    assert results[0].recipe.params == {"steps": 60} and results[0].recipe.tag == "a"
    assert results[0].metrics == results[1].metrics
    assert "simulate" in capsys.readouterr().err
    assert evaluate([], progress=False) == []


def test_ray_executor_needs_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed (CI installs it)
    with pytest.raises(MissingDependency, match=r"pip install 'minions\[ray\]'"):
        evaluate([Recipe(FIND)], executor="ray", progress=False)


def test_spawned_workers_learn_runtime_envs() -> None:
    import multiprocessing

    items = [Recipe(FIND, env="CrashySim-v0", seed=s, params={"steps": 30}) for s in (12, 13)]
    results = evaluate(
        items,
        workers=2,
        progress=False,
        chunk_size=1,
        mp_context=multiprocessing.get_context("spawn"),
    )
    assert results[0].ok and results[0].metrics == make("CrashySim-v0", steps=30, seed=12).run(
        FIND
    ) | {"env": "CrashySim-v0"}
    assert "boom" in (results[1].error or "")


def test_no_thread_is_left_behind() -> None:
    """A thread left in this process would make the next pool spawn instead of fork."""
    import threading

    before = threading.active_count()
    evaluate([Recipe(FIND, params={"steps": 10})] * 2, workers=2, progress=True)
    assert threading.active_count() == before
