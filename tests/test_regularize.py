"""Sibling tasks get trees built from each other's, where the simulator says they do as well
(:mod:`trainers.datasets.regularize`): renamed within a family, composed from a goal's branch."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from minions import ConfigError, parse_xml, to_xml
from trainers.datasets.regularize import (
    branches,
    compose,
    regularize,
    regularize_rows,
    rename,
    renaming,
    shape,
)

ENV = "Zones-v0"


def _bt(body: str) -> str:
    return f"<BehaviorTree>{body}</BehaviorTree>"


def _seq(*leaves: str) -> str:
    return "<Sequence>" + "".join(leaves) + "</Sequence>"


def _c(name: str) -> str:
    return f"<Condition>{name}</Condition>"


def _s(name: str) -> str:
    return f"<StateAction>{name}</StateAction>"


def _a(name: str) -> str:
    return f"<ActuatorAction>{name}</ActuatorAction>"


COVER_WEST = _bt(
    "<Selector>"
    + _seq(_c("is_neighbour_near"), _s("state_move_away_from_neighbours"))
    + _seq(_c("is_in_west_zone"), _s("state_flee_hazard"))
    + _s("state_seek_west_zone")
    + "</Selector>"
)
COVER_NORTH = _bt(  # searched alone: a beacon branch no prompt names
    "<Selector>"
    + _seq(_c("is_at_beacon"), _a("stop"))
    + _seq(
        _s("state_seek_north_zone"), _c("is_neighbour_near"), _s("state_move_away_from_neighbours")
    )
    + "</Selector>"
)
AGG_NORTH = _bt(_seq(_s("state_seek_north_zone")))
AGG_NORTH_AVOID = _bt(
    _seq(_s("state_seek_north_zone"), _c("is_near_hazard"), _s("state_flee_hazard"))
)
AGG_SOUTH_AVOID = _bt(
    _seq(_s("state_seek_south_zone"), _c("is_near_hazard"), _s("state_flee_hazard"))
)
DISPERSE_AVOID = _bt(  # the only tree here whose hazard branch names no other goal
    "<Selector>"
    + _seq(_c("is_near_hazard"), _s("state_flee_hazard"))
    + _seq(_s("state_move_away_from_neighbours"))
    + "</Selector>"
)
PAIRS = [
    ("disperse,avoid:hazard", DISPERSE_AVOID),
    ("cover:west", COVER_WEST),
    ("cover:north", COVER_NORTH),
    ("aggregate:north", AGG_NORTH),
    ("aggregate:north,avoid:hazard", AGG_NORTH_AVOID),
    ("aggregate:south,avoid:hazard", AGG_SOUTH_AVOID),
]


def test_families_and_renaming() -> None:
    assert shape("cover:north,avoid:hazard") == (("cover", True), ("avoid", True))
    assert renaming("cover:north", "cover:south") == {"north": "south"}
    assert renaming("cover:north,avoid:hazard", "cover:east,avoid:hazard") == {"north": "east"}
    assert renaming("cover:north", "aggregate:north") is None  # another family
    assert renaming("disperse", "disperse") == {}
    assert renaming("a:x,b:x", "a:y,b:z") is None  # one argument cannot become two
    assert renaming("a:x,b:x", "a:x,b:z") is None  # nor stay and change at once
    assert renaming("a:x,b:y", "a:y,b:x") == {"x": "y", "y": "x"}  # a swap is one renaming
    names = {"is_in_north_zone", "is_in_south_zone", "state_seek_south_zone", "stop"}
    tree = parse_xml(_bt(_seq(_c("is_in_north_zone"), _a("stop"))))
    out = rename(tree, {"north": "south"}, names)
    assert out is not None and to_xml(out, pretty=False) == _bt(
        _seq(_c("is_in_south_zone"), _a("stop"))
    )
    assert rename(tree, {"north": "home"}, names) is None  # is_in_home_zone is no primitive
    piece = parse_xml(_bt(_seq(_c("is_near_hazard"), _s("state_flee_hazard")))).children[0]
    both = compose(piece, parse_xml(COVER_WEST))
    assert len(branches(both)) == 4 and branches(both)[0] == piece


def test_siblings_get_one_tree_that_does_each_task_as_well() -> None:
    done = regularize(PAIRS, env=ENV, workers=1)
    assert set(done) == {name for name, _ in PAIRS}
    for d in done.values():  # never worse than the task's own tree on the training seeds
        assert d.success_rate >= d.original_success_rate
        assert d.score >= d.original_score - 0.02
        assert d.seeds == (0, 1, 2, 3) and len(d.metrics) == 4
    north = done["cover:north"]
    assert north.source == "renamed from cover:west"
    assert north.xml == COVER_WEST.replace("west", "north")
    assert not done["cover:west"].changed
    avoid = done["aggregate:north,avoid:hazard"]
    assert avoid.source == "composed: aggregate:north + the avoid:hazard branch"
    assert avoid.xml == _bt(
        "<Selector>"
        + _seq(_c("is_near_hazard"), _s("state_flee_hazard"))
        + _seq(_s("state_seek_north_zone"))
        + "</Selector>"
    )
    # aggregate:south alone is not in the rows: its avoid task takes the composed sibling's tree
    south = done["aggregate:south,avoid:hazard"]
    assert south.source.startswith("renamed from aggregate:north,avoid:hazard (composed")
    assert south.xml == avoid.xml.replace("north", "south")


def test_rows_get_their_tasks_new_tree_and_bad_rows_pass(tmp_path: Path) -> None:
    rows = [
        {"prompt": "Sweep the north zone.", "task": "cover:north", "tree": COVER_NORTH},
        {"prompt": "Patrol the top zone.", "task": "cover:north", "tree": COVER_NORTH},
        {"prompt": "Sweep the west zone.", "task": "cover:west", "tree": COVER_WEST},
        {"prompt": "Broken.", "task": "cover:west", "tree": "<BehaviorTree><Sequence>"},
        {"prompt": "Unknown.", "task": "cover:west", "tree": _bt(_seq(_s("dance")))},
        {"prompt": "no task", "tree": COVER_NORTH},
        {"prompt": "no tree", "task": "cover:north"},
        {"prompt": "Sweep the west zone.", "task": "cover:west", "tree": COVER_WEST},  # a repeat
    ]
    new, done = regularize_rows(rows, env=ENV, workers=1)
    assert [r["prompt"] for r in new] == [r["prompt"] for r in rows]
    assert new[0]["tree"] == new[1]["tree"] == done["cover:north"].xml != COVER_NORTH
    assert new[0]["regularized_from"] == COVER_NORTH
    assert new[0]["regularized"] == "renamed from cover:west"
    assert new[2:] == rows[2:]  # unchanged, malformed and unknown-primitive rows as they were


def test_bad_settings_and_evaluation_seeds_are_refused() -> None:
    with pytest.raises(ConfigError, match="tolerance"):
        regularize(PAIRS, env=ENV, tolerance=-1)
    with pytest.raises(ConfigError, match="at least one seed"):
        regularize(PAIRS, env=ENV, seeds=())
    with pytest.raises(ConfigError, match="unknown environment"):
        regularize(PAIRS, env="Nowhere-v9")
    with pytest.raises(ConfigError, match="evaluation"):
        regularize(PAIRS, env=ENV, seeds=(1_000_000,), workers=1)


def test_cli_writes_resumes_and_refuses_to_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from minions.cli import main

    src = tmp_path / "rows.jsonl"
    src.write_text(
        "".join(
            json.dumps({"prompt": f"p{i}", "task": t, "tree": x}) + "\n"
            for i, (t, x) in enumerate(PAIRS)
        )
    )
    out = tmp_path / "reg.jsonl"
    args = ["dataset", "regularize", str(src), "-o", str(out), "--env", ENV, "--workers", "1"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "cover:north: renamed from cover:west" in err and "6 rows -> 6 rows" in err
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert rows[2]["tree"] == COVER_WEST.replace("west", "north")
    cache = out.with_name(out.name + ".sims.jsonl")
    assert cache.is_file()
    assert main(args) == 2  # exists: refused without --resume
    assert "pass --resume" in capsys.readouterr().err
    before = cache.stat().st_size
    assert main([*args, "--resume"]) == 0
    assert cache.stat().st_size == before  # every simulation came from the cache
    assert [json.loads(line) for line in out.read_text().splitlines()] == rows


def test_the_adapt_loop_shares_trees_before_it_trains_when_asked() -> None:
    from trainers.config import AdaptConfig
    from trainers.rft import regularized

    rows = [{"prompt": f"p{i}", "task": t, "tree": x} for i, (t, x) in enumerate(PAIRS)]
    rows.append({"prompt": "old", "task": "cover:north", "tree": COVER_NORTH, "replay": True})
    cfg = AdaptConfig(
        tasks=("cover:north",), env=ENV, output_dir="unused", steps=600, regularize=True
    )
    out = regularized(cfg, rows)
    north = [r for r in out if r["task"] == "cover:north"]
    assert [r["prompt"] for r in north] == ["p2", "old"] and north[1]["replay"]
    assert {r["tree"] for r in north} == {COVER_WEST.replace("west", "north")}
    off = AdaptConfig(tasks=("cover:north",), env=ENV, output_dir="unused")
    assert not off.regularize and regularized(off, rows) == rows
