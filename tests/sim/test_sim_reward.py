"""The reward the trainer optimises: only valid trees score, delivery dominates, crashes stay
contained, and the trl shape."""

from __future__ import annotations

import os

import pytest

from minions.core.errors import ConfigError, ExecutionError
from minions.core.primitives import condition
from minions.core.tree import parse_xml, to_xml
from sim.envs.foraging.robot import RobotAgent
from sim.envs.foraging.trees import CLEAN, FIND, FREEZE, MAINTAIN
from sim.tasks import (
    TreeScore,
    completion_text,
    get_task,
    make_reward,
    reward,
    score_trees,
)

COMPACT = to_xml(parse_xml(MAINTAIN), pretty=False)
SEQ_IN = "<Sequence><Condition>is_good_part_detected</Condition>"
SELECTOR_IN_SEQUENCE = (
    f"<BehaviorTree><Selector>{SEQ_IN}<Selector>{SEQ_IN}<ActuatorAction>pick_up_part"
    "</ActuatorAction></Sequence></Selector><ActuatorAction>pick_up_part</ActuatorAction>"
    "</Sequence></Selector></BehaviorTree>"
)


@pytest.mark.parametrize(
    ("completion", "why"),
    [
        (f"Here is the tree:\n{MAINTAIN}", "text before the tree"),
        (f"{MAINTAIN}\nI hope this helps!", "malformed XML"),
        (f"```xml\n{MAINTAIN}\n```", "text before the tree"),
        (MAINTAIN + CLEAN, "malformed XML"),  # two roots
        (SELECTOR_IN_SEQUENCE, "unexpected-node"),  # the grammar has no Selector in a Sequence
        (MAINTAIN.replace("pick_up_part", "teleport_part"), "unknown-primitive"),
        (MAINTAIN.replace("<Condition>is_agent_in_source_area", "<Condition>drop_part"), "wrong"),
        ("<BehaviorTree><StateAction>state_random_walk</StateAction></BehaviorTree>", "missing"),
        (f"<!-- a comment -->{MAINTAIN}", "comments"),
        (f'<?xml version="1.0"?>{MAINTAIN}', "declarations"),
        ('<!DOCTYPE x [<!ENTITY a "b">]>' + MAINTAIN, "comments, CDATA and declarations"),
        (MAINTAIN[:-20], "malformed XML"),
        ("", "text before the tree"),
        ("   \n ", "text before the tree"),
        (None, "not text"),
        (42, "not text"),
        ([{"role": "assistant", "content": "Sure! " + MAINTAIN}], "text before the tree"),
    ],
)
def test_anything_but_one_valid_tree_scores_zero(completion: object, why: str) -> None:
    [got] = score_trees([completion_text(completion)], "maintain", steps=50)
    assert not got.valid and got.score == 0.0 and got.success_rate == 0.0, got
    assert got.metrics == () and why in " ".join(got.issues), got.issues
    assert make_reward("maintain", steps=50)([completion]) == [0.0]


def test_the_tree_alone_scores_with_whitespace_around_it() -> None:
    rows = [MAINTAIN, f"\n\n  {COMPACT}\n ", [{"role": "assistant", "content": COMPACT}]]
    got = reward(rows, task=["maintain"] * 3)
    assert got[0] == got[1] == got[2] > 0.5


def test_score_trees_returns_metrics_per_seed() -> None:
    got = score_trees([MAINTAIN, FIND], ["maintain", "find"], seeds=(0, 1, 2), steps=300)
    for s, name in zip(got, ["maintain", "find"], strict=True):
        assert isinstance(s, TreeScore) and s.valid and s.task == name and s.seeds == (0, 1, 2)
        assert len(s.scores) == len(s.metrics) == 3 and not s.errors
        assert s.score == pytest.approx(sum(s.scores) / 3, abs=1e-6)
        t = get_task(name)
        assert s.scores == tuple(t.score(m) for m in s.metrics)
        assert s.success_rate == sum(t.exact_success(m) for m in s.metrics) / 3
        assert s.exact == tuple(t.exact_success(m) for m in s.metrics)
        assert s.paper == tuple(t.paper_success(m) for m in s.metrics)
        assert [m["seed"] for m in s.metrics] == [0, 1, 2] and s.metrics[0]["steps"] == 300
    assert got[0].metrics[0] != got[0].metrics[1]  # seeds differ
    # scores do not depend on the batch: alone, with other trees, with other seeds
    alone = score_trees([MAINTAIN], "maintain", seeds=(1,), steps=300)[0]
    assert alone.metrics[0] == got[0].metrics[1] and alone.scores[0] == got[0].scores[1]
    import json

    json.dumps([s.to_dict() for s in got])


def test_bad_arguments_are_clear() -> None:
    with pytest.raises(ConfigError, match="2 tasks for 3 trees"):
        score_trees([FIND] * 3, ["find", "clean"])
    with pytest.raises(ConfigError, match="seeds must be a non-empty"):
        score_trees([FIND], "find", seeds=())
    with pytest.raises(ConfigError, match="unknown area 'moon'"):
        make_reward("good:moon")
    with pytest.raises(ConfigError, match="the task column has 1 rows for 2"):
        reward([FIND, FIND], task=["find"])


def test_the_reward_has_trl_shape() -> None:
    r = make_reward(seeds=(0, 1), steps=300)
    assert r.__name__ == "sim_reward_task"
    rows = [FIND, CLEAN, MAINTAIN, "nonsense"]
    got = r(rows, prompts=["p"] * 4, task=["find", "clean", "good:storage,scrap:waste", "find"])
    assert len(got) == 4 and all(isinstance(x, float) for x in got)
    assert got[0] > 0.5 and got[1] > 0.5 and got[2] > 0.5 and got[3] == 0.0
    assert [s.task for s in r.last] == ["find", "clean", "maintain", "find"]
    assert len(r.last[0].metrics) == 2  # the metrics beside the score, for logs and datasets
    fixed = make_reward("find", steps=300)
    assert fixed.__name__ == "sim_reward_find"
    assert fixed([FIND, FREEZE], task=["clean", "clean"])[0] > 0.0 == fixed([FREEZE])[0]
    assert reward([]) == []


class CrashAgent(RobotAgent):
    """A robot with a condition that crashes its simulation."""

    @condition(description="Crashes the simulation.")
    def is_crashing(self) -> bool:
        raise ExecutionError("boom")


CRASHING = MAINTAIN.replace("is_agent_in_waste_area", "is_crashing")


@pytest.mark.parametrize("workers", [1, 2])
def test_one_crashing_simulation_loses_nothing_else(workers: int) -> None:
    trees = [MAINTAIN, CRASHING, CLEAN] * 4
    got = score_trees(trees, "maintain", seeds=(0, 1), steps=200, agent=CrashAgent, workers=workers)
    ok = score_trees([MAINTAIN, CLEAN], "maintain", seeds=(0, 1), steps=200)
    for k, s in enumerate(got):
        assert s.valid
        if k % 3 == 1:
            assert s.score == 0.0 and s.scores == (0.0, 0.0) and len(s.errors) == 2
            assert "seed 0: ExecutionError" in s.errors[0] and "boom" in s.errors[0]
            assert "boom" in s.metrics[0]["error"]
        else:
            assert not s.errors and s.scores == ok[0 if k % 3 == 0 else 1].scores


PARENT = os.getpid()


class KillerAgent(RobotAgent):
    """A robot with a condition that kills the worker process it runs in (a hard crash)."""

    @condition(description="Kills the process.")
    def is_killing(self) -> bool:
        if os.getpid() == PARENT:  # never the test process itself
            raise ExecutionError("would kill the test process")
        os._exit(3)


def test_a_dead_worker_loses_only_its_own_simulations() -> None:
    killing = MAINTAIN.replace("is_agent_in_waste_area", "is_killing")
    trees = [MAINTAIN, killing, CLEAN] * 3
    got = score_trees(trees, "maintain", seeds=(0, 1), steps=100, agent=KillerAgent, workers=2)
    ok = score_trees([MAINTAIN, CLEAN], "maintain", seeds=(0, 1), steps=100)
    for k, s in enumerate(got):
        if k % 3 == 1:
            assert s.score == 0.0 and len(s.errors) == 2 and "BrokenProcessPool" in s.errors[0]
        else:
            assert not s.errors and s.scores == ok[0 if k % 3 == 0 else 1].scores


def test_duplicates_run_once_and_keep_their_own_metrics() -> None:
    got = score_trees([MAINTAIN, f"  {COMPACT}\n", MAINTAIN], "maintain", steps=200)
    assert got[0].metrics == got[1].metrics == got[2].metrics
    assert got[0].metrics[0] is not got[2].metrics[0]
    got[0].metrics[0]["parts_dropped_in_base"].append(99)
    assert 99 not in got[2].metrics[0]["parts_dropped_in_base"]
