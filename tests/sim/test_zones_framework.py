"""Zones-v0 through the framework: its own task model behind ``sim.tasks``, its suite in
``sim.suites`` (held-back tasks refused for training, test prompts held out), its pictures through
``sim.render``, its floors through the experiment, and ``--env`` on the commands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from minions.cli import main
from minions.core.errors import ConfigError

ENV = "Zones-v0"


def test_the_worlds_tasks_come_through_sim_tasks() -> None:
    from sim.envs.zones.tasks import ZoneTask
    from sim.tasks import env_goals, get_task, list_tasks

    task = get_task("avoid:hazard, aggregate:north", env=ENV)
    assert isinstance(task, ZoneTask) and task.name == "aggregate:north,avoid:hazard"
    assert len(list_tasks(ENV)) == 26
    with pytest.raises(ConfigError, match=r"unknown|goal"):
        get_task("aggregate:moon", env=ENV)
    with pytest.raises(ConfigError, match="task model of its own"):
        env_goals(ENV)  # no (part, area) vocabulary here
    # a foraging task name means nothing in this world, and the other way round
    with pytest.raises(ConfigError):
        get_task("maintain", env=ENV)
    with pytest.raises(ConfigError):
        get_task("aggregate:north", env="Foraging-v1")


def test_the_suite_holds_out_its_test_and_held_back_tasks() -> None:
    from sim.suites import get_suite, refuse_test_tasks, test_effects, train_tasks

    suite = get_suite("zones-v0")
    assert suite.env == ENV and len(suite.split("test")) == 9 and len(suite.held_back) == 4
    assert all(t.prompts for t in suite.split("test"))
    held = test_effects(ENV)
    train = {t.name for t in train_tasks(ENV)}
    assert train == {t.name for t in suite.split("train")}
    assert not train & held
    for name in ("aggregate:west", "aggregate:beacon"):  # a test task, a held-back one
        with pytest.raises(ConfigError, match="held out for evaluation"):
            refuse_test_tasks([name], ENV)
    refuse_test_tasks(["aggregate:north", "flock"], ENV)  # train tasks pass


def test_its_test_prompts_are_evaluation_data() -> None:
    from sim.suites import get_suite
    from trainers.datasets import leakage

    held = {h.text for h in leakage.held_out()}
    assert {p.text for _, p in get_suite("zones-v0").test_prompts()} <= held


def test_pictures_come_from_the_worlds_own_module(tmp_path: Path) -> None:
    import sim.envs.zones.render as zones_render
    from sim.envs.zones.oracles import oracle
    from sim.render import animate, renderer

    assert renderer(ENV) is zones_render
    metrics = animate(oracle("aggregate:north"), tmp_path / "last.png", env=ENV, steps=60)
    assert (tmp_path / "last.png").stat().st_size > 0 and metrics["env"] == ENV


def test_the_floors_of_its_test_split() -> None:
    from sim.suites import get_suite
    from trainers.experiment.floors import compute_floors

    suite = get_suite("zones-v0")
    floors = compute_floors(suite, "test", seeds=(1_000_000,), steps=200, random_trees=4)
    names = {t.name for t in suite.split("test")}
    assert set(floors["oracle"]["tasks"]) == names
    assert set(floors["constant"]["tasks"]) == names
    assert floors["constant"]["candidates"] >= 26  # every task's oracle and the samples
    assert floors["random"]["trees"] == 4


def test_env_show_lists_its_tasks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["env", "show", ENV, "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["agent"] == "sim.envs.zones.robot:ZoneRobot"
    splits = {t["name"]: t["split"] for t in shown["tasks"]}
    assert splits["aggregate:north"] == "train" and splits["aggregate:west"] == "test"
    assert shown["suites"] == ["zones-v0"]


@pytest.mark.slow
def test_run_with_env_uses_the_worlds_robot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "Gather in the north zone.", "--env", ENV, "--out", str(tmp_path)]
    code = main([*argv, "--no-gif", "--json", "--steps", "100"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    record = json.loads(captured.out)
    assert record["simulation"]["env"] == ENV
    assert record["generation"]["valid"]
    # default is the world's own shipped model (the pipeline's), never the foraging adapter
    from minions.generation.models import ENV_ADAPTERS, env_default

    assert env_default(ENV) == ENV_ADAPTERS[ENV], "the shipped Zones-v0 adapter is missing"
    assert record["model"] == "zones-goals" and "no trained model" not in captured.err
    assert "is_agent_holding" not in (tmp_path / "tree.xml").read_text()


@pytest.mark.slow
def test_the_experiment_runs_on_its_suite(tmp_path: Path) -> None:
    argv = ["experiment", "run", "-o", str(tmp_path), "--suite", "zones-v0", "--env", ENV]
    argv += ["--split", "test", "--models", "smollm2-135m", "--conditions", "constrained"]
    argv += ["--shots", "0", "--seeds", "1", "--steps", "150", "--registers", "terse"]
    argv += ["--tasks", "aggregate:west;", "--no-progress"]
    assert main(argv) == 0
    table = (tmp_path / "suite.md").read_text()
    assert "smollm2-135m (constrained, 0-shot)" in table and "best constant tree" in table


def test_serve_and_experiment_take_the_worlds_robot() -> None:
    from minions.cli import build_parser
    from minions.commands._common import DEFAULT_AGENT, env_agent
    from minions.commands.serve import settings_from_args

    args = build_parser("serve").parse_args(["serve", "--env", ENV])
    assert settings_from_args(args).agent == "sim.envs.zones.robot:ZoneRobot"
    assert env_agent("Foraging-v1", DEFAULT_AGENT) == DEFAULT_AGENT
    assert env_agent(ENV, "my_robot.py:Mine") == "my_robot.py:Mine"  # an explicit --agent wins
