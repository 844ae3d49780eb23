"""``minions experiment``: early failures, the JSONL store, tables against an independent count,
and a small grid end to end with the embedded model (resumed without new work)."""

from __future__ import annotations

import csv
import json
import random
from pathlib import Path
from typing import Any

import pytest

from minions import ConfigError
from minions.cli import main
from trainers.experiment import ExperimentConfig, load_trials, make_report, plan, run_experiment
from trainers.experiment.stats import bootstrap_mean
from trainers.experiment.store import TrialLog

PAPER_TASKS = {
    "find": ["good_parts_picked_up"],
    "clean": ["scrap_parts_picked_up", "scrap_parts_in_waste"],
    "maintain": [
        "good_parts_picked_up",
        "good_parts_in_storage",
        "scrap_parts_picked_up",
        "scrap_parts_in_waste",
    ],
}


def _prompt_file(tmp_path: Path, data: Any, raw: str | None = None) -> str:
    path = tmp_path / "prompts.json"
    path.write_text(raw if raw is not None else json.dumps(data), encoding="utf-8")
    return str(path)


GOOD = {"find": {"success": ["good_parts_picked_up"], "prompts": {"layman": "Find a part."}}}


@pytest.mark.parametrize(
    ("data", "raw", "match"),
    [
        (None, "{not json", "is not JSON: line 1"),
        ({"prompts": {}}, None, "needs a non-empty 'tasks' object"),
        ({"tasks": {"find": {"prompts": {"layman": "x"}}}}, None, "'success' must be"),
        (
            {"tasks": {"find": {"success": ["good_parts_picked_up"], "prompts": {"posh": "x"}}}},
            None,
            "unknown style 'posh'",
        ),
        (
            {"tasks": {"find": {"success": ["good_parts_picked_upp"], "prompts": {"layman": "x"}}}},
            None,
            "names metrics \\['good_parts_picked_upp'\\] that Foraging-v1 does not report",
        ),
        (
            {"tasks": {"find": {"success": ["good_parts_picked_up"], "prompts": {"layman": ""}}}},
            None,
            "the layman prompt must be non-empty",
        ),
    ],
)
def test_bad_prompt_file_fails_before_any_work(
    tmp_path: Path, data: Any, raw: str | None, match: str
) -> None:
    config = ExperimentConfig(
        out=tmp_path / "run", prompts=_prompt_file(tmp_path, data, raw), styles="layman"
    )
    with pytest.raises(ConfigError, match=match):
        run_experiment(config)
    assert not (tmp_path / "run").exists()


def test_missing_style_and_unknown_task_fail_early(tmp_path: Path) -> None:
    prompts = _prompt_file(tmp_path, {"tasks": GOOD})
    with pytest.raises(ConfigError, match="no prompt for styles \\['technical'\\]"):
        plan(ExperimentConfig(out=tmp_path / "run", prompts=prompts, styles="layman,technical"))
    with pytest.raises(ConfigError, match="tasks \\['clean'\\] are not in prompt file"):
        plan(
            ExperimentConfig(out=tmp_path / "run", prompts=prompts, styles="layman", tasks="clean")
        )


def test_bad_model_or_condition_fails_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    # the good model comes first: nothing of it may run before the bad name is found
    rc = main(["experiment", "run", "-o", str(out), "--models", "smollm2-135m,no-such-model"])
    assert rc == 2
    assert "unknown model 'no-such-model'" in capsys.readouterr().err
    assert not out.exists()
    rc = main(["experiment", "run", "-o", str(out), "--models", "smollm2-135m@grammarless"])
    assert rc == 2
    assert "unknown condition 'grammarless'" in capsys.readouterr().err
    rc = main(["experiment", "run", "-o", str(out), "--conditions", "constrained,free"])
    assert rc == 2
    assert "unknown conditions ['free']" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="seeds must be an integer >= 1"):
        ExperimentConfig(out=out, seeds=0)
    assert not out.exists()


def test_model_entries_and_conditions() -> None:
    config = ExperimentConfig(out=Path("unused"), models="smollm2-135m,smollm2-135m@constrained")
    from trainers.experiment import ModelSpec

    specs = [ModelSpec.parse(m, config.conditions) for m in config.models]
    assert specs[0].conditions == ("constrained", "unconstrained")
    assert specs[1].conditions == ("constrained",)
    assert specs[0].backend == "llama"
    served = ModelSpec.parse("http://127.0.0.1:9/v1#gemma-3-12b@unconstrained", ["constrained"])
    assert (served.backend, served.base_url, served.model, served.conditions) == (
        "openai",
        "http://127.0.0.1:9/v1",
        "gemma-3-12b",
        ("unconstrained",),
    )


def test_default_is_the_worlds_own_shipped_model() -> None:
    """``--models default --env Zones-v0`` evaluates the Zones model, as ``generate --env`` runs
    it (it used to evaluate the foraging model on Zones' tasks: 0%)."""
    from minions.generation.models import ENV_ADAPTERS, SHIPPED_ADAPTER
    from trainers.experiment import ModelSpec

    zones = ModelSpec.parse("default", ["constrained"], env="Zones-v0")
    assert zones.name == "default" and zones.model == str(ENV_ADAPTERS["Zones-v0"])
    foraging = ModelSpec.parse("default", ["constrained"], env="Foraging-v1")
    assert foraging.name == "default" and foraging.model == str(ENV_ADAPTERS["Foraging-v1"])
    assert ModelSpec.parse("default", ["constrained"]).model == "default"  # no world: as named
    assert str(SHIPPED_ADAPTER) not in (zones.model, foraging.model)
    trees = ModelSpec.parse("foraging-trees", ["constrained"], env="Foraging-v1")
    assert trees.model == "foraging-trees"  # the tree-writing adapter, by name


def test_trials_file_drops_a_torn_last_line(tmp_path: Path) -> None:
    log = TrialLog(tmp_path)
    log.append([{"model": "m", "trial": 0}, {"model": "m", "trial": 1}])
    with (tmp_path / "trials.jsonl").open("a") as f:
        f.write('{"model": "m", "tri')  # a write cut off by a kill
    assert [r["trial"] for r in load_trials(tmp_path)] == [0, 1]
    log = TrialLog(tmp_path)
    log.append([{"model": "m", "trial": 2}])
    lines = (tmp_path / "trials.jsonl").read_text().splitlines()
    assert [json.loads(line)["trial"] for line in lines] == [0, 1, 2]


def test_bootstrap_is_seeded_and_brackets_the_mean() -> None:
    rng = random.Random(3)
    values = [rng.random() for _ in range(40)]
    a, b = bootstrap_mean(values), bootstrap_mean(values)
    assert a == b
    assert a.lo is not None and a.hi is not None and a.mean is not None
    assert a.lo < a.mean < a.hi
    const = bootstrap_mean([0.5] * 5)
    assert (const.mean, const.lo, const.hi) == (0.5, 0.5, 0.5)
    assert bootstrap_mean([]).mean is None


# ----- tables from JSONL, against an independent count ------------------------------------


def _synthetic_rows(n_trials: int = 2, seeds: int = 3) -> list[dict[str, Any]]:
    """Rows in the trials.jsonl format with varied outcomes, to exercise every table cell."""
    import itertools

    rng = random.Random(7)
    rows = []
    grid = itertools.product(
        ("m-small", "m-large"),
        ("constrained", "unconstrained"),
        (0, 1, 2),
        ("layman", "technical", "spoonfed"),
        PAPER_TASKS.items(),
        range(n_trials),
    )
    for model, condition, shots, style, (task, names), trial in grid:
        syntax = rng.random() < 0.8
        halluc = syntax and condition == "unconstrained" and rng.random() < 0.3
        valid = syntax and not halluc
        every = PAPER_TASKS["maintain"]
        metrics = [{k: rng.choice([0, 0, 1, 3]) for k in every} for _ in range(seeds * valid)]
        rows.append(
            {
                "model": model,
                "condition": condition,
                "task": task,
                "task_metrics": names,
                "style": style,
                "shots": shots,
                "trial": trial,
                "prompt": f"{task} {style}",
                "valid": valid,
                "syntax_valid": syntax,
                "hallucinated": halluc,
                "seeds": list(range(seeds)),
                "metrics": metrics,
                "scores": [rng.random() for _ in metrics],
            }
        )
    return rows


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _num(text: str) -> float:
    return float(text)


def test_tables_agree_with_an_independent_count(tmp_path: Path) -> None:
    rows = _synthetic_rows()
    (tmp_path / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    written = make_report(tmp_path)
    names = {p.name for p in written}
    assert {"tables.md", "validity.csv", "task_metrics.csv", "mean_performance.csv"} <= names
    assert {"summary.md", "task_metrics_by_shots.csv"} <= names

    def cell(r: dict[str, Any], metric: str) -> float:
        if not r["valid"]:
            return 0.0
        return sum(m[metric] > 0 for m in r["metrics"]) / len(r["metrics"])

    validity = {(r["model"], r["condition"]): r for r in _csv(tmp_path / "validity.csv")}
    metrics = {
        (r["task"], r["model"], r["condition"]): r
        for r in _csv(tmp_path / "task_metrics.csv")
        if r["source"] == "ours"
    }
    by_shots = {
        (r["task"], r["shots"], r["model"], r["condition"]): r
        for r in _csv(tmp_path / "task_metrics_by_shots.csv")
        if r["source"] == "ours"
    }
    perf = {(r["model"], r["condition"]): r for r in _csv(tmp_path / "mean_performance.csv")}
    for model in ("m-small", "m-large"):
        for condition in ("constrained", "unconstrained"):
            mine = [r for r in rows if r["model"] == model and r["condition"] == condition]
            v = validity[(model, condition)]
            assert _num(v["validity"]) == pytest.approx(sum(r["valid"] for r in mine) / len(mine))
            syn = [r for r in mine if r["syntax_valid"]]
            assert _num(v["hallucination"]) == pytest.approx(
                sum(r["hallucinated"] for r in syn) / len(syn)
            )
            assert _num(v["validity_lo"]) <= _num(v["validity"]) <= _num(v["validity_hi"])
            all_cells = []
            for task, task_metrics in PAPER_TASKS.items():
                of_task = [r for r in mine if r["task"] == task]
                row = metrics[(task, model, condition)]
                for metric in PAPER_TASKS["maintain"]:
                    if metric not in task_metrics:
                        assert row[metric] == ""
                        continue
                    share = sum(cell(r, metric) for r in of_task) / len(of_task)
                    all_cells.append(share)
                    assert _num(row[metric]) == pytest.approx(share, abs=1e-6)
                    at = [r for r in of_task if r["shots"] == 2]
                    assert _num(by_shots[(task, "2", model, condition)][metric]) == pytest.approx(
                        sum(cell(r, metric) for r in at) / len(at), abs=1e-6
                    )
                scores = [
                    sum(r["scores"]) / len(r["scores"]) if r["valid"] else 0.0 for r in of_task
                ]
                assert _num(row["score"]) == pytest.approx(sum(scores) / len(scores), abs=1e-6)
            p = perf[(model, condition)]
            assert _num(p["performance"]) == pytest.approx(
                sum(all_cells) / len(all_cells), abs=1e-6
            )
            assert _num(p["performance_lo"]) <= _num(p["performance"]) <= _num(p["performance_hi"])
    # the paper's numbers sit beside ours
    paper = [r for r in _csv(tmp_path / "mean_performance.csv") if r["source"] == "paper"]
    assert {(r["model"], r["condition"], r["performance"]) for r in paper} >= {
        ("Gemma 3 1B", "Method B", "0.408"),
        ("Gemma 3 12B", "Baseline", "0.309"),
    }
    md = (tmp_path / "tables.md").read_text()
    assert "| paper | Gemma 3 4B | Baseline | 27 | 59.3 | — | 6.2 |" in md


# ----- the real thing, small ---------------------------------------------------------------


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[ExperimentConfig, Any]:
    out = tmp_path_factory.mktemp("experiment")
    config = ExperimentConfig(
        out=out,
        models=("smollm2-135m",),
        conditions=("constrained", "unconstrained"),
        tasks=("find",),
        styles=("layman",),
        shots=(0,),
        seeds=1,
        steps=60,
        max_tokens=160,
        workers=1,
        progress=False,
    )
    return config, run_experiment(config)


@pytest.mark.slow
def test_small_grid_end_to_end(small_run: tuple[ExperimentConfig, Any]) -> None:
    config, result = small_run
    assert (result.cells, result.ran, result.skipped) == (2, 2, 0)
    rows = load_trials(config.out)
    assert {r["condition"] for r in rows} == {"constrained", "unconstrained"}
    for row in rows:
        for key in ("model", "task", "style", "shots", "prompt", "tree", "valid", "hallucinated"):
            assert key in row
        assert row["seeds"] == [1_000_000]  # evaluation seeds: no trainer may use them
        assert row["env"] == "Foraging-v1"
        assert len(row["exact"]) == len(row["paper_success"]) == len(row["score"]) == 1
        assert row["decoding"]["temperature"] == 0.0
        assert row["decoding"]["grammar"] is (row["condition"] == "constrained")
        assert row["prompt"] == "Find a good part and pick it up."
        assert len(row["metrics"]) == (1 if row["valid"] else 0)
    constrained = next(r for r in rows if r["condition"] == "constrained")
    assert constrained["valid"] and not constrained["hallucinated"]
    assert constrained["metrics"][0]["steps"] == 60
    make_report(config.out)
    for name in ("tables.md", "summary.md", "validity.csv", "performance.png", "metrics.png"):
        assert (config.out / name).stat().st_size > 0
    validity = {
        r["condition"]: r for r in _csv(config.out / "validity.csv") if r["source"] == "ours"
    }
    assert _num(validity["constrained"]["validity"]) == 1.0
    assert _num(validity["unconstrained"]["validity"]) == float(
        next(r for r in rows if r["condition"] == "unconstrained")["valid"]
    )


@pytest.mark.slow
def test_resume_skips_finished_cells(
    small_run: tuple[ExperimentConfig, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    config, _ = small_run
    before = (config.out / "trials.jsonl").read_bytes()
    again = run_experiment(config)
    assert (again.ran, again.skipped) == (0, 2)
    assert (config.out / "trials.jsonl").read_bytes() == before
    # other settings would mix incomparable rows in one table
    from dataclasses import replace

    with pytest.raises(ConfigError, match="holds a run with other settings \\(steps: 60 there"):
        run_experiment(replace(config, steps=100))
    # --plan says what a run would do, and does nothing
    argv = ["experiment", "run", "-o", str(config.out), "--tasks", "find", "--styles"]
    argv += ["layman,technical", "--shots", "0", "--seeds", "1", "--steps", "60"]
    assert main([*argv, "--max-tokens", "160", "--plan"]) == 0
    said = capsys.readouterr().out
    assert "4 trials in the grid, 2 already in" in said
    assert "smollm2-135m @ unconstrained: 1 of 2 to run" in said
    assert (config.out / "trials.jsonl").read_bytes() == before
    # a wider grid in the same DIR runs only its new cells: the plan says so
    bigger = plan(replace(config, styles=("layman", "technical")))
    assert (len(bigger.cells), len(bigger.pending)) == (4, 2)
    assert {c.style for c in bigger.pending} == {"technical"}


@pytest.mark.slow
def test_a_changed_model_file_reruns_its_cells(
    small_run: tuple[ExperimentConfig, Any], tmp_path: Path
) -> None:
    config, _ = small_run
    rows = load_trials(config.out)
    rows[0]["model_id"] = "SmolLM2-135M-Instruct.Q4_1.gguf:other-weights"
    (tmp_path / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    from dataclasses import replace

    pending = plan(replace(config, out=tmp_path)).pending
    assert [(c.condition, c.task.name) for c in pending] == [(rows[0]["condition"], "find")]


def test_decoding_policy_per_trial() -> None:
    greedy = ExperimentConfig(out=Path("unused"))
    assert (greedy.params(0).temperature, greedy.params(0).seed) == (0.0, 0)
    sampled = ExperimentConfig(out=Path("unused"), trials=3, sample_seed=10)
    assert [sampled.params(t).seed for t in range(3)] == [10, 11, 12]
    assert {sampled.params(t).temperature for t in range(3)} == {0.7}
    chosen = ExperimentConfig(out=Path("unused"), trials=2, temperature=0.2)
    assert chosen.params(1).temperature == 0.2
    assert sampled.settings()["temperature"] == 0.7


def test_settings_check_on_resume() -> None:
    from trainers.experiment.runner import _check_settings

    old = {"settings": {**ExperimentConfig(out=Path("x"), prompt_format="chat").settings()}}
    _check_settings(ExperimentConfig(out=Path("x")), old)  # each model's own format: allowed
    _check_settings(ExperimentConfig(out=Path("x"), models="default,gemma3-270m"), old)
    with pytest.raises(ConfigError, match="prompt_format: 'chat' there, 'compact' now"):
        _check_settings(ExperimentConfig(out=Path("x"), prompt_format="compact"), old)
    with pytest.raises(
        ConfigError, match="seeds: \\[1000000, 1000001, 1000002\\] there, \\[1000000\\] now"
    ):
        _check_settings(ExperimentConfig(out=Path("x"), seeds=1), old)


def test_the_experiments_prompt_describes_its_own_world(tmp_path: Path) -> None:
    """A chat-format model in a Zones-v0 experiment reads Zones-v0's description, not the
    foraging world's (the generator once fell back to the default environment)."""
    from minions.generation.prompts import environment_description
    from trainers.experiment.runner import _generator

    class Plain:  # no model is loaded: only the prompt is built
        prompt_format = "chat"

    config = ExperimentConfig(
        out=tmp_path, env="Zones-v0", agent="sim.envs.zones.robot:ZoneRobot", suite="zones-v0"
    )
    gen = _generator(Plain(), "constrained", config)
    system = gen.prompt("Patrol the east zone.")[0]["content"]  # type: ignore[index]
    assert environment_description("Zones-v0") in system
    assert environment_description("Foraging-v1") not in system
