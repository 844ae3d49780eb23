"""Hand-written trees reach their tasks' metrics; a frozen swarm scores nothing; the reward."""

from __future__ import annotations

import pytest

from sim import simulate, task_score, task_success
from sim.tasks import TASKS, extract_xml, make_reward, reward
from sim.trees import CLEAN, FIND, FREEZE, MAINTAIN

SEEDS = range(6)


@pytest.mark.parametrize(
    ("task", "xml", "steps"),
    [
        ("find", FIND, 500),
        ("clean", CLEAN, 1000),
        ("maintain", MAINTAIN, 1000),
    ],
)
def test_hand_written_trees_reach_their_metrics(task: str, xml: str, steps: int) -> None:
    runs = [simulate(xml, seed=seed, steps=steps) for seed in SEEDS]
    wins = sum(m["task_success"][task] for m in runs)
    assert wins >= len(runs) - 1, [m["task_success"] for m in runs]
    assert sum(m["task_score"][task] > 0.5 for m in runs) >= len(runs) - 1


def test_maintain_is_solved_like_the_reference_tree() -> None:
    """The reference's hand-written maintain tree: 10 good in storage, 8–9 scrap in waste."""
    runs = [simulate(MAINTAIN, seed=seed) for seed in SEEDS]
    assert sum(m["good_parts_in_storage"] >= 9 for m in runs) >= len(runs) - 1
    assert sum(m["scrap_parts_in_waste"] >= 7 for m in runs) >= len(runs) - 1


def test_frozen_swarm_scores_nothing() -> None:
    for seed in (0, 1):
        m = simulate(FREEZE, seed=seed, steps=300)
        assert not any(m["task_success"].values())
        assert all(v == 0.0 for v in m["task_score"].values())
        assert m["good_parts_picked_up"] == m["scrap_parts_picked_up"] == 0
        assert m["total_parts_placed"] == 0 and m["agents_frozen"] == 10


def test_success_and_score_shapes() -> None:
    m = simulate(FIND, seed=0, steps=300)
    assert set(m["task_success"]) == set(TASKS) == set(m["task_score"])
    assert all(0.0 <= v <= 1.0 for v in m["task_score"].values())
    assert task_success(m) == m["task_success"] and task_score(m) == m["task_score"]
    empty = {"n_parts": 20}
    assert task_score(empty) == {"find": 0.0, "clean": 0.0, "maintain": 0.0}
    full = {
        "n_parts": 20,
        "good_parts_picked_up": 10,
        "scrap_parts_picked_up": 10,
        "good_parts_in_storage": 10,
        "scrap_parts_in_waste": 10,
        "good_progress_to_storage": 1.0,
        "scrap_progress_to_waste": 1.0,
    }
    assert task_score(full) == {"find": 1.0, "clean": 1.0, "maintain": 1.0}
    assert all(task_success(full).values())


def test_score_rewards_carrying_toward_the_target() -> None:
    base = {"n_parts": 20, "scrap_parts_picked_up": 2}
    nearer = task_score({**base, "scrap_progress_to_waste": 0.5})["clean"]
    assert nearer > task_score(base)["clean"] > 0


def test_reward_has_trl_shape_and_never_raises() -> None:
    chat = [{"role": "assistant", "content": f"Here it is:\n{MAINTAIN}\nDone."}]
    got = reward(
        [
            MAINTAIN,
            "not xml at all",
            "<BehaviorTree><Condition>kill</Condition></BehaviorTree>",
            chat,
            None,
            42,
            "<BehaviorTree><Sel",
        ],
        task=["maintain"] * 7,
    )
    assert len(got) == 7
    assert got[0] > 0.5 and got[3] == got[0]
    assert got[1:3] == [0.0, 0.0] and got[4:] == [0.0, 0.0, 0.0]
    find = make_reward("find", steps=300, seeds=(0, 1))
    assert find([FIND, FREEZE])[0] > 0.0 == find([FREEZE])[0]
    tree = "<BehaviorTree>x</BehaviorTree>"
    assert extract_xml(f"junk {tree} tail") == tree
    with pytest.raises(ValueError, match="unknown task"):
        make_reward("fly")
