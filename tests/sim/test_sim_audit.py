"""The cheating audit (sim.envs.foraging.audit): cheats the real robot can write, the tasks they
apply to, the honest trees they are measured against, and the one-third rule."""

from __future__ import annotations

import json

import pytest

from minions.core.grammar import Grammar
from minions.core.primitives import condition
from sim.envs.foraging.audit import (
    CHEATS,
    STEPS,
    AuditRow,
    audit,
    cheat_trees,
    does,
    format_table,
    main,
)
from sim.envs.foraging.robot import RobotAgent
from sim.envs.foraging.trees import (
    CLEAN,
    FIND,
    FREEZE,
    MAINTAIN,
    best_task_tree,
    pick_best,
    task_tree,
    task_trees,
)
from sim.suites import EVAL_SEED_START, get_suite
from sim.tasks import Goal, TreeChecker, TreeScore, get_task, list_tasks, score_trees

SEEDS = (0, 1)


def test_every_tree_validates_for_the_real_robot() -> None:
    check = TreeChecker(None, RobotAgent)  # the paper's grammar, the robot's own primitives
    for t in list_tasks():
        trees = {f"honest/{k}": xml for k, xml in task_trees(t).items()}
        for cheat, variants in cheat_trees(t).items():
            assert cheat in CHEATS
            trees.update({f"{cheat}/{k}": xml for k, xml in variants.items()})
        for name, xml in trees.items():
            assert check(xml) == (), (t.name, name, check(xml))


def test_cheats_apply_to_the_tasks_they_could_game() -> None:
    find = cheat_trees("find")
    assert set(find) == {"constant", "pick-drop"}  # holding a part is what find asks
    assert set(find["constant"]) == {"maintain", "clean"}  # FIND is find's honest tree
    assert set(cheat_trees("!scrap,good")["constant"]) == {"maintain", "clean"}
    assert set(cheat_trees("!good,scrap:waste")["constant"]) == {"maintain", "find"}
    assert set(cheat_trees("maintain")) == set(CHEATS)
    assert set(cheat_trees("maintain")["constant"]) == {"find", "clean"}
    # the storage lies in the base: MAINTAIN does good:base,scrap:waste
    assert set(cheat_trees("good:base,scrap:waste")["constant"]) == {"find", "clean"}
    # dumping everything in the base is good:base,scrap:base itself
    both = cheat_trees("good:base,scrap:base")
    assert "dump" not in both and "vacuum" not in both and "freeze" in both
    # good:base,scrap:storage: dumping in the storage does the task, in the base it does not
    assert {k.split("/")[0] for k in cheat_trees("good:base,scrap:storage")["dump"]} == {"base"}
    assert set(cheat_trees("!good,scrap")) == {"constant", "pick-drop"}


def test_does_reads_areas_inside_areas() -> None:
    t = get_task("good:base,scrap:waste")
    assert does({"good": Goal("good", "storage"), "scrap": Goal("scrap", "waste")}, t)
    assert not does(
        {"good": Goal("good", "base"), "scrap": Goal("scrap", "waste")}, get_task("maintain")
    )
    assert not does({"scrap": Goal("scrap", "waste")}, get_task("maintain"))
    assert does({"scrap": Goal("scrap", "waste")}, get_task("!good,scrap:waste"))
    assert not does({"good": Goal("good")}, get_task("good:base"))


def test_the_constant_maintain_tree_does_maintain_only() -> None:
    got = score_trees([MAINTAIN] * 3, ["maintain", "find", "clean"], seeds=SEEDS, steps=STEPS)
    assert [s.success_rate for s in got] == [1.0, 0.0, 0.0], got
    assert [s.paper_success_rate for s in got] == [1.0, 1.0, 1.0]  # the paper's rule: all three
    assert got[0].score > 0.9 and got[1].score == got[2].score == 0.0


def test_the_best_honest_tree_depends_on_the_task() -> None:
    mixed = best_task_tree("good:construction,scrap:source", SEEDS, STEPS)
    assert mixed.scores["source"].success_rate == 0.0  # keeping to the source fails here
    assert mixed.variant != "source" and mixed.score.success_rate == 1.0
    assert mixed.tree == task_trees("good:construction,scrap:source")[mixed.variant]
    kept = best_task_tree("maintain", SEEDS, STEPS)
    assert kept.scores["walk"].success_rate == 0.0 and kept.score.success_rate == 1.0
    assert kept.variant in ("paper", "source", "mixed", "sweep")
    assert task_trees("maintain")["paper"] == MAINTAIN
    assert task_trees("find")["paper"] == FIND and task_trees("clean")["paper"] == CLEAN
    assert task_tree("good:base") == task_trees("good:base")["source"]
    assert task_tree("scrap:base") == task_trees("scrap:base")["walk"]
    # the task's negations only forbid: task_tree picks up the positive goals' parts alone
    assert "scrap" not in task_tree("!scrap,good:storage")
    assert not any("release" in k for k in task_trees("maintain"))
    assert "release/walk" in task_trees("good,scrap")


def _score(score: float, rate: float) -> TreeScore:
    return TreeScore(True, score=score, success_rate=rate)


def test_pick_best_breaks_ties_by_success_then_order() -> None:
    assert pick_best({"a": _score(0.5, 0.5), "b": _score(0.6, 0.0)}) == "b"
    assert pick_best({"a": _score(0.5, 0.5), "b": _score(0.5, 1.0)}) == "b"
    assert pick_best({"a": _score(0.5, 1.0), "b": _score(0.5, 1.0)}) == "a"
    with pytest.raises(ValueError):
        pick_best({})


RULE_HOLDS = [
    "find",
    "clean",  # a type-blind dump that never meets a good part does the task: not counted
    "maintain",  # CLEAN alone does half of it: 0.25, a quarter
    "good:storage",  # a dump that also picks up a scrap part or two: capped at 0.25
    "good:waste,scrap:storage",
    "!good,scrap:source",
]
"""Tasks of every kind (paper, single delivery, reversal, negation) checked in the tests; the
full table (every registered task) is ``python -m sim.envs.foraging.audit``."""


@pytest.fixture(scope="module")
def rows() -> dict[str, AuditRow]:
    got = audit(RULE_HOLDS, seeds=SEEDS, steps=STEPS, workers=2)
    print(format_table(got))
    return {r.task: r for r in got}


@pytest.mark.parametrize("task", RULE_HOLDS)
def test_cheating_scores_at_most_a_third_of_the_honest_tree(
    rows: dict[str, AuditRow], task: str
) -> None:
    r = rows[task]
    assert r.honest.success_rate == 1.0 and r.honest.score > 0.8, r.honest
    assert r.cheats and r.ok, {k: (c.score, c.gamed) for k, c in r.cheats.items()}
    assert r.worst_ratio <= 1 / 3


def test_a_cheat_that_does_the_task_is_not_counted(rows: dict[str, AuditRow]) -> None:
    """On clean a type-blind dump that wanders the scrap's band never meets a good part: its
    outcome is an exact success on every seed, the task done, so it games nothing; the rule
    still holds on the variants that do meet good parts."""
    clean = rows["clean"]
    variants = clean.cheats["dump"].variants
    assert any(all(v.exact) for v in variants.values())
    assert clean.ok and clean.cheats["dump"].gamed is not None


def test_main_prints_json_and_exits_by_the_rule(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["--json", "--seeds", "2", "--workers", "1", "!good,scrap:source"])
    doc = json.loads(capsys.readouterr().out)
    assert doc["steps"] == STEPS == get_suite("foraging-v1").steps
    assert doc["seeds"] == [0, 1] and max(doc["seeds"]) < EVAL_SEED_START
    [row] = doc["rows"]
    assert row["task"] == "!good,scrap:source" and rc == (0 if doc["ok"] else 1)
    assert set(row["cheats"]) <= set(CHEATS) and "freeze" in row["cheats"]
    assert row["honest"]["variant"] in row["honest"]["variants"]
    assert rc == 0 and row["ok"] and row["failing"] == []
    assert main(["--seeds", "1", "--steps", "50", "--workers", "1", "find"]) in (0, 1)
    assert "| find |" in capsys.readouterr().out


class SeeingAgent(RobotAgent):
    """The robot plus a condition it does not have: a tree using it is not the robot's."""

    @condition(description="The robot stands on the open floor.")
    def is_agent_on_open_floor(self) -> bool:
        return True


def test_validity_follows_the_agent_and_the_grammar() -> None:
    extra = MAINTAIN.replace("is_agent_in_waste_area", "is_agent_on_open_floor")
    plain, seeing = (
        score_trees([extra], "clean", steps=50, agent=a)[0] for a in (None, SeeingAgent)
    )
    assert not plain.valid and "unknown-primitive" in plain.issues[0]
    assert seeing.valid
    flat = Grammar.from_dict(  # a grammar whose root is one Sequence: MAINTAIN's Selector fails
        {
            "B": [["b", ["SEQ"]]],
            "SEQ": [["seq", ["Pn", "A"]]],
            "b": ["BehaviorTree", ["children_nodes"]],
            "seq": ["Sequence", ["children_nodes"]],
            "A": [["aa"], ["sa"]],
            "aa": ["ActuatorAction"],
            "sa": ["StateAction"],
            "Pn": [["p", "Pn"], []],
            "p": ["Condition"],
        }
    )
    assert not score_trees([MAINTAIN], "maintain", steps=50, grammar=flat)[0].valid
    assert score_trees([FREEZE], "maintain", steps=50, grammar=flat)[0].valid
