"""``minions env list | show``: every registered environment with its agent, primitives, tasks
and suites."""

from __future__ import annotations

import json

import pytest

from minions.cli import main
from sim import register, registry
from tests.sim.test_sim_env import LineWorld


def test_env_list_json_names_each_env_with_agent_primitives_and_tasks(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["env", "list", "--json"]) == 0
    envs = {e["id"]: e for e in json.loads(capsys.readouterr().out)}
    foraging = envs["Foraging-v1"]
    assert foraging["agent"] == "sim.envs.foraging.robot:RobotAgent"
    names = {p["name"] for p in foraging["primitives"]}
    assert {"pick_up_part", "state_seek_waste_area", "is_good_part_detected"} <= names
    splits = {t["name"]: t["split"] for t in foraging["tasks"]}
    assert splits["find"] == "train" and splits["maintain"] == "test"
    assert sum(s == "test" for s in splits.values()) == 13
    assert foraging["suites"] == ["foraging-v1", "foraging-v1-fresh"]


def test_env_show_prints_primitives_tasks_and_suites(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["env", "show", "Foraging-v1"]) == 0
    out = capsys.readouterr().out
    assert "StateAction: state_seek_base_area" in out and "test tasks (13)" in out
    assert "suites: foraging-v1" in out


def test_a_users_env_without_tasks_is_listed(capsys: pytest.CaptureFixture[str]) -> None:
    register("LineWorld-v0", LineWorld, replace=True)
    try:
        assert main(["env", "show", "LineWorld-v0", "--json"]) == 0
        shown = json.loads(capsys.readouterr().out)
        assert shown["tasks"] == [] and shown["suites"] == []
        assert {p["name"] for p in shown["primitives"]} >= {"at_goal", "raise_flag"}
    finally:
        registry.unregister("LineWorld-v0")


class Bare(LineWorld):
    pass  # no docstring, no description: listed all the same


def test_an_env_without_a_description_is_listed(capsys: pytest.CaptureFixture[str]) -> None:
    register("Bare-v0", Bare, replace=True)
    try:
        assert main(["env", "list", "--json"]) == 0
        listed = {e["id"]: e for e in json.loads(capsys.readouterr().out)}
        assert listed["Bare-v0"]["description"] == ""
    finally:
        registry.unregister("Bare-v0")


def test_unknown_env_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["env", "show", "Nope-v0"]) == 2
    assert "unknown environment 'Nope-v0'" in capsys.readouterr().err
    assert main(["env", "show"]) == 2
    assert "needs an environment id" in capsys.readouterr().err
