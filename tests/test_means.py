"""One rule for every mean: a failed simulation seed counts 0, nothing leaves a denominator.

``trainers.experiment.stats`` (per-trial values), ``trainers.experiment.tables`` (the paper's
tables) and ``trainers.evaluate`` (the trained-model evaluation) all average through
``stats.mean_over``; these tests pin the rule and that the three give the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import pytest

from trainers import evaluate
from trainers.data import Row
from trainers.experiment import stats, tables

NAMES = ["scrap_parts_picked_up", "scrap_parts_in_waste"]
OK = {"scrap_parts_picked_up": 2, "scrap_parts_in_waste": 1}


def _trial(metrics: list[Any], scores: list[float | None], trial: int = 0) -> dict[str, Any]:
    return {
        "model": "m",
        "condition": "constrained",
        "task": "clean",
        "task_metrics": NAMES,
        "style": "layman",
        "shots": 0,
        "trial": trial,
        "prompt": "clean up",
        "valid": True,
        "syntax_valid": True,
        "hallucinated": False,
        "seeds": list(range(len(metrics))),
        "metrics": metrics,
        "scores": scores,
    }


def test_mean_over_counts_a_missing_value_as_zero() -> None:
    assert stats.mean_over([]) == 0.0
    assert stats.mean_over([None, 1.0]) == 0.5
    assert stats.mean_over([True, False, None, 1]) == 0.5
    assert stats.failed(None) and stats.failed({"error": "boom"}) and stats.failed("crash")
    assert not stats.failed({}) and not stats.failed(OK)


@pytest.mark.parametrize("bad", [{"error": "boom"}, None, "crash"])
def test_a_failed_seed_counts_zero_on_every_measure(bad: Any) -> None:
    row = _trial([OK, bad], [0.8, None])
    assert stats.success(row) == 0.5
    assert stats.metric_share(row, "scrap_parts_in_waste") == 0.5
    assert stats.score(row) == pytest.approx((0.8 + 0) / 2)
    # a score written for a failed seed does not count either
    assert stats.score(_trial([OK, bad], [0.8, 0.6])) == pytest.approx(0.4)


def test_a_trial_whose_seeds_all_failed_scores_zero_not_none() -> None:
    row = _trial([{"error": "a"}, None], [None, None])
    assert stats.success(row) == 0.0
    assert stats.metric_share(row, "scrap_parts_picked_up") == 0.0
    assert stats.score(row) == 0.0
    # a seed the row lists but has no entry for is missing: 0 too
    short = {**_trial([OK], [1.0]), "seeds": [0, 1]}
    assert stats.success(short) == 0.5 and stats.score(short) == 0.5
    assert stats.success({**row, "metrics": [], "scores": []}) == 0.0


def test_tables_keep_failed_seeds_and_failed_trials_in_the_denominator() -> None:
    half = _trial([OK, {"error": "boom"}], [0.8, None], trial=0)  # success 0.5, score 0.4
    none = _trial([None, {"error": "boom"}], [None, None], trial=1)  # success 0, score 0
    built = {t.name: t for t in tables.build_tables([half, none])}
    (ours,) = [r for r in built["task_metrics"].records if r["source"] == "ours"]
    assert ours["trials"] == 2
    assert ours["success"] == pytest.approx(0.25)
    assert ours["score"] == pytest.approx(0.2)
    assert ours["scrap_parts_in_waste"] == pytest.approx(0.25)
    (perf,) = [r for r in built["mean_performance"].records if r["source"] == "ours"]
    assert perf["success"] == pytest.approx(0.25) and perf["score"] == pytest.approx(0.2)
    assert perf["performance"] == pytest.approx(0.25)
    estimate = stats.bootstrap_mean([stats.success(r) for r in (half, none)])
    assert estimate.n == 2 and estimate.mean == pytest.approx(0.25)


@dataclass
class _Gen:
    valid: bool = True
    xml: str = "<BehaviorTree/>"
    tokens_generated: int = 1
    seconds: float = 0.0


class _Generator:
    def generate(self, prompt: str, *, style: str, shots: int) -> _Gen:
        return _Gen(xml=f"<BehaviorTree>{prompt}</BehaviorTree>")


def _spy(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the calls of ``stats.mean_over`` (seen by every caller that looks it up)."""
    calls: list[int] = []
    real = stats.mean_over

    def counted(values: Any) -> float:
        calls.append(1)
        return real(values)

    monkeypatch.setattr(stats, "mean_over", counted)
    return calls


def _runs(n: int) -> Callable[..., list[list[Any]]]:
    every = {
        "good_parts_picked_up": 1,
        "good_parts_in_storage": 1,
        "scrap_parts_picked_up": 1,
        "scrap_parts_in_waste": 1,
    }

    def simulate_all(
        trees: Sequence[str | None], seeds: Sequence[int], steps: int, env: str = "Foraging-v1"
    ) -> Any:
        assert len(seeds) == n
        return [[every, {"error": "boom"}, None][:n] for _ in trees]

    return simulate_all


def test_evaluate_and_tables_average_with_the_same_function(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(evaluate, "_generator", lambda *a, **k: _Generator())
    monkeypatch.setattr(evaluate, "simulate_all", _runs(3))
    calls = _spy(monkeypatch)
    result = evaluate.evaluate_paper("fake", shots=(0,), seeds=(0, 1, 2), progress=False)
    assert calls, "evaluate_paper does not average through stats.mean_over"
    # one seed of three ran and succeeded: 1/3 per trial, as the tables count it
    assert result["success"] == pytest.approx(1 / 3, abs=1e-4)
    trials = []
    for i, r in enumerate(result["rows"]):
        keys = evaluate.paper_prompts()["tasks"][r["task"]]["success"]
        metrics = [{k: 1 for k in keys}, {"error": "boom"}, None]
        row = {**_trial(metrics, [1.0, None, None], trial=i), "task": r["task"]}
        row["task_metrics"] = keys
        assert stats.success(row) == pytest.approx(r["success"])
        trials.append(row)
    calls.clear()
    built = {t.name: t for t in tables.build_tables(trials)}
    assert calls, "the tables do not average through stats.mean_over"
    (perf,) = [r for r in built["mean_performance"].records if r["source"] == "ours"]
    assert perf["success"] == pytest.approx(result["success"], abs=1e-4)
    by_task = {
        r["task"]: r["success"] for r in built["task_metrics"].records if r["source"] == "ours"
    }
    assert by_task == pytest.approx(result["by_task"], abs=1e-4)


def test_evaluate_rows_counts_failed_seeds_as_zero(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(evaluate, "simulate_all", _runs(2))
    monkeypatch.setattr(evaluate, "task_scorer", lambda env: lambda task, m: (True, 0.6))
    calls = _spy(monkeypatch)
    rows = [Row(prompt="clean up", tree="<BehaviorTree/>", task="clean")]
    result = evaluate.evaluate_rows(
        "fake", rows, seeds=(0, 1), generator=_Generator(), progress=False
    )
    assert calls
    assert result["rows"][0]["success"] == 0.5
    assert result["rows"][0]["score"] == pytest.approx(0.3)
    assert result["success"] == 0.5 and result["score"] == pytest.approx(0.3)
