"""Golden metrics: fixed trees and seeds in ``Foraging-v1`` give the metrics stored beside this
file, so a change of the dynamics (or of pymunk underneath) cannot pass unnoticed.

Datasets and rewards record the environment id with its version; metrics that change under the
same id would silently mix two worlds. When this fails on purpose, bump the version (register
``Foraging-v1``) and write a new golden file::

    PYTHONPATH=. python tests/sim/test_sim_golden.py --write   # writes GOLDEN for ENV

The sampled trees are stored in the file (not re-sampled), so a sampler change does not move
them. Only the raw metrics are compared: ``task_success`` / ``task_score`` are derived from them
by the tasks, which have tests of their own; a metric added later is not a change of these.
"""

from __future__ import annotations

import json
import sys
from importlib.metadata import version
from pathlib import Path
from typing import Any

import pytest

import sim
from minions.core.grammar import default_grammar
from minions.core.sampling import Sampler
from sim.envs.foraging.trees import CLEAN, FIND, MAINTAIN

GOLDEN = Path(__file__).parent / "golden" / "foraging-v1.json"
ENV = "Foraging-v1"
SEEDS = (0, 1)
STEPS = 300
DERIVED = ("task_success", "task_exact", "task_score")


def _metrics(tree: str, seed: int) -> dict[str, Any]:
    metrics = sim.simulate(tree, env=ENV, seed=seed, steps=STEPS)
    plain: dict[str, Any] = json.loads(json.dumps(metrics))  # tuples as lists, as stored
    return {k: v for k, v in plain.items() if k not in DERIVED}


def _write() -> None:
    trees = {"find": FIND, "clean": CLEAN, "maintain": MAINTAIN}
    # the first three sampled trees that move parts (most random trees move none)
    sampler = Sampler(default_grammar(), primitives=sim.RobotAgent)
    busy = (
        xml
        for xml in (s.tree.to_xml(pretty=False) for s in sampler.sample_many(200, seed=2024))
        if _metrics(xml, SEEDS[0])["pickup_events"] > 0
    )
    trees |= {f"sampled-{i}": next(busy) for i in range(3)}
    data = {
        "env": ENV,
        "steps": STEPS,
        "seeds": list(SEEDS),
        "pymunk": version("pymunk"),
        "trees": trees,
        "metrics": {name: [_metrics(t, s) for s in SEEDS] for name, t in trees.items()},
    }
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")


GOLDEN_DATA: dict[str, Any] = (
    json.loads(GOLDEN.read_text(encoding="utf-8")) if GOLDEN.exists() else {}
)  # a missing file fails test_golden_file_is_for_the_registered_env


def _same(want: Any, got: Any) -> bool:
    if isinstance(want, float) or isinstance(got, float):
        return isinstance(got, int | float) and got == pytest.approx(want, abs=2e-6)
    if isinstance(want, list):
        return isinstance(got, list) and len(want) == len(got) and all(map(_same, want, got))
    return bool(want == got)


def test_golden_file_is_for_the_registered_env() -> None:
    assert GOLDEN_DATA["env"] in sim.list_envs(), (
        f"{GOLDEN_DATA['env']} is no longer registered: write a golden file for the new version"
    )
    assert (GOLDEN_DATA["steps"], tuple(GOLDEN_DATA["seeds"])) == (STEPS, SEEDS)
    assert set(GOLDEN_DATA["trees"]) == {"find", "clean", "maintain"} | {
        f"sampled-{i}" for i in range(3)
    }


@pytest.mark.parametrize("name", sorted(GOLDEN_DATA.get("trees", ())))
def test_metrics_equal_the_golden_ones(name: str) -> None:
    tree = GOLDEN_DATA["trees"][name]
    for seed, want in zip(SEEDS, GOLDEN_DATA["metrics"][name], strict=True):
        got = _metrics(tree, seed)
        changed = {
            key: (value, got.get(key, "<missing>"))
            for key, value in want.items()
            if not _same(value, got.get(key))
        }
        assert not changed, (
            f"{ENV} metrics of tree {name!r}, seed {seed}, changed (golden, now): {changed}. "
            f"The dynamics or pymunk (golden: {GOLDEN_DATA['pymunk']}, now: "
            f"{version('pymunk')}) changed: bump the environment version (register "
            "Foraging-v1, keep datasets apart) and write its golden file with "
            "`PYTHONPATH=. python tests/sim/test_sim_golden.py --write`."
        )


def test_the_trees_do_the_work_they_are_pinned_for() -> None:
    # a golden file of trees that do nothing would pin nothing
    metrics = GOLDEN_DATA["metrics"]
    assert all(m["good_parts_picked_up"] > 0 for m in metrics["find"])
    assert all(m["scrap_parts_in_waste"] > 0 for m in metrics["clean"])
    assert all(m["good_parts_in_storage"] > 0 for m in metrics["maintain"])
    assert all(metrics[f"sampled-{i}"][0]["pickup_events"] > 0 for i in range(3))


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/sim/test_sim_golden.py --write")
    _write()
    print(f"wrote {GOLDEN}")
