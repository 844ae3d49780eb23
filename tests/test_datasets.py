"""Datasets (issue 9): prompts, leakage, search, Method A, filters, rows, resume, check, stats."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sim
import sim.envs.foraging.trees
from minions import ConfigError, Validator, condition, default_grammar, describe, parse_xml
from minions.cli import main
from sim.envs.foraging.env import ForagingEnv
from trainers.datasets import leakage, tasks
from trainers.datasets.check import check_files
from trainers.datasets.filters import Filter, Rule
from trainers.datasets.hindsight import implies, labels
from trainers.datasets.io import JsonlWriter, read_rows
from trainers.datasets.method_a import method_a
from trainers.datasets.recipe import Recipe, search_rows, split_tasks
from trainers.datasets.rows import RowChecker
from trainers.datasets.search import Search, SearchConfig
from trainers.datasets.templates import STYLES, task_prompts

TINY = SearchConfig(
    steps=250, seeds=(0,), final_seeds=(1, 2), initial=40, generations=2, children=6, keep=2
)


class SortingRobot(sim.RobotAgent):
    """A robot defined only here, with a primitive the library's robot lacks."""

    @condition(
        description="Checks whether the robot carries any part.",
        technical="the agent is carrying a part",
        spoonfed="If you are carrying a part",
    )
    def is_agent_holding_any_part(self) -> bool:
        return self.is_agent_holding_good_part() or self.is_agent_holding_scrap_part()


class SortingEnv(ForagingEnv):
    """An environment defined only here: a small arena for the sorting robot."""

    agent_class = SortingRobot


class CrashyEnv(ForagingEnv):
    """Every simulation of a tree that drops a part fails."""

    @classmethod
    def run_many(cls, jobs: Any, params: Any) -> list[Any]:
        out = ForagingEnv.run_many.__func__(cls, jobs, params)  # type: ignore[attr-defined]
        return [
            RuntimeError("boom") if "drop_part" in str(tree) else result
            for (tree, _), result in zip(jobs, out, strict=True)
        ]


@pytest.fixture(scope="module", autouse=True)
def _envs() -> Any:
    from sim import tasks as sim_tasks

    sim.register("Sorting-v0", SortingEnv, replace=True, agents=5, parts=5)
    sim.register("CrashyData-v0", CrashyEnv, replace=True, agents=4, parts=4)
    for env in ("Sorting-v0", "CrashyData-v0"):  # environments register their own tasks
        sim_tasks.register_goals(env, parts=("good", "scrap"), areas=("storage", "waste"))
        for name in ("find", "clean", "maintain"):
            sim_tasks.register_task(sim_tasks.get_task(name), env=env, replace=True)
    yield
    sim.registry.unregister("Sorting-v0")
    sim.registry.unregister("CrashyData-v0")


# -- prompts and leakage ------------------------------------------------------------------------


@pytest.mark.parametrize("style", STYLES)
def test_every_task_gets_several_distinct_prompts_per_style(style: str) -> None:
    for task in tasks.list_tasks():
        prompts = task_prompts(tasks.goals_of(task), style, 6, seed=3)
        assert len(set(prompts)) == 6, (task.name, style)
        assert all(leakage.leaks(p) is None for p in prompts)
        assert task_prompts(tasks.goals_of(task), style, 6, seed=3) == prompts  # seeded


def test_prompts_name_what_the_task_asks() -> None:
    for text in task_prompts((("good", "construction"),), "layman", 10, seed=0):
        assert "construction" in text
        assert "good" in text.lower() or "intact" in text
    for text in task_prompts((("scrap", "waste"), ("good", "storage")), "spoonfed", 5, seed=1):
        assert "storage" in text and ("waste" in text or "dump" in text)


def test_leakage_catches_exact_and_near_copies_of_the_paper_prompts() -> None:
    held = leakage.paper_prompts()
    assert len(held) == 9
    for item in held:
        assert leakage.leaks(item.text) == item
        assert leakage.leaks(item.text.upper().replace(".", " !")) is not None  # normalised
    near = "Find as many scrap parts as you can and carry them to the waste."
    assert leakage.leaks(near) is not None  # one word changed
    assert leakage.leaks("Carry broken parts to the dump, as many as you can.") is None
    assert leakage.similarity("a b c d e", "a b c d e") == 1.0
    assert leakage.similarity("a b c d e", "v w x y z") == 0.0


def test_templates_never_emit_a_near_copy_even_when_asked_to_avoid_a_text() -> None:
    goals = tasks.goals_of(tasks.get_task("clean"))
    avoid = task_prompts(goals, "layman", 3, seed=0)
    fresh = task_prompts(goals, "layman", 20, seed=0, avoid=avoid)
    assert fresh and not any(leakage.is_near(a, b) for a in avoid for b in fresh)


def _row(prompt: str, task: str = "find", tree: str | None = None) -> dict[str, Any]:
    xml = tree or (
        "<BehaviorTree><Selector><Sequence><Condition>is_good_part_detected</Condition>"
        "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
        "<StateAction>state_random_walk</StateAction></Selector></BehaviorTree>"
    )
    return {
        "tree": xml,
        "task": task,
        "style": "layman",
        "prompt": prompt,
        "method": "search",
        "env": "Foraging-v1",
        "steps": 10,
        "seeds": [0],
        "metrics": [{}],
    }


def _write(path: Path, rows: list[dict[str, Any]]) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    return path


def test_check_catches_paper_prompts_exact_and_near_overlaps(tmp_path: Path) -> None:
    a = _write(tmp_path / "a.jsonl", [_row("Grab every good piece you see.")])
    b = _write(tmp_path / "b.jsonl", [_row("Grab every good piece you see.")])
    c = _write(tmp_path / "c.jsonl", [_row("Grab every good piece you can see.")])
    d = _write(tmp_path / "d.jsonl", [_row("Find a good part and pick it up.", task="clean")])
    e = _write(
        tmp_path / "e.jsonl", [_row("Grab every good piece you can see.", task="good:storage")]
    )
    assert check_files([a]).ok
    report = check_files([a, b])
    assert not report.ok and len(report.exact) == 1
    report = check_files([a, c])
    assert not report.ok and len(report.near) == 1 and not report.exact
    assert check_files([a, e]).ok  # a near-duplicate of another task's prompt is no leak
    report = check_files([d])
    assert not report.ok and report.paper[0][2].task == "find"
    assert main(["dataset", "check", str(a), str(b)]) == 1
    assert main(["dataset", "check", str(a)]) == 0


def test_check_reports_invalid_rows(tmp_path: Path) -> None:
    bad_tree = _row(
        "Bring the scrap home.", tree="<BehaviorTree><Selector></Selector></BehaviorTree>"
    )
    hallucinated = _row(
        "Pick things.",
        tree="<BehaviorTree><Sequence><Condition>is_cat</Condition>"
        "<ActuatorAction>pick_up_part</ActuatorAction></Sequence></BehaviorTree>",
    )
    pretty = _row("Pick things up.", tree=parse_xml(_row("x")["tree"]).to_xml(pretty=True))
    missing = {k: v for k, v in _row("No style here.").items() if k != "style"}
    wrong = {**_row("Seeds and metrics disagree."), "seeds": [0, 1]}
    path = _write(tmp_path / "bad.jsonl", [bad_tree, hallucinated, pretty, missing, wrong])
    report = check_files([path])
    assert len(report.invalid) == 5
    text = report.summary()
    assert "is_cat" in text and "compact" in text and "'style'" in text and "per seed" in text


# -- filters and hindsight labels -------------------------------------------------------------


@pytest.mark.parametrize(
    ("rule", "metrics", "expected"),
    [
        ("good_parts_in_storage>0", [{"good_parts_in_storage": 1}], True),
        ("good_parts_in_storage > 0", [{"good_parts_in_storage": 0}], False),
        (
            "good_parts_in_storage>0",
            [{"good_parts_in_storage": 0}, {"good_parts_in_storage": 2}],
            True,
        ),
        ("parts_dropped_in_waste[1] >= 2", [{"parts_dropped_in_waste": [5, 2]}], True),
        ("parts_dropped_in_waste[1]>=2", [{"parts_dropped_in_waste": [5, 1]}], False),
        ("task_score.maintain<=0.5", [{"task_score": {"maintain": 0.5}}], True),
        ("any_agent_frozen==0", [{"any_agent_frozen": True}], False),
        ("drop_events!=3", [{"drop_events": 3}], False),
    ],
)
def test_rule_keeps_exactly_what_it_says(
    rule: str, metrics: list[dict[str, Any]], expected: bool
) -> None:
    assert Filter.parse([rule]).accepts(metrics) is expected


@pytest.mark.parametrize(
    ("rule", "message"),
    [
        ("__import__('os').system('true')", "cannot parse"),
        ("good_parts_in_storage >> 0", "cannot parse"),
        ("good_parts_in_storage > zero", "cannot parse"),
        ("score(nonsense) > 0", "unknown task"),
    ],
)
def test_bad_rules_are_clear_errors(rule: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        Rule.parse(rule)


def test_unknown_metric_lists_the_metrics() -> None:
    with pytest.raises(ConfigError, match=r"no metric 'good_in_storage'; metrics: .*good_parts"):
        Filter.parse(["good_in_storage>0"]).check([{"good_parts_in_storage": 1}])


def test_hindsight_labels_the_most_specific_accomplished_task() -> None:
    metrics = sim.simulate(sim.trees.CLEAN, steps=300, seed=0)
    names = [name for name, _ in labels([metrics])]
    assert "clean" in names and "scrap" not in names  # picking up is implied by delivering
    assert implies(tasks.get_task("scrap"), tasks.get_task("clean"))
    assert not implies(tasks.get_task("clean"), tasks.get_task("scrap"))
    assert labels([sim.simulate(sim.trees.FREEZE, steps=50)]) == []


# -- search ---------------------------------------------------------------------------------------


def test_search_finds_trees_and_rows_round_trip(tmp_path: Path) -> None:
    from dataclasses import replace

    # the exact score gives a random tree almost nothing (a side effect caps it at 0.25, an
    # unmet goal counts half): none of 40 sampled trees scores above 0 on find, 200 hold some
    config = replace(TINY, initial=200)
    result = Search(["find", "clean"], config=config, seed=0, progress=False).run()
    find = result.found["find"]
    assert find and find[0].score > 0.5
    assert len({f.xml for f in find}) == len(find)
    rows = search_rows(find, "find", prompts_per_style=2, seed=0, steps=TINY.steps)
    assert {r["style"] for r in rows} == set(STYLES)
    assert len(rows) == len(find) * 3 * 2
    assert len({r["prompt"] for r in rows}) == len(rows)
    validator = Validator(default_grammar(), sim.RobotAgent)
    checker = RowChecker()
    for row in rows:
        assert checker.issues(row) == []
        assert validator.validate(parse_xml(row["tree"])).valid
        assert row["seeds"] == [1, 2] and len(row["metrics"]) == 2
        again = [sim.simulate(row["tree"], seed=s, steps=row["steps"]) for s in row["seeds"]]
        assert [m["good_parts_picked_up"] for m in again] == [
            m["good_parts_picked_up"] for m in row["metrics"]
        ]
    import datasets

    path = _write(tmp_path / "rows.jsonl", rows)
    from trainers.datasets import to_dataset
    from trainers.datasets.hf import chat_records

    ds = to_dataset(path)
    assert isinstance(ds, datasets.Dataset) and len(ds) == len(rows)
    assert [ds[i]["tree"] for i in range(len(ds))] == [r["tree"] for r in rows]
    assert (
        ds[0]["metrics"][0]["good_parts_picked_up"] == rows[0]["metrics"][0]["good_parts_picked_up"]
    )
    chat = chat_records(rows)
    assert chat[0]["messages"][-1] == {"role": "assistant", "content": rows[0]["tree"]}
    assert rows[0]["prompt"] in chat[0]["messages"][-2]["content"]


def test_search_on_an_agent_and_environment_defined_here(tmp_path: Path) -> None:
    out = tmp_path / "sorting.jsonl"
    argv = ["dataset", "search", "--task", "good", "-n", "2", "-o", str(out), "--quiet"]
    argv += ["--env", "Sorting-v0", "--agent", "tests.test_datasets:SortingRobot"]
    argv += ["--initial", "40", "--generations", "2", "--children", "6", "--steps", "250"]
    assert main(argv) == 0
    rows = read_rows(out)
    assert rows and all(r["env"] == "Sorting-v0" for r in rows)
    assert all(RowChecker().issues(r) == [] for r in rows)
    assert main(["dataset", "check", str(out)]) == 0


def test_search_is_seeded_and_resumes_from_its_cache(tmp_path: Path) -> None:
    cache = tmp_path / "cache.jsonl"
    first = Search(["clean"], config=TINY, seed=5, cache=cache, progress=False).run()
    again = Search(["clean"], config=TINY, seed=5, cache=cache, progress=False)
    second = again.run()
    assert again.sims.simulated == 0  # every simulation came from the cache
    assert [f.xml for f in first.found["clean"]] == [f.xml for f in second.found["clean"]]


def test_default_recipe_end_to_end_and_resume(tmp_path: Path) -> None:
    from dataclasses import replace

    from trainers.datasets.recipe import build_default

    recipe = Recipe(seed=0, trees=1, prompts=1, search=replace(TINY, keep=1, initial=30))
    summary = build_default(tmp_path / "ds", recipe, progress=False)
    train = read_rows(tmp_path / "ds" / "train.jsonl")
    dev = read_rows(tmp_path / "ds" / "dev.jsonl")
    # every task with a tree has rows; a tree that does a test task's job is dropped (a tiny
    # search's "scrap:base" tree that leaves the scrap in the storage does scrap:storage)
    with_trees = {t for t, info in summary["tasks"].items() if info["trees"]}
    assert {r["task"] for r in train} == with_trees & set(summary["train_tasks"])
    assert {r["task"] for r in dev} == with_trees & set(summary["dev_tasks"])
    assert with_trees, "the tiny search found no tree at all"
    for leaks in summary["leaks"].values():
        assert all(leak["solves"] for leak in leaks)
    assert not {r["task"] for r in train} & {r["task"] for r in dev}
    assert check_files([tmp_path / "ds" / "train.jsonl", tmp_path / "ds" / "dev.jsonl"]).ok
    assert summary["tasks"]["clean"]["reference"] is not None  # a hand-written tree's score
    before = (tmp_path / "ds" / "train.jsonl").read_bytes()
    with pytest.raises(ConfigError, match="--resume"):
        build_default(tmp_path / "ds", recipe, progress=False)
    build_default(tmp_path / "ds", recipe, progress=False, resume=True)
    assert (tmp_path / "ds" / "train.jsonl").read_bytes() == before


def test_default_recipe_splits_by_task() -> None:
    names = [t.name for t in tasks.train_tasks()]
    train, dev = split_tasks(names, Recipe(seed=1))
    assert dev and not set(train) & set(dev) and {"find", "clean"} <= set(train)
    pair = "good:construction,scrap:waste"
    train, dev = split_tasks(names, Recipe(exclude=("find", "clean", pair)))
    assert not {"find", "clean", pair} & set(train + dev)
    with pytest.raises(ConfigError, match="unknown task"):
        split_tasks(names, Recipe(dev=("nonsense",)))
    # every registered task includes the benchmark's test tasks: a recipe refuses them
    with pytest.raises(ConfigError, match=r"test task.*maintain"):
        split_tasks([t.name for t in tasks.list_tasks()], Recipe(seed=1))


# -- Method A -------------------------------------------------------------------------------------


def _method_a(out: Path, n: int, **kw: Any) -> Any:
    args: dict[str, Any] = dict(
        seed=2,
        rules=["good_parts_picked_up>0"],
        steps=250,
        chunk=8,
        attempts=3,
        progress=False,
        max_structures=64,
    )
    args.update(kw)
    return method_a(n, out, **args)


def test_method_a_filter_keeps_exactly_what_the_rule_says(tmp_path: Path) -> None:
    out = tmp_path / "a.jsonl"
    stats = _method_a(out, 4, max_structures=256)  # prompts copying evaluation text drop some
    rows = read_rows(out)
    trees = {r["tree"] for r in rows}  # a tree's rows: method a, or hindsight labels alone
    assert len(trees) == 4 == stats.accepted
    assert all(r["metrics"][0]["good_parts_picked_up"] > 0 for r in rows)
    # every candidate the rule accepts, in the structures the run finished, was kept
    cache = read_rows(out.with_name(out.name + ".cache.jsonl"))
    passing = {c["xml"] for c in cache if c["metrics"] and c["metrics"]["good_parts_picked_up"] > 0}
    assert trees <= passing
    validator = Validator(default_grammar(), sim.RobotAgent)
    assert all(validator.validate(parse_xml(t)).valid for t in trees)
    assert {r["style"] for r in rows} >= {"technical", "spoonfed"}
    assert stats.rule_passes["good_parts_picked_up>0"] >= 4


def test_method_a_resume_after_a_kill_gives_the_same_file(tmp_path: Path) -> None:
    whole = tmp_path / "whole.jsonl"
    _method_a(whole, 6, hindsight=True)
    lines = whole.read_bytes().splitlines(keepends=True)
    chunk = json.loads(lines[0])["structure"] // 8  # the first chunk that kept a tree
    first_chunk = [ln for ln in lines if json.loads(ln)["structure"] // 8 == chunk]
    assert 0 < len(first_chunk) < len(lines)
    # a kill after the first chunk, in the middle of writing the second
    cut = tmp_path / "cut.jsonl"
    cut.write_bytes(b"".join(first_chunk) + lines[len(first_chunk)][:25])
    with pytest.warns(UserWarning, match="torn"):
        assert len(read_rows(cut)) == len(first_chunk)
    with pytest.raises(ConfigError, match="--resume"):
        _method_a(cut, 6, hindsight=True)
    _method_a(cut, 6, hindsight=True, resume=True)
    assert cut.read_bytes() == whole.read_bytes()


def test_method_a_killed_by_a_signal_resumes_to_the_same_file(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    argv = ["-m", "minions.cli", "dataset", "a", "-n", "300", "--steps", "60", "--quiet"]
    killed = tmp_path / "killed.jsonl"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen([sys.executable, *argv, "-o", str(killed)], env=env)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if killed.exists() and killed.stat().st_size > 0:
            proc.send_signal(signal.SIGKILL)  # mid-run: after the first chunk's rows
            break
        time.sleep(0.05)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    partial = len(read_rows(killed))
    assert 0 < partial < 900
    assert main([*argv[2:], "-o", str(killed), "--resume"]) == 0
    whole = tmp_path / "whole.jsonl"
    assert main([*argv[2:], "-o", str(whole)]) == 0
    assert killed.read_bytes() == whole.read_bytes()


def _descendants(pid: int) -> set[int]:
    """The live processes below ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        try:
            stat = (d / "stat").read_text()
        except (OSError, ValueError):
            continue
        if d.name.isdigit():
            parents[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = set(), [pid]
    while todo:
        here = todo.pop()
        kids = [p for p, pp in parents.items() if pp == here]
        out.update(kids)
        todo += kids
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_sigterm_stops_the_simulation_pool_and_leaves_no_worker_behind(tmp_path: Path) -> None:
    """``kill PID`` on a run that simulates in a process pool: the command exits 143 and its
    pool's workers go with it (none is left running, orphaned), and the rows written stay
    readable for ``--resume``."""
    import os
    import signal
    import subprocess
    import sys
    import time

    if not Path("/proc/self/stat").exists() or (os.cpu_count() or 1) < 2:
        pytest.skip("needs /proc and two cores (a process pool)")
    out = tmp_path / "a.jsonl"  # 500 steps: batches large enough for the process pool
    argv = ["-m", "minions.cli", "dataset", "a", "-n", "300", "--steps", "500", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen([sys.executable, *argv, "-o", str(out)], env=env)
    workers: set[int] = set()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        workers |= _descendants(proc.pid)
        if workers and out.exists() and out.stat().st_size > 0:
            proc.send_signal(signal.SIGTERM)
            break
        time.sleep(0.05)
    assert proc.wait(timeout=60) == 143, "the run ended before SIGTERM, or did not stop on it"
    assert workers, "no pool worker was seen"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.1)
    assert not [p for p in workers if _alive(p)], "pool workers outlived the command"
    assert 0 < len(read_rows(out)) < 900


def test_method_a_on_an_agent_and_environment_defined_here(tmp_path: Path) -> None:
    out = tmp_path / "a.jsonl"
    _method_a(out, 2, env="Sorting-v0", agent="tests.test_datasets:SortingRobot")
    rows = read_rows(out)
    assert rows and all(RowChecker().issues(r) == [] for r in rows)


def test_one_failing_simulation_loses_nothing_else(tmp_path: Path) -> None:
    out = tmp_path / "a.jsonl"
    stats = _method_a(out, 6, env="CrashyData-v0", rules=[])
    rows = read_rows(out)
    assert stats.accepted == 6 and len({r["tree"] for r in rows}) == 6
    assert not any("drop_part" in r["tree"] for r in rows)  # failed runs are dropped, alone


def test_jsonl_writer_refuses_to_overwrite_and_drops_a_torn_line(tmp_path: Path) -> None:
    path = tmp_path / "x.jsonl"
    with JsonlWriter(path) as writer:
        writer.write_batch([{"key": "1"}, {"key": "2"}])
    with pytest.raises(ConfigError, match="exists"):
        JsonlWriter(path)
    with open(path, "ab") as handle:
        handle.write(b'{"key": "3", "tr')
    with JsonlWriter(path, resume=True) as writer:
        assert writer.done_keys == {"1", "2"} and writer.dropped_bytes > 0
        writer.write_batch([{"key": "3"}])
    assert [r["key"] for r in read_rows(path)] == ["1", "2", "3"]
    path.write_text('{"key": 1}\nnot json\n{"key": 2}\n', encoding="utf-8")
    with pytest.raises(ConfigError, match="line 2"):
        read_rows(path)


def test_a_json_dumped_one_row_file_is_one_row_and_checks_ok(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "one.json"
    with path.open("w", encoding="utf-8") as handle:
        json.dump(_row("Grab every good piece you see."), handle)  # no final newline
    assert not path.read_bytes().endswith(b"\n")
    (row,) = read_rows(path)  # no torn-line warning (warnings are errors here)
    assert row["prompt"] == "Grab every good piece you see."
    report = check_files([path])
    assert report.ok and report.rows == 1
    assert main(["dataset", "check", str(path)]) == 0
    assert "1 rows in 1 file(s)" in capsys.readouterr().out


def test_check_of_no_rows_fails(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "empty.jsonl"
    empty.write_bytes(b"")
    report = check_files([empty])
    assert not report.ok and report.rows == 0 and report.to_dict()["no_rows_read"]
    assert "no rows read" in report.summary()
    assert main(["dataset", "check", str(empty)]) == 1
    assert "FAILED: no rows read" in capsys.readouterr().out
    assert main(["dataset", "check", "--json", str(empty)]) == 1
    assert json.loads(capsys.readouterr().out)["ok"] is False
    torn = tmp_path / "torn.jsonl"
    torn.write_bytes(b'{"prompt": "Grab ev')  # only a torn line: nothing read
    with pytest.warns(UserWarning, match="torn last line"):
        assert main(["dataset", "check", str(torn)]) == 1
    assert "no rows read" in capsys.readouterr().out


def test_a_torn_last_line_that_does_not_parse_is_still_dropped(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    path.write_bytes(b'{"key": "1"}\n{"key": "2"}\n{"key": "3", "tr')
    with pytest.warns(UserWarning, match=r"ignoring a torn last line \(16 bytes\)"):
        assert [r["key"] for r in read_rows(path)] == ["1", "2"]
    path.write_bytes(b'{"key": "1"}\n[1, 2]')  # not an object, no newline: torn as well
    with pytest.warns(UserWarning, match="torn last line"):
        assert [r["key"] for r in read_rows(path)] == ["1"]
    with JsonlWriter(path, resume=True) as writer:
        assert writer.done_keys == {"1"} and writer.dropped_bytes == 6
        writer.write_batch([{"key": "2"}])
    assert path.read_text(encoding="utf-8") == '{"key": "1"}\n{"key": "2"}\n'


def test_resume_after_a_last_row_without_its_newline_appends_a_new_line(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_bytes(b'{"key": "1"}\n{"key": "2"}')  # e.g. a kill between "}" and "\n"
    with JsonlWriter(path, resume=True) as writer:  # opening alone changes nothing
        assert writer.done_keys == {"1", "2"} and writer.dropped_bytes == 0
    assert path.read_bytes() == b'{"key": "1"}\n{"key": "2"}'
    with JsonlWriter(path, resume=True) as writer:
        assert writer.done_keys == {"1", "2"} and writer.dropped_bytes == 0
        assert writer.write_batch([{"key": "3"}]) == 1
        writer.write_batch([{"key": "4"}])  # the newline is added once, before the first row
    assert path.read_text(encoding="utf-8") == (
        '{"key": "1"}\n{"key": "2"}\n{"key": "3"}\n{"key": "4"}\n'
    )
    with JsonlWriter(path, resume=True) as writer:  # a file that ends well gets no blank line
        writer.write_batch([{"key": "5"}])
    assert [r["key"] for r in read_rows(path)] == ["1", "2", "3", "4", "5"]
    assert b"\n\n" not in path.read_bytes()
    dumped = tmp_path / "d.jsonl"
    dumped.write_text(json.dumps({"key": "a"}), encoding="utf-8")
    with JsonlWriter(dumped, resume=True) as writer:
        writer.write_batch([{"key": "b"}])
    assert [r["key"] for r in read_rows(dumped)] == ["a", "b"]


# -- stats and the command line -------------------------------------------------------------------


def test_stats_and_plot(tmp_path: Path) -> None:
    rows = [{**_row(f"Prompt number {i}."), "score": i / 10, "success_rate": 1.0} for i in range(6)]
    path = _write(tmp_path / "s.jsonl", rows)
    out = tmp_path / "s.png"
    assert main(["dataset", "stats", str(path), "--plot", str(out), "--json"]) == 0
    from PIL import Image

    assert Image.open(out).size[0] > 100
    from trainers.datasets.stats import stats

    data = stats(path)
    assert data["rows"] == 6 and data["distinct_trees"] == 1 and data["per_task"] == {"find": 6}
    assert data["primitive_usage"]["pick_up_part"] == 1 and data["score"]["max"] == 0.5


@pytest.mark.parametrize(
    "argv",
    [
        ["dataset", "search", "--task", "nonsense", "-n", "1", "-o", "{out}"],
        ["dataset", "search", "--task", "find", "-n", "1", "-o", "{out}", "--env", "Nope-v0"],
        ["dataset", "search", "--task", "find", "-n", "1", "-o", "{out}", "--agent", "no.such:X"],
        ["dataset", "a", "-n", "1", "-o", "{out}", "--grammar", "/nonexistent/g.json"],
        ["dataset", "a", "-n", "1", "-o", "{out}", "--filter", "rm -rf / > 0"],
        ["dataset", "b", "-n", "1", "-o", "{out}", "--teacher", "no-such-model"],
    ],
)
def test_bad_task_env_or_agent_is_a_clear_error(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x.jsonl"
    assert main([a.replace("{out}", str(out)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert "error:" in err
    assert any(w in err.lower() for w in ("unknown", "cannot", "no module", "does not exist"))


def test_help(capsys: pytest.CaptureFixture[str]) -> None:
    for sub in ("search", "recipe", "check", "stats"):
        with pytest.raises(SystemExit) as exc:
            main(["dataset", sub, "--help"])
        assert exc.value.code == 0
    assert "dataset" in capsys.readouterr().out


# -- Method B, the teacher and enrichment ----------------------------------------------------------


def _structures(n: int, seed: int, max_nodes: int = 24) -> list[Any]:
    from minions import GenotypeParams, Sampler
    from trainers.datasets.method_a import structures

    stream = structures(Sampler(default_grammar(), GenotypeParams(max_nodes=max_nodes)), seed)
    return [shape for _, shape in (next(stream) for _ in range(n))]


def test_method_b_grammar_only_frees_the_leaf_names(lark_accepts: Any) -> None:
    """Property: over many structures, the structure's grammar accepts every population of it
    and nothing of another shape (a child more or less, another kind, whitespace, a primitive of
    the wrong kind or none)."""
    from minions import primitives_of, to_xml
    from trainers.datasets.method_a import populate
    from trainers.datasets.method_b import same_shape
    from trainers.datasets.mutate import Mutator
    from trainers.datasets.teacher import structure_grammar

    prims = primitives_of(sim.RobotAgent)
    mutator = Mutator(default_grammar(), prims)
    rng = np.random.default_rng(0)
    for shape in _structures(60, seed=11):
        lark = structure_grammar(shape, prims)
        head = "TASK: Sort the parts into their areas.\nTREE: "
        for _ in range(3):
            tree = populate(shape, prims, rng)
            assert lark_accepts(lark, head + to_xml(tree, pretty=False))
        assert not lark_accepts(lark, head + to_xml(tree, pretty=True))
        assert not lark_accepts(lark, "TASK: \nTREE: " + to_xml(tree, pretty=False))
        for _ in range(4):
            other = mutator.propose(tree, rng, [tree])
            if not same_shape(other, tree):
                assert not lark_accepts(lark, head + to_xml(other, pretty=False))
        leaf = next(n for n in tree.walk() if not n.children)
        wrong = to_xml(tree, pretty=False).replace(
            f"<{leaf.kind}>{leaf.text}</{leaf.kind}>", f"<{leaf.kind}>pick_up_cat</{leaf.kind}>", 1
        )
        assert not lark_accepts(lark, head + wrong)


@pytest.mark.slow
def test_method_b_with_the_embedded_teacher_keeps_every_structure(tmp_path: Path) -> None:
    from trainers.datasets.method_b import method_b, same_shape
    from trainers.datasets.teacher import Teacher

    out = tmp_path / "b.jsonl"
    stats = method_b(
        2, out, Teacher("smollm2-135m"), seed=1, steps=50, attempts=1, max_structures=3,
        progress=False,
    )  # fmt: skip
    assert stats.calls >= 2 and stats.changed_structure == 0
    rows = read_rows(out)
    assert stats.accepted == len({r["structure"] for r in rows}) >= 1
    shapes = dict(enumerate(_structures(3, seed=1, max_nodes=16)))  # method_b's sampling
    for row in rows:
        assert same_shape(parse_xml(row["tree"]), shapes[row["structure"]])
        assert RowChecker().issues(row) == []
    layman = [r["prompt"] for r in rows if r["style"] == "layman"]
    assert layman and all(12 <= len(t) <= 221 for t in layman)


@pytest.mark.slow
def test_method_a_layman_prompts_from_the_embedded_teacher(tmp_path: Path) -> None:
    out = tmp_path / "a.jsonl"
    argv = ["dataset", "a", "-n", "1", "-o", str(out), "--teacher", "--steps", "250", "--quiet"]
    assert main([*argv, "--filter", "good_parts_picked_up>0", "--seed", "2"]) == 0
    rows = read_rows(out)
    layman = [r for r in rows if r["style"] == "layman"]
    technical = [r for r in rows if r["style"] == "technical"]
    assert len(layman) == 1 == len(technical)
    assert (
        layman[0]["prompt"] != technical[0]["prompt"] and leakage.leaks(layman[0]["prompt"]) is None
    )


def test_enrich_appends_examples_with_generated_prompts(tmp_path: Path) -> None:
    base = _write(tmp_path / "base.jsonl", [_row("Grab every good piece you see.")])
    examples = tmp_path / "examples.json"
    tree = sim.trees.CLEAN
    examples.write_text(
        json.dumps(
            {"examples": [{"task": "Tidy the arena: scrap goes to the dump.", "tree": tree}]}
        ),
        encoding="utf-8",
    )
    out = tmp_path / "enriched.jsonl"
    argv = ["dataset", "enrich", str(base), "--examples", str(examples), "-o", str(out)]
    assert main([*argv, "--steps", "250"]) == 0
    rows = read_rows(out)
    assert len(rows) >= 2 and rows[0]["prompt"] == "Grab every good piece you see."
    added = rows[1:]
    assert {r["method"] for r in added} == {"enrich"} and "layman" in {r["style"] for r in added}
    assert {r["style"] for r in added} <= set(STYLES)
    assert all(RowChecker().issues(r) == [] for r in added)
    # CLEAN's generated technical and spoon-fed descriptions share five-word runs with the
    # paper's clean prompts (written in the same style), so they are not rows
    from trainers.datasets import leakage

    assert all(leakage.shared_run(r["prompt"]) is None for r in added)
    assert leakage.shared_run(describe(parse_xml(tree), sim.RobotAgent, "spoonfed")) is not None
    leaky = tmp_path / "leaky.json"
    leaky.write_text(
        json.dumps({"examples": [{"task": "Find a good part and pick it up.", "tree": tree}]}),
        encoding="utf-8",
    )
    with pytest.raises(ConfigError, match="evaluation prompt"):
        from trainers.datasets.enrich import enrich

        enrich(base, leaky, tmp_path / "x.jsonl", steps=10)
