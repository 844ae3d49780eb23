"""``minions train adapt``: the task-adaptive loop from task specs alone (issue 17 §2)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from minions import ConfigError
from sim.envs.foraging.trees import task_tree
from sim.suites import EVAL_SEED_START, get_suite
from trainers.config import AdaptConfig, RFTConfig
from trainers.data import Row, check_not_evaluation
from trainers.rft import (
    merge,
    replay_rows,
    row_prompts,
    search_unsolved,
    task_rows,
    training_prompts,
)

SPEC = "good:waste"  # a test task of foraging-v1: adapt may take it as a spec, never its prompts
TEST_PROMPTS = {p.text for t in get_suite("foraging-v1").split("test") for p in t.prompts}


def _replay(path: Path, tasks: tuple[str, ...] = ("clean", "good:storage")) -> Path:
    rows = [
        {
            "prompt": f"Replay prompt {i} for {t}.",
            "tree": task_tree(t),
            "style": "layman",
            "task": t,
        }
        for t in tasks
        for i in range(3)
    ]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def test_adapt_takes_test_task_specs_but_rft_does_not() -> None:
    cfg = AdaptConfig(tasks=(SPEC, "!good,scrap:source"))
    assert cfg.model == "default" and not cfg.restart_from_base and cfg.min_success == 0.75
    assert cfg.seeds == (0, 1, 2, 3) and cfg.best_margin == 0.1 and cfg.search_generations == 20
    with pytest.raises(ConfigError, match="held out"):
        RFTConfig(tasks=(SPEC,))
    with pytest.raises(ConfigError, match="task specs"):
        AdaptConfig()
    with pytest.raises(ConfigError, match="specs only"):
        AdaptConfig(tasks=(SPEC,), prompts="prompts.jsonl")
    with pytest.raises(ConfigError, match="seeds"):
        AdaptConfig(tasks=(SPEC,), seeds=(EVAL_SEED_START,))
    with pytest.raises(ConfigError, match="unknown"):
        AdaptConfig(tasks=("good:moon",))


def test_the_prompts_adapt_writes_are_never_test_prompts() -> None:
    specs = tuple(t.name for t in get_suite("foraging-v1").split("test"))
    rows = training_prompts(AdaptConfig(tasks=specs))
    assert {r.task for r in rows} == set(specs)
    assert not {r.prompt for r in rows} & TEST_PROMPTS
    # a test prompt handed to the loop is refused even for a spec it adapts to
    leaked = Row(prompt=sorted(TEST_PROMPTS)[0], tree=task_tree("clean"), task=SPEC)
    with pytest.raises(ConfigError, match="evaluation prompts"):
        check_not_evaluation([leaked], specs=(SPEC,))
    with pytest.raises(ConfigError, match="held out"):  # and a spec not given stays refused
        check_not_evaluation([Row(prompt="Bring good parts to waste.", tree="x", task=SPEC)])


def test_replay_rows_are_drawn_per_iteration_and_never_test_rows(tmp_path: Path) -> None:
    replay = _replay(tmp_path / "replay.jsonl")
    cfg = AdaptConfig(tasks=(SPEC,), replay=str(replay), replay_rows=4)
    first, second = replay_rows(cfg, 1), replay_rows(cfg, 2)
    assert len(first) == 4 and all(r["replay"] for r in first)
    assert first == replay_rows(cfg, 1) and first != second  # seeded per iteration
    assert replay_rows(AdaptConfig(tasks=(SPEC,)), 1) == []
    bad = _replay(tmp_path / "bad.jsonl", tasks=("good:waste",))
    with pytest.raises(ConfigError, match="held out"):
        replay_rows(AdaptConfig(tasks=(SPEC,), replay=str(bad)), 1)


def test_the_search_teaches_an_unsolved_spec_only_trees_that_succeed_on_training_seeds() -> None:
    """The model's near miss (here a hand-written tree with one rule too few) seeds the search;
    what it keeps succeeds on the training seeds, a solved task is not searched."""
    from sim.envs.zones.oracles import oracle
    from sim.tasks import score_trees

    spec = "aggregate:west"  # a test task of zones-v0
    cfg = AdaptConfig(
        tasks=(spec,), env="Zones-v0", seeds=(0, 1), steps=600, min_success=0.5,
        search_generations=2, search_children=8, search_initial=8, keep_per_prompt=2,
    )  # fmt: skip
    prompts = training_prompts(cfg)
    good = oracle(spec)
    near = "<BehaviorTree><Selector><Sequence><Condition>is_in_west_zone</Condition><Action>stop</Action></Sequence><Action>state_random_walk</Action></Selector></BehaviorTree>"  # noqa: E501
    scored = [
        {"task": spec, "tree": t, "reward": r, "success": 0.0}
        for t, r in ((near, 0.4), (good, 0.9))
    ]
    rows, summary = search_unsolved(scored, set(), prompts, cfg, 1)
    assert summary["tasks"] == [spec] and summary["simulations"] > 0
    assert rows and summary["found"][spec] >= 1
    assert {r["prompt"] for r in rows} == {p.prompt for p in prompts}  # every prompt of the spec
    assert all(r["source"] == "search" and r["success"] >= 0.5 for r in rows)
    trees = sorted({r["tree"] for r in rows})
    results = score_trees(trees, spec, seeds=cfg.seeds, steps=cfg.steps, env="Zones-v0")
    assert all(r.success_rate >= 0.5 for r in results)  # on the training seeds themselves
    assert search_unsolved(scored, {spec}, prompts, cfg, 1)[0] == []  # solved: no search
    off = AdaptConfig(tasks=(spec,), env="Zones-v0", search_generations=0)
    assert search_unsolved(scored, set(), prompts, off, 1)[0] == []
    with pytest.raises(ConfigError, match="search_generations"):
        AdaptConfig(tasks=(spec,), env="Zones-v0", search_generations=-1)


def test_merge_drops_half_measures_once_a_task_has_a_tree_that_always_succeeds() -> None:
    def row(prompt: str, task: str, tree: str, reward: float, success: float) -> dict[str, object]:
        return {"prompt": prompt, "task": task, "tree": tree, "reward": reward, "success": success}

    earlier = [row("p1", "a", "half", 0.6, 0.5), row("p2", "b", "only", 0.4, 0.5)]
    new = [row("p1", "a", "full", 0.95, 1.0), row("p3", "a", "close", 0.9, 1.0),
           row("p4", "a", "low", 0.7, 1.0), row("p1", "a", "full", 0.9, 1.0)]  # fmt: skip
    kept = merge(earlier, new, 100, 0.1)
    assert [(r["prompt"], r["tree"]) for r in kept] == [("p1", "full"), ("p3", "close"),
                                                        ("p2", "only")]  # fmt: skip
    assert kept[0]["reward"] == 0.95  # the duplicate's better reward
    assert len(merge(earlier, new, 100)) == 5  # margin 1: every distinct row
    assert len(merge(earlier, new, 2, 0.1)) == 2


def test_task_rows_teach_every_prompt_of_a_task_its_best_shortest_trees() -> None:
    long = "<BehaviorTree><Sequence><Action>a</Action><Action>b</Action></Sequence></BehaviorTree>"
    short = "<BehaviorTree><Sequence><Action>a</Action></Sequence></BehaviorTree>"
    worse = "<BehaviorTree><Sequence><Action>c</Action></Sequence></BehaviorTree>"
    kept = [
        {"prompt": "p1", "task": "x", "tree": long, "reward": 1.0, "success": 1.0},
        {"prompt": "p2", "task": "x", "tree": short, "reward": 0.999, "success": 1.0},
        {"prompt": "p2", "task": "x", "tree": worse, "reward": 0.9, "success": 0.75},
        {"prompt": "q1", "task": "y", "tree": worse, "reward": 0.5, "success": 0.75},
    ]
    pairs = (("p1", "x"), ("p2", "x"), ("p3", "x"), ("q1", "y"), ("q2", "y"))
    prompts = [Row(prompt=p, tree=short, style="layman", task=t) for p, t in pairs]
    rows = task_rows(kept, prompts, 1)
    assert [(r["prompt"], r["tree"]) for r in rows] == [
        ("p1", short), ("p2", short), ("p3", short), ("q1", worse), ("q2", worse)
    ]  # fmt: skip
    assert len(task_rows(kept, prompts, 2)) == 3 * 2 + 2 * 1 and task_rows(kept, prompts, 0) == kept


def test_row_prompts_add_wordings_to_the_sampled_ones_never_a_dev_prompt() -> None:
    cfg = AdaptConfig(tasks=(SPEC, "!good,scrap:source"))
    sampled = training_prompts(cfg)
    assert row_prompts(cfg, sampled, []) == sampled  # 0: the sampled prompts
    more = replace(cfg, row_prompts_per_style=6)
    dev = [sampled[-1]]
    rows = row_prompts(more, sampled[:-1], dev)
    texts = [r.prompt for r in rows]
    assert texts[: len(sampled) - 1] == [r.prompt for r in sampled[:-1]]
    assert len(set(texts)) == len(texts) and dev[0].prompt not in texts
    for task in cfg.tasks:  # each task gets more wordings than it was sampled on
        mine = [r for r in rows if r.task == task]
        assert len(mine) > 2 * len([r for r in sampled if r.task == task])
    assert not TEST_PROMPTS & set(texts)
    with pytest.raises(ConfigError, match="row_prompts_per_style"):
        AdaptConfig(tasks=(SPEC,), row_prompts_per_style=-1)


@pytest.mark.slow
def test_adapt_end_to_end_with_a_kill_and_resume(tmp_path: Path) -> None:
    pytest.importorskip("trl")
    from minions.cli import main

    out = tmp_path / "adapt"
    replay = _replay(tmp_path / "replay.jsonl")
    argv = [
        "train", "adapt", "-o", str(out), "--tasks", SPEC, "-k", "2", "--iterations", "1",
        "--max-tokens", "320", "--steps", "1000", "--seeds", "0,1", "--max-steps", "1",
        "--batch-size", "2", "--dev-trees", "0", "--replay", str(replay), "--replay-rows", "3",
        "--threshold", "0", "--min-success", "0.5", "--sample-batch", "2",
        "--search-generations", "1", "--search-children", "4", "--search-initial", "4",
    ]  # fmt: skip
    code = f"import sys; from minions.cli import main; sys.exit(main({argv!r}))"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL)
    samples = out / "iter-1" / "samples.jsonl"
    deadline = time.monotonic() + 600
    while not samples.is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.5)
    proc.kill()  # killed as soon as the samples are written: simulate, select and train remain
    proc.wait()
    assert samples.is_file()
    before = samples.read_bytes()
    assert main([*argv, "--resume"]) == 0
    assert samples.read_bytes() == before  # resumed, not sampled again
    table = json.loads((out / "iterations.json").read_text())
    (row,) = table["rows"]
    assert row["samples"] == len(before.splitlines()) and row["validity"] == 1.0
    drawn = [json.loads(x) for x in before.decode().splitlines()]
    assert {s["task"] for s in drawn} == {SPEC} and not {s["prompt"] for s in drawn} & TEST_PROMPTS
    kept = [json.loads(x) for x in (out / "iter-1" / "kept.jsonl").read_text().splitlines()]
    assert all(k["success"] >= 0.5 for k in kept)  # min_success, on the training seeds 0 and 1
    searched = json.loads((out / "iter-1" / "search.json").read_text())
    sampled = any(k.get("source") != "search" and k["success"] >= 1.0 for k in kept)
    assert searched["tasks"] == ([] if sampled else [SPEC])  # searched unless a sample always won
    assert row["distinct_per_task"][SPEC] >= 1
    if kept:  # a kept tree trains the model beside the replay
        trained = [json.loads(x) for x in (out / "iter-1" / "train.jsonl").read_text().splitlines()]
        assert sum(bool(r.get("replay")) for r in trained) == 3 == row["replay_rows"]
        meta = json.loads((out / "model" / "minions.json").read_text())
        assert meta["adapted_tasks"] == [SPEC]


def test_every_flag_says_what_its_field_means() -> None:
    import argparse

    from trainers.config import add_config_args, field_docs

    parser = argparse.ArgumentParser()
    add_config_args(parser, AdaptConfig)
    helps = {a.dest: a.help or "" for a in parser._actions}
    assert helps["min_success"].startswith("A kept tree must also succeed (the task's rule)")
    assert helps["min_success"].endswith("(default: 0.75)")  # the subclass's default
    assert "e.g. the start model's training set" in helps["replay"]  # not cut at "e.g."
    assert "``" not in helps["best_margin"] and "trainers.rft.merge" in helps["best_margin"]
    assert helps["lora_r"] == "(default: 8)"  # a group's field without a docstring
    assert "bitsandbytes" in helps["qlora"]  # a group's field's docstring
    assert field_docs(AdaptConfig)["env"] == field_docs(RFTConfig)["env"]
