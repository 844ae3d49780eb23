"""Composed trees (``trainers.datasets.compose``) and the ``compose`` recipe."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from minions import ConfigError, Validator, default_grammar, parse_xml, to_xml
from minions.cli import main
from minions.core.primitives import Primitive, PrimitiveSet, primitives_of
from sim.envs.foraging.compose import candidates
from sim.envs.foraging.robot import RobotAgent
from sim.envs.foraging.trees import task_tree
from trainers.datasets import tasks
from trainers.datasets.compose import compose
from trainers.datasets.recipe import Recipe, build_default
from trainers.datasets.search import SearchConfig, Simulations, reference_scores

SEEDS = (100, 101, 102, 103)


def test_candidates_are_valid_and_the_canonical_one_first() -> None:
    prims = primitives_of(RobotAgent)
    validator = Validator(default_grammar(), prims)
    for task in tasks.list_tasks():
        trees = candidates(tasks.goals_of(task), prims)
        assert trees, task.name
        assert len(set(trees)) == len(trees)
        for xml in trees:
            assert validator.validate(parse_xml(xml)).valid, (task.name, xml)
    clean = candidates(tasks.goals_of(tasks.get_task("clean")), prims)[0]
    assert clean == (
        "<BehaviorTree><Selector>"
        "<Sequence><Condition>is_agent_holding_scrap_part</Condition>"
        "<Condition>is_agent_in_waste_area</Condition><ActuatorAction>drop_part</ActuatorAction>"
        "</Sequence><Sequence><Condition>is_agent_holding_scrap_part</Condition>"
        "<StateAction>state_seek_waste_area</StateAction></Sequence>"
        "<Sequence><Condition>is_scrap_part_detected</Condition>"
        "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
        "<StateAction>state_random_walk</StateAction></Selector></BehaviorTree>"
    )


def test_composed_trees_match_the_hand_written_ones_on_the_paper_tasks() -> None:
    # maintain is a test task now; good:construction,scrap:waste (two deliveries, the same
    # scrap goal) takes its place, against the hand-written tree sim's oracle writes for it
    pair = "good:construction,scrap:waste"
    found = compose(["find", "clean", pair], seeds=SEEDS, steps=500)
    oracle = to_xml(parse_xml(task_tree(pair)), pretty=False)
    runs = Simulations(steps=500).run([oracle], SEEDS)[0]
    assert runs is not None
    refs = {
        "find": reference_scores("find", SEEDS, steps=500),
        "clean": reference_scores("clean", SEEDS, steps=500),
        pair: tasks.mean_score(tasks.get_task(pair), runs),
    }
    for name, ref in refs.items():
        assert found[name], name
        best = found[name][0]
        assert ref is not None
        assert best.score >= ref - 1e-6, (name, best.score, ref)
        assert best.seeds == SEEDS and len(best.metrics) == len(SEEDS)
        assert best.success_rate >= 0.5
    with pytest.raises(ConfigError, match=r"test task.*maintain"):
        compose(["find", "maintain"], seeds=SEEDS, steps=500)
    with pytest.raises(ConfigError, match="1,000,000"):
        compose(["find"], seeds=(1_000_000,), steps=500)


def test_a_task_no_variant_solves_maps_to_nothing() -> None:
    # one step: nothing can be delivered, so no composed tree succeeds
    assert compose(["clean"], seeds=(0,), steps=1) == {"clean": []}


def test_a_missing_primitive_is_a_clear_error() -> None:
    # an agent defined here that picks parts up and wanders, but has no drop action
    prims = PrimitiveSet(
        [
            Primitive("is_scrap_part_detected", "Condition"),
            Primitive("is_agent_holding_scrap_part", "Condition"),
            Primitive("is_agent_in_waste_area", "Condition"),
            Primitive("state_seek_waste_area", "StateAction"),
            Primitive("pick_up_part", "ActuatorAction"),
            Primitive("state_random_walk", "StateAction"),
        ]
    )
    with pytest.raises(ConfigError, match="drop_part"):
        candidates((("scrap", "waste"),), prims)
    # a pick-up task needs no drop
    assert candidates((("scrap", None),), prims)
    with pytest.raises(ConfigError, match="no goals"):
        candidates((), prims)


def test_compose_recipe_end_to_end_and_resume(tmp_path: Path) -> None:
    search = SearchConfig(steps=500, final_seeds=(1, 2))
    pair = "good:construction,scrap:waste"
    recipe = Recipe(source="compose", trees=1, prompts=2, search=search, exclude=(pair,))
    summary = build_default(tmp_path / "ds", recipe, progress=False)
    rows = [json.loads(x) for x in (tmp_path / "ds" / "train.jsonl").read_text().splitlines()]
    assert rows and {r["method"] for r in rows} == {"compose"}
    assert pair not in {r["task"] for r in rows} | set(summary["dev_tasks"])
    assert "maintain" not in summary["tasks"]  # a test task: never in a recipe
    assert {r["style"] for r in rows} == {"layman", "technical", "spoonfed"}
    for r in rows:
        assert r["seeds"] == [1, 2] and len(r["metrics"]) == 2 and r["steps"] == 500
    before = (tmp_path / "ds" / "train.jsonl").read_bytes()
    with pytest.raises(ConfigError, match="already holds"):
        build_default(tmp_path / "ds", recipe, progress=False)
    build_default(tmp_path / "ds", recipe, progress=False, resume=True)
    assert (tmp_path / "ds" / "train.jsonl").read_bytes() == before
    with pytest.raises(ConfigError, match="source"):
        build_default(tmp_path / "bad", Recipe(source="magic"), progress=False)


def test_compose_recipe_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ds"
    args = ["dataset", "recipe", "compose", "-o", str(out), "--trees", "1", "--prompts", "1"]
    assert main([*args, "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "clean" in text and "train" in text and "maintain" not in text
    assert main(["dataset", "check", str(out / "train.jsonl"), str(out / "dev.jsonl")]) == 0


def test_search_starts_from_the_composed_trees_and_refuses_invalid_ones() -> None:
    from trainers.datasets.recipe import composed_candidates
    from trainers.datasets.search import Search

    tiny = SearchConfig(
        steps=250, seeds=(0,), final_seeds=(1,), initial=20, generations=1, children=4, keep=1
    )
    task = "good:storage,scrap:construction"  # maintain's role: two deliveries, one to storage
    trees = composed_candidates([task], "Foraging-v1")
    assert trees and all("is_agent_in_storage_area" in t for t in trees)
    search = Search([task], config=tiny, progress=False, initial_trees=trees)
    search.run()
    assert set(trees) <= search.seen
    bad = "<BehaviorTree><Selector><Condition>no_such_thing</Condition></Selector></BehaviorTree>"
    with pytest.raises(ConfigError, match="initial tree"):
        Search([task], config=tiny, progress=False, initial_trees=[bad])


def test_cover_tasks_span_the_goal_vocabulary_but_no_test_effect() -> None:
    from sim.suites import get_suite, test_tasks

    covered = tasks.cover_tasks()
    names = {t.name for t in covered}
    held = get_suite("foraging-v1").test_effects
    assert not {t.effect for t in covered} & held
    assert {t.name for t in tasks.train_tasks()} <= names  # the registered train tasks too
    # a delivery to every area for some part type, and source (no registered train task has it)
    assert "good:source,scrap:source" in names and "good:base,scrap:source" in names
    assert not any(t.name == "scrap:source" for t in covered)  # !good,scrap:source's effect
    assert len(test_tasks("Foraging-v1")) == 13


def test_solved_tests_flags_a_tree_that_does_a_test_task() -> None:
    # good parts delivered "to the base" land in the storage: maintain's job
    sims = Simulations(env="Foraging-v1", steps=1000)
    leaky, clean = sims.run([task_tree("good:base,scrap:waste"), task_tree("clean")], SEEDS)
    sims.close()
    assert leaky is not None and clean is not None
    assert "maintain" in tasks.solved_tests(leaky)
    assert tasks.solved_tests(clean) == [] and tasks.solved_tests([]) == []


def test_a_covering_recipe_drops_trees_that_solve_a_test_task(tmp_path: Path) -> None:
    search = SearchConfig(steps=1000, final_seeds=(100, 101))
    recipe = Recipe(source="compose", trees=1, prompts=1, search=search, cover=True, dev=("find",))
    summary = build_default(tmp_path / "ds", recipe, progress=False)
    assert "good:base,scrap:waste" in summary["leaks"]
    assert summary["tasks"]["good:base,scrap:waste"]["trees"] == []
    rows = [json.loads(x) for x in (tmp_path / "ds" / "train.jsonl").read_text().splitlines()]
    trained = {r["task"] for r in rows}
    assert "good:source,scrap:source" in trained and "good:base,scrap:waste" not in trained
    assert main(["dataset", "check", str(tmp_path / "ds" / "train.jsonl")]) == 0
