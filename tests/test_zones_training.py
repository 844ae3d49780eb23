"""The zones world through the datasets: its words, its search recipe, its trainers' checks.

No tree here is written by hand: the rows come from the simulator-guided search, and the words
from the world's own vocabulary (``sim/envs/zones/phrases.py``) put into the shared frames.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from minions import ConfigError
from minions.cli import main
from sim.suites import get_suite
from sim.tasks import prompt_writer, task_space
from trainers.datasets import leakage
from trainers.datasets import tasks as T
from trainers.datasets.recipe import Recipe
from trainers.datasets.rows import RowChecker
from trainers.datasets.templates import STYLES, prompts_for

ENV = "Zones-v0"


def test_every_train_task_gets_prompts_in_every_style() -> None:
    for task in T.train_tasks(ENV):
        for style in STYLES:
            found = prompts_for(task, style, 4, env=ENV, seed=1)
            assert len(found) == 4 and len(set(found)) == 4, (task.name, style, found)
            for text in found:  # never an evaluation prompt, nor five of its words in a row
                assert leakage.leaks(text) is None and leakage.shared_run(text) is None


def test_prompts_are_deterministic_and_name_the_goals() -> None:
    a = prompts_for("cover:west,avoid:hazard", "layman", 6, env=ENV, seed=3)
    assert a == prompts_for("cover:west,avoid:hazard", "layman", 6, env=ENV, seed=3)
    assert a != prompts_for("cover:west,avoid:hazard", "layman", 6, env=ENV, seed=4)
    hazard = ("hazard", "danger")
    west = ("west", "left")
    for text in a:  # both goals are said, in the world's words
        low = text.lower()
        assert any(w in low for w in hazard) and any(w in low for w in west), text
    plain = prompts_for("aggregate:north", "technical", 6, env=ENV, seed=0)
    assert not any("hazard" in t.lower() for t in plain)


def test_the_writer_of_each_world() -> None:
    rng = np.random.default_rng(0)
    text = prompt_writer(ENV)("aggregate:north", "layman", rng).lower()
    assert any(w in text for w in ("north", "top")), text
    space = task_space(ENV)
    assert space is not None and space.clauses is not None and space.subtasks is not None
    assert task_space("Foraging-v1") is None  # (part, area) goals: the foraging words
    text = prompt_writer("Foraging-v1")("scrap:waste", "layman", rng)
    assert "scrap" in text or "broken" in text or "waste" in text or "dump" in text
    with pytest.raises(ConfigError, match="unknown prompt style"):
        prompt_writer(ENV)("disperse", "shouting", rng)


def test_subtasks_of_both_worlds() -> None:
    assert T.subtasks("aggregate:north,avoid:hazard", ENV) == ["aggregate:north"]
    assert T.subtasks("disperse", ENV) == []
    assert T.subtasks("good:storage,scrap:waste") == ["good:storage", "scrap:waste"]
    assert T.subtasks("good:storage") == []
    assert T.agent_of(ENV) == "sim.envs.zones.robot:ZoneRobot"
    assert T.agent_of("Foraging-v1") == "sim.robot:RobotAgent"


def test_the_compose_recipe_is_refused_without_a_composer() -> None:
    with pytest.raises(ConfigError, match="search"):
        Recipe(source="compose", env=ENV)


def test_the_search_recipe_writes_zones_rows(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    argv = [
        "dataset", "recipe", "default", "-o", str(out), "--env", ENV, "--steps", "300",
        "--initial", "40", "--generations", "1", "--children", "4", "--trees", "1",
        "--prompts", "1", "--dev", "", "--min-success", "0.5", "--from-scratch", "--quiet",
    ]  # fmt: skip
    assert main(argv) == 0
    rows = [json.loads(x) for x in (out / "train.jsonl").read_text().splitlines()]
    assert rows, "the search found no successful tree for any zones train task"
    tests = {i.task.name for i in get_suite("zones-v0").split("test")}
    checker = RowChecker()
    for row in rows:
        assert row["env"] == ENV and row["agent"] == "sim.envs.zones.robot:ZoneRobot"
        assert row["task"] not in tests and not T.is_test(row["task"], ENV)
        assert not checker.issues(row), checker.issues(row)
        assert row["success_rate"] >= 0.5  # --min-success, on the recipe's own final seeds
        assert all(s < 1_000_000 for s in row["seeds"])
    assert not (out / "dev.jsonl").read_text().strip()  # --dev "": every task trains
    summary = json.loads((out / "search.json").read_text())
    assert summary["recipe"]["env"] == ENV
    # resumed, it writes nothing twice
    assert main([*argv, "--resume"]) == 0
    again = (out / "train.jsonl").read_text().splitlines()
    assert len(again) == len(rows)


def test_sft_refuses_a_zones_test_task_row(tmp_path: Path) -> None:
    from trainers.data import Row, check_not_evaluation

    row = Row(prompt="gather in the zone on the left", tree="<x/>", style="layman")
    bad = Row(prompt="gather on the left", tree="<x/>", style="layman", task="aggregate:west")
    check_not_evaluation([row], env=ENV)
    with pytest.raises(ConfigError, match="aggregate:west"):
        check_not_evaluation([bad], env=ENV)
