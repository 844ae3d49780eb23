"""The benchmark suite end to end: the experiment on foraging-v1's test split with the embedded
model (rows with both rules, shots that never solve the task, floors, the suite table), shots
checked by simulation, configs that refuse what would leak."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from minions import ConfigError
from minions.cli import main
from sim.suites import EVAL_SEED_START, get_suite
from sim.tasks import get_task, score_trees
from trainers.experiment import ExperimentConfig, load_trials
from trainers.experiment import shots as shot_pool
from trainers.experiment.suite import records

SUITE = "foraging-v1"


def test_suite_lists_and_shows(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "suite", "list"]) == 0
    assert SUITE in capsys.readouterr().out
    assert main(["bench", "suite", "show", SUITE, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    test = data["splits"]["test"]
    assert len(test) >= 12 and all(t["prompts"] >= 5 for t in test)
    kinds = {t["kind"] for t in test}
    assert {"reversal", "negation", "unseen-pair", "held-out-paper"} <= kinds
    assert data["eval_seed_start"] == EVAL_SEED_START
    assert main(["bench", "suite", "show", "nope"]) == 2


def test_shots_never_solve_the_evaluated_task() -> None:
    """Every usable shot's tree fails its evaluated task on the trial seeds (1000 steps, the
    suite's), and shares no goal with it; each test task has at least two."""
    suite = get_suite(SUITE)
    tasks = [t.task for t in suite.split("test")]
    seeds = suite.seeds(2)
    options = shot_pool.usable(
        shot_pool.pool(suite), tasks, env=suite.env, seeds=seeds, steps=suite.steps, workers=2
    )
    for task in tasks:
        usable = options[task.name]
        assert len(usable) >= 2, task.name
        got = score_trees([s.tree for s in usable], task, seeds=seeds, steps=suite.steps)
        assert not any(any(g.exact) for g in got), task.name
        goals = {(g.part, g.area) for g in task.positive}
        for s in usable:
            other = get_task(s.task)
            assert not goals & {(g.part, g.area) for g in other.positive}
            assert not suite.is_test(other)  # shots come from training tasks
    a = shot_pool.choose(options, tasks[0].name, 2, "k/0")
    assert a == shot_pool.choose(options, tasks[0].name, 2, "k/0")  # seeded by the trial
    assert len({s.task for s in a}) == 2


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"prompts": "x.json"}, "brings its own prompts"),
        ({"split": "dev"}, "unknown split 'dev'"),
        ({"split": "train", "registers": ("terse",)}, "unknown registers"),
        ({"registers": ("posh",)}, "unknown registers"),
        ({"env": "LineWorld-v0"}, "is for Foraging-v1"),
    ],
)
def test_suite_config_errors(tmp_path: Path, kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ExperimentConfig(out=tmp_path, suite=SUITE, **kwargs)


def test_the_train_split_is_phrased_by_the_templates(tmp_path: Path) -> None:
    from trainers.datasets.leakage import held_out
    from trainers.experiment.runner import train_split_prompts

    suite = get_suite(SUITE)
    prompts = train_split_prompts(suite)
    assert set(prompts.tasks) == {t.name for t in suite.split("train")}
    texts = [x for t in prompts.tasks.values() for x in t.prompts.values()]
    assert len(texts) == 3 * len(prompts.tasks) == len(set(texts))  # one per style, distinct
    assert not set(texts) & {h.text for h in held_out()}
    assert train_split_prompts(suite).tasks == prompts.tasks  # seeded
    cfg = ExperimentConfig(out=tmp_path, suite=SUITE, split="train", registers=("layman",))
    assert cfg.registers == ("layman",)


def test_experiment_seeds_are_evaluation_seeds(tmp_path: Path) -> None:
    assert ExperimentConfig(out=tmp_path).seed_list[0] == EVAL_SEED_START
    assert ExperimentConfig(out=tmp_path, suite=SUITE, seeds=2).seed_list == (
        EVAL_SEED_START,
        EVAL_SEED_START + 1,
    )


@pytest.mark.slow
def test_suite_experiment_end_to_end(tmp_path: Path) -> None:
    """The untrained embedded model on two test tasks, one register, 0 and 1 shots: rows carry
    both rules and the score per seed, the split, kind, register and the shots used; the floors
    and the ceiling are written; the table puts the model between them."""
    out = tmp_path / "suite"
    argv = [
        "experiment",
        "run",
        "-o",
        str(out),
        "--suite",
        SUITE,
        "--models",
        "smollm2-135m",
        "--conditions",
        "constrained",
        "--shots",
        "0,1",
        "--registers",
        "terse",
        "--tasks",
        "maintain;good:waste,scrap:storage",
        "--seeds",
        "1",
        "--steps",
        "300",
        "--no-progress",
        "--workers",
        "1",
    ]
    assert main(argv) == 0
    rows = load_trials(out)
    assert len(rows) == 4
    for r in rows:
        assert r["suite"] == SUITE and r["split"] == "test" and r["register"] == "terse"
        assert r["adapted"] is False  # the untrained base was adapted to nothing
        assert r["task_kind"] in {"reversal", "held-out-paper"}
        assert r["seeds"] == [EVAL_SEED_START]
        assert len(r["exact"]) == len(r["paper_success"]) == len(r["score"]) == 1
        assert len(r["shots_used"]) == r["shots"]
        for shot in r["shots_used"]:
            assert not get_suite(SUITE).is_test(shot["task"])
    floors = json.loads((out / "floors.json").read_text())
    assert set(floors["oracle"]["tasks"]) == {t.name for t in get_suite(SUITE).split("test")}
    assert floors["train_seeds"] and max(floors["train_seeds"]) < EVAL_SEED_START
    table = (out / "suite.md").read_text()
    assert "best constant tree (floor)" in table and "oracle tree per task (ceiling)" in table
    recs = records(rows, floors)
    assert recs[0]["row"].startswith("oracle")
    assert main([*argv]) == 0  # resumes: nothing left to run
    assert len(load_trials(out)) == 4


def test_a_model_adapted_to_a_task_says_so(tmp_path: Path) -> None:
    from trainers.experiment.runner import adapted_tasks

    model = tmp_path / "adapted"
    model.mkdir()
    (model / "minions.json").write_text(json.dumps({"adapted_tasks": ["good:waste"]}))
    assert adapted_tasks(str(model)) == {"good:waste"}
    (model / "minions.json").write_text("{not json")
    assert adapted_tasks(str(model)) == frozenset()
    assert adapted_tasks("default") == frozenset() == adapted_tasks(str(tmp_path / "none"))


def _suite(tasks: list[dict[str, str]], prompts: dict[str, Any] | None = None) -> dict[str, Any]:
    one = [{"register": "terse", "text": "Do it."}]
    return {
        "name": "mini",
        "env": "Foraging-v1",
        "tasks": tasks,
        "prompts": prompts if prompts is not None else {t["task"]: one for t in tasks},
    }


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (_suite([{"task": "clean", "split": "dev"}]), "has split 'dev'"),
        (
            _suite(
                [{"task": "clean", "split": "test"}, {"task": "!good,scrap:waste", "split": "test"}]
            ),
            "have the same effect",
        ),
        (
            _suite(
                [
                    {"task": "clean", "split": "test"},
                    {"task": "!good,scrap:waste", "split": "train"},
                ]
            ),
            "train tasks solve test tasks",
        ),
        (_suite([{"task": "clean", "split": "test"}], prompts={}), "has no prompts"),
        (
            _suite([{"task": "clean", "split": "train"}], prompts={"find": []}),
            "prompts for tasks it does not list",
        ),
        (_suite([{"task": "good:moon", "split": "train"}]), "unknown area 'moon'"),
        ({"name": "x"}, "bad suite file: KeyError"),
    ],
)
def test_a_bad_suite_file_is_a_clear_error(data: dict[str, Any], match: str) -> None:
    from sim.suites import suite_from_dict

    with pytest.raises(ConfigError, match=match):
        suite_from_dict(data)
