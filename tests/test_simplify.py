"""Simulator-checked simplification of trees (``trainers.datasets.simplify``) and its uses: the
adapt loop's kept trees and ``minions dataset simplify``. Real simulations of the zones world."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from minions import ConfigError, default_grammar, parse_xml, primitives_of, to_xml
from minions.cli import main
from sim.envs.zones.robot import ZoneRobot
from trainers.config import AdaptConfig
from trainers.datasets.mutate import Mutator
from trainers.datasets.simplify import edits, simplify, simplify_rows
from trainers.rft import simplify_kept

pytestmark = pytest.mark.slow

ENV = "Zones-v0"
SEEDS = (0, 1)
GOOD = (
    "<BehaviorTree><Sequence><StateAction>state_seek_north_zone</StateAction></Sequence>"
    "</BehaviorTree>"
)
# the same behaviour with children that change nothing: a Selector around it, and branches after a
# state action (which succeeds, so a Selector never reaches them)
PADDED = (
    "<BehaviorTree><Selector><Sequence><StateAction>state_seek_north_zone</StateAction>"
    "</Sequence><Sequence><Condition>is_beacon_visible</Condition>"
    "<StateAction>state_flee_hazard</StateAction></Sequence><Sequence>"
    "<Condition>is_alone</Condition><StateAction>state_follow_wall</StateAction></Sequence>"
    "</Selector></BehaviorTree>"
)


def _mutator() -> Mutator:
    return Mutator(default_grammar(), primitives_of(ZoneRobot))


def test_edits_delete_a_child_or_unwrap_a_single_child_and_stay_valid() -> None:
    tree = parse_xml(PADDED)
    found = {to_xml(e, pretty=False) for e in edits(tree, _mutator())}
    assert found and all(_mutator().valid(parse_xml(x)) for x in found)
    assert all(parse_xml(x).size < tree.size for x in found)
    # deleting the Selector's later branches, and the Selector's one Sequence unwrapped
    assert any(x.count("<Sequence>") == 2 for x in found)
    one = (
        "<BehaviorTree><Selector><Sequence><StateAction>state_random_walk</StateAction>"
        "</Sequence></Selector></BehaviorTree>"
    )
    unwrapped = {to_xml(e, pretty=False) for e in edits(parse_xml(one), _mutator())}
    assert (
        "<BehaviorTree><Sequence><StateAction>state_random_walk</StateAction></Sequence>"
        "</BehaviorTree>" in unwrapped
    )


def test_simplify_removes_what_changes_nothing_and_keeps_success() -> None:
    [done] = simplify([("aggregate:north", PADDED)], env=ENV, seeds=SEEDS, progress=False)
    assert done.changed and done.rounds >= 1
    assert done.nodes < done.original_nodes == parse_xml(PADDED).size
    assert done.success_rate >= done.original_success_rate == 1.0
    assert done.score >= done.original_score - 0.02
    assert len(done.metrics) == len(SEEDS) and done.seeds == SEEDS
    # already minimal: nothing to cut
    [same] = simplify([("aggregate:north", GOOD)], env=ENV, seeds=SEEDS, progress=False)
    assert not same.changed and same.nodes == same.original_nodes


def test_a_cut_that_loses_the_task_is_refused() -> None:
    # patrol the east zone: seek it, and move away from a near neighbour; each of the three leaves
    # is needed (without one the robots only gather, or leave the zone), so nothing is cut
    cover = (
        "<BehaviorTree><Sequence><StateAction>state_seek_east_zone</StateAction>"
        "<Condition>is_neighbour_near</Condition>"
        "<StateAction>state_move_away_from_neighbours</StateAction></Sequence></BehaviorTree>"
    )
    [done] = simplify([("cover:east", cover)], env=ENV, seeds=(2, 3), tolerance=0.0, progress=False)
    assert done.success_rate == 1.0 and not done.changed and done.rounds == 0


def test_bad_trees_come_back_unchanged_and_bad_settings_are_refused() -> None:
    broken = "<BehaviorTree><Sequence>"
    unknown = "<BehaviorTree><Sequence><StateAction>fly</StateAction></Sequence></BehaviorTree>"
    out = simplify(
        [("aggregate:north", broken), ("aggregate:north", unknown)],
        env=ENV,
        seeds=SEEDS,
        progress=False,
    )
    assert [o.xml for o in out] == [broken, unknown]
    assert all(o.rounds == 0 and not o.changed and o.nodes == 0 for o in out)
    with pytest.raises(ConfigError, match="evaluation seeds"):
        simplify([("aggregate:north", GOOD)], env=ENV, seeds=(1_000_000,), progress=False)
    with pytest.raises(ConfigError, match="tolerance"):
        simplify([("aggregate:north", GOOD)], env=ENV, tolerance=-1, progress=False)
    with pytest.raises(ConfigError, match="unknown environment"):
        simplify([("aggregate:north", GOOD)], env="Nowhere-v0", progress=False)


def test_rows_get_the_simplified_tree_and_its_metrics_and_are_deduplicated() -> None:
    base = {"task": "aggregate:north", "style": "layman", "prompt": "Go north.", "seeds": [9]}
    rows = [
        {**base, "tree": PADDED, "metrics": [{}], "nodes": 9},
        {**base, "tree": GOOD, "metrics": [{}], "nodes": 3},  # the same row once simplified
        {"task": None, "tree": PADDED, "prompt": "x"},  # no task: passes as it is
    ]
    out, done = simplify_rows(rows, env=ENV, seeds=SEEDS, progress=False)
    assert len(out) == 2
    first = out[0]
    assert first["tree"] == GOOD and first["simplified_from"] == PADDED
    assert first["seeds"] == list(SEEDS) and len(first["metrics"]) == 2
    assert first["nodes"] == 3 and first["success_rate"] == 1.0
    assert out[1] == rows[2]
    assert len(done) == 2


def test_the_adapt_loop_simplifies_what_it_keeps() -> None:
    cfg = AdaptConfig(
        tasks=("aggregate:north",), env=ENV, seeds=SEEDS, steps=600, output_dir="unused"
    )
    kept = [
        {"task": "aggregate:north", "prompt": "p", "tree": PADDED, "reward": 1.0, "success": 1.0}
    ]
    [row] = simplify_kept(kept, cfg, progress=False)
    assert row["tree"] == GOOD and row["simplified_from"] == PADDED
    assert row["success"] >= cfg.min_success and row["prompt"] == "p"
    off = AdaptConfig(
        tasks=("aggregate:north",), env=ENV, seeds=SEEDS, output_dir="unused", simplify=False
    )
    assert simplify_kept(kept, off, progress=False) == kept
    with pytest.raises(ConfigError, match="simplify_tolerance"):
        AdaptConfig(tasks=("find",), output_dir="unused", simplify_tolerance=2.0)


def test_the_command_writes_rows_resumes_and_refuses_to_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "rows.jsonl"
    row = {"task": "aggregate:north", "style": "layman", "prompt": "Go north.", "tree": PADDED}
    src.write_text(json.dumps(row) + "\n")
    out = tmp_path / "out.jsonl"
    argv = ["dataset", "simplify", str(src), "-o", str(out), "--env", ENV, "--seeds", "0,1"]
    assert main([*argv, "--quiet"]) == 0
    [written] = [json.loads(line) for line in out.read_text().splitlines()]
    assert written["tree"] == GOOD
    assert "1 trees simplified" in capsys.readouterr().err
    cache = tmp_path / "out.jsonl.sims.jsonl"
    simulated = len(cache.read_text().splitlines())
    assert main([*argv, "--quiet"]) == 2
    assert "exists; pass --resume" in capsys.readouterr().err
    assert main([*argv, "--quiet", "--resume"]) == 0  # every simulation from the cache
    assert len(cache.read_text().splitlines()) == simulated
    assert [json.loads(line) for line in out.read_text().splitlines()] == [written]
    bad = ["dataset", "simplify", str(src), "-o", str(tmp_path / "b.jsonl"), "--seeds", "1000000"]
    assert main(bad) == 2
    assert "evaluation" in capsys.readouterr().err


def test_the_recipe_writes_simplified_rows_that_resimulate_to_their_numbers(tmp_path: Path) -> None:
    from sim.tasks import score_trees

    argv = [
        "dataset", "recipe", "default", "--env", ENV, "--steps", "300", "--initial", "40",
        "--generations", "1", "--children", "4", "--trees", "2", "--prompts", "1", "--dev", "",
        "--from-scratch", "--quiet",
    ]  # fmt: skip
    assert main([*argv, "-o", str(tmp_path / "plain")]) == 0
    assert main([*argv, "-o", str(tmp_path / "simple"), "--simplify"]) == 0

    def rows(name: str) -> list[dict[str, object]]:
        text = (tmp_path / name / "train.jsonl").read_text()
        return [json.loads(line) for line in text.splitlines()]

    plain, simple = rows("plain"), rows("simple")
    assert simple and sum(int(r["nodes"]) for r in simple) < sum(int(r["nodes"]) for r in plain)
    summary = json.loads((tmp_path / "simple" / "search.json").read_text())
    assert summary["recipe"]["simplify"] is True
    row = min(simple, key=lambda r: float(r["score"]))  # type: ignore[arg-type]
    [again] = score_trees(
        [str(row["tree"])], str(row["task"]), env=ENV, seeds=row["seeds"], steps=300, workers=1
    )
    assert round(again.score, 6) == row["score"] and again.success_rate == row["success_rate"]
