"""Leakage: nothing the datasets and trainers make holds the benchmark's evaluation data.

The ``foraging-v1`` suite (:mod:`sim.suites`) holds out its test tasks (by effect), its
evaluation seeds (10^6 up) and its hand-written test prompts. These tests check the split
itself, every prompt the templates write for the train tasks, the refusals of recipes, configs
and training data, that no train task's oracle tree already solves a test task, and
``minions dataset check``.
"""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path
from typing import Any

import pytest

from minions import ConfigError
from minions.cli import main
from sim.suites import EVAL_SEED_START, get_suite
from trainers.datasets import leakage
from trainers.datasets import tasks as T
from trainers.datasets.check import check_files
from trainers.datasets.recipe import Recipe, search_rows, split_tasks, task_seed
from trainers.datasets.templates import STYLES, task_prompts

SUITE = get_suite("foraging-v1")
ENV = SUITE.env
RUN = 5
FIND = (
    "<BehaviorTree><Selector><Sequence><Condition>is_good_part_detected</Condition>"
    "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
    "<StateAction>state_seek_source_area</StateAction></Selector></BehaviorTree>"
)
# the same task as a test task, by effect: maintain by its composition, the scrap pick-up
# (!good,scrap) without its negation
TEST_TASKS = ("maintain", "good:storage,scrap:waste", "scrap", "good:construction")


def _runs(text: str) -> set[tuple[str, ...]]:
    """Runs of five words, written here (lower case, letters and digits; ``_`` splits words)."""
    words = re.findall(r"[a-z0-9]+", text.lower().replace("_", " "))
    return {tuple(words[i : i + RUN]) for i in range(len(words) - RUN + 1)}


def _paper() -> list[tuple[str, str]]:
    raw = resources.files("minions").joinpath("data/paper_prompts.json").read_text("utf-8")
    data = json.loads(raw)
    return [
        (f"paper {task}/{style}", text)
        for task, spec in data["tasks"].items()
        for style, text in spec["prompts"].items()
    ]


def _tests() -> list[tuple[str, str]]:
    return [(f"{t.name}/{p.register}", p.text) for t, p in SUITE.test_prompts()]


def _index(prompts: list[tuple[str, str]]) -> dict[tuple[str, ...], str]:
    out: dict[tuple[str, ...], str] = {}
    for label, text in prompts:
        for run in _runs(text):
            out.setdefault(run, label)
    return out


# -- (a) the split --------------------------------------------------------------------------------


def test_train_and_test_splits_are_disjoint_by_effect() -> None:
    train = {t.task.effect for t in SUITE.split("train")}
    test = {t.task.effect for t in SUITE.split("test")}
    assert train and test and not train & test
    assert SUITE.test_effects == test
    assert len(test) == len(SUITE.split("test"))  # one test task per effect
    registered = T.train_tasks(ENV)
    assert registered and not {t.effect for t in registered} & test
    assert {t.name for t in SUITE.split("train")} <= {t.name for t in registered}
    # every registered task is a train task or a test task, and the test tasks are held out
    for task in T.list_tasks(ENV):
        assert (task.effect in test) == T.is_test(task, ENV) == SUITE.is_test(task)
        assert (task.effect in test) != (task.name in {t.name for t in registered})
    for name in TEST_TASKS:
        assert SUITE.is_test(name), name
    assert not SUITE.is_test("clean") and not SUITE.is_test("!good,scrap:waste")  # same effect


# -- (b), (c) prompts -----------------------------------------------------------------------------


def test_every_evaluation_prompt_is_held_out() -> None:
    from sim.suites import get_suite, list_suites

    every_suite = {p.text for n in list_suites() for _, p in get_suite(n).test_prompts()}
    assert {t for _, t in _tests()} <= every_suite and len(list_suites()) >= 2  # Zones-v0's too
    assert {h.text for h in leakage.held_out()} == {t for _, t in _paper()} | every_suite
    assert len(_paper()) == 9 and len(_tests()) >= 2 * len(SUITE.split("test"))


def test_template_prompts_of_train_tasks_share_no_five_words_with_an_evaluation_prompt() -> None:
    """Every prompt the recipes (seeds 0 and 1) and RFT (seed 0) draw for every train task, in
    every style, 60 each: no run of five words from the paper's nine or the test prompts, no
    near-copy of the paper's nine."""
    held = _index(_paper() + _tests())
    bad: list[tuple[str, str, str, str]] = []
    for task in T.train_tasks(ENV):
        goals, leave = T.goals_of(task), T.left_alone(task)
        for style in STYLES:
            seeds = [task_seed(s, f"{task.name}/{style}") for s in (0, 1)]
            seeds.append(task_seed(0, f"rft/{task.name}/{style}"))
            for seed in seeds:
                prompts = task_prompts(goals, style, 60, seed=seed, leave=leave)
                assert len(set(prompts)) == 60, (task.name, style, seed)  # no starved task
                for text in prompts:
                    assert leakage.leaks(text) is None, text
                    for run in _runs(text) & held.keys():
                        bad.append((task.name, style, " ".join(run), held[run]))
    assert not bad, bad[:10]


def test_test_prompts_share_no_five_words_with_the_paper_or_each_other() -> None:
    paper = _index(_paper())
    for label, text in _tests():
        shared = _runs(text) & paper.keys()
        assert not shared, (label, sorted(shared)[:3], [paper[r] for r in shared][:3])
    owners: dict[tuple[str, ...], set[str]] = {}
    for t, p in SUITE.test_prompts():
        for run in _runs(p.text):
            owners.setdefault(run, set()).add(t.name)
    crossing = {" ".join(r): sorted(o) for r, o in owners.items() if len(o) > 1}
    assert not crossing, crossing


# -- (d) refusals ------------------------------------------------------------------------------


@pytest.mark.parametrize("task", TEST_TASKS)
def test_recipes_and_searches_refuse_a_test_task(task: str, tmp_path: Path) -> None:
    from trainers.datasets.compose import compose
    from trainers.datasets.recipe import composed_candidates
    from trainers.datasets.search import Found, Search

    held = rf"test task\(s\) {re.escape(T.get_task(task, ENV).name)}"
    with pytest.raises(ConfigError, match=held):
        Recipe(dev=(task,))
    with pytest.raises(ConfigError, match=held):
        split_tasks(["find", "clean", task], Recipe())
    with pytest.raises(ConfigError, match=held):
        Search([task], progress=False)
    with pytest.raises(ConfigError, match=held):
        compose([task])
    with pytest.raises(ConfigError, match=held):
        composed_candidates([task], ENV)
    found = [Found(task, FIND, 1.0, 1.0, (0,), ({},), 3)]
    with pytest.raises(ConfigError, match=held):
        search_rows(found, task)
    out = tmp_path / "s.jsonl"
    argv = ["dataset", "search", "--task", task, "-n", "1", "-o", str(out), "--quiet"]
    assert main(argv) == 2
    assert not out.exists()  # refused before the output file is made
    argv = ["dataset", "recipe", "compose", "-o", str(tmp_path / "ds"), "--dev", f"find; {task}"]
    assert main([*argv, "--quiet"]) == 2
    assert not (tmp_path / "ds").exists()


def test_a_left_out_test_task_is_no_error() -> None:
    names = [t.name for t in T.train_tasks(ENV)]
    train, _ = split_tasks([*names, "maintain"], Recipe(exclude=("maintain",)))
    assert "maintain" not in train


def test_searches_keep_test_tasks_out_even_as_helpers() -> None:
    from trainers.datasets.search import Search, SearchConfig

    tiny = SearchConfig(initial=4, generations=0, keep=1)
    # good:construction (a goal of this train task) is a test task: never evolved
    search = Search(["good:construction,scrap:waste"], config=tiny, progress=False)
    assert [t.name for t in search.all_tasks] == ["good:construction,scrap:waste", "clean"]
    search = Search(["find"], config=tiny, progress=False, helpers="all")
    assert not [t.name for t in search.all_tasks if SUITE.is_test(t)]


@pytest.mark.parametrize("field", ["seeds", "select_seeds", "final_seeds"])
def test_search_and_recipe_seeds_refuse_the_evaluation_seeds(field: str) -> None:
    from trainers.datasets.search import SearchConfig

    with pytest.raises(ConfigError, match=rf"search {field} \[1000000\].*1,000,000"):
        SearchConfig(**{field: (0, EVAL_SEED_START)})
    with pytest.raises(ConfigError, match="evaluation seeds"):
        Recipe(search=SearchConfig(**{field: (EVAL_SEED_START + 5,)}))
    SearchConfig(**{field: (EVAL_SEED_START - 1,)})  # the last training seed


def test_dataset_methods_refuse_the_evaluation_seeds(tmp_path: Path) -> None:
    from trainers.datasets.compose import compose
    from trainers.datasets.enrich import enrich
    from trainers.datasets.method_a import method_a
    from trainers.datasets.search import Simulations

    out = tmp_path / "a.jsonl"
    with pytest.raises(ConfigError, match=r"Method A seeds.*1,000,000"):
        method_a(1, out, seeds=(EVAL_SEED_START,), progress=False)
    assert not out.exists()
    with pytest.raises(ConfigError, match="compose seeds"):
        compose(["find"], seeds=(EVAL_SEED_START,))
    with pytest.raises(ConfigError, match="evaluation seeds"):
        Simulations().run([FIND], [EVAL_SEED_START])
    examples = tmp_path / "ex.json"
    examples.write_text(json.dumps({"examples": [{"task": "Grab good parts.", "tree": FIND}]}))
    with pytest.raises(ConfigError, match="enrich seeds"):
        enrich(None, examples, tmp_path / "e.jsonl", seeds=(EVAL_SEED_START,))
    cli = [
        ["dataset", "a", "-n", "1", "-o", str(out), "--seeds", "0,1000000"],
        ["dataset", "b", "-n", "1", "-o", str(out), "--seeds", "1000000"],
        ["dataset", "search", "--task", "find", "-o", str(out), "--search-seeds", "1000000"],
        ["dataset", "recipe", "default", "-o", str(tmp_path / "ds"), "--search-seeds", "1000000"],
    ]
    for argv in cli:
        assert main([*argv, "--quiet"]) == 2, argv
    assert not out.exists() and not (tmp_path / "ds").exists()


def test_enrich_refuses_an_example_that_shares_five_words_with_a_test_prompt(
    tmp_path: Path,
) -> None:
    from trainers.datasets.enrich import enrich

    task, prompt = SUITE.test_prompts()[0]
    words = prompt.text.split()[:RUN]
    examples = tmp_path / "ex.json"
    text = "Robots: " + " ".join(words) + " please."
    examples.write_text(json.dumps({"examples": [{"task": text, "tree": FIND}]}))
    with pytest.raises(ConfigError, match=rf"shares the words .* {re.escape(task.name)}/"):
        enrich(None, examples, tmp_path / "e.jsonl", steps=10)


@pytest.mark.parametrize("task", TEST_TASKS)
def test_trainer_configs_refuse_a_test_task(task: str) -> None:
    from trainers.config import GRPOConfig, RFTConfig, make_config

    with pytest.raises(ConfigError, match="test task"):
        RFTConfig(tasks=("find", task))
    with pytest.raises(ConfigError, match="test task"):
        GRPOConfig(tasks=(task,))
    with pytest.raises(ConfigError, match="test task"):
        make_config(RFTConfig, {"tasks": f"clean; {task}"})


@pytest.mark.parametrize(
    ("cls", "field"),
    [("RFTConfig", "seeds"), ("GRPOConfig", "seeds"), ("SFTConfig", "dev_seeds")],
)
def test_trainer_configs_refuse_the_evaluation_seeds(cls: str, field: str) -> None:
    import trainers.config as C

    with pytest.raises(ConfigError, match=rf"{field} \[1000000\].*evaluation seeds"):
        C.make_config(getattr(C, cls), {field: [0, EVAL_SEED_START]})


def _rows_file(path: Path, rows: list[dict[str, Any]]) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    return path


def test_training_data_with_a_test_task_is_refused(tmp_path: Path) -> None:
    from trainers.config import RFTConfig
    from trainers.data import Row, check_not_evaluation
    from trainers.rft import training_prompts

    ok = Row(prompt="Grab every good piece you come across.", tree=FIND, task="find")
    check_not_evaluation([ok])
    for task in TEST_TASKS:
        with pytest.raises(ConfigError, match="test task"):
            check_not_evaluation([ok, Row(prompt="Sort the parts.", tree=FIND, task=task)])
    prompts = _rows_file(
        tmp_path / "p.jsonl",
        [
            {"prompt": "Grab every good piece you come across.", "task": "find"},
            {"prompt": "Good parts to the storage, scrap to the dump.", "task": "maintain"},
        ],
    )
    with pytest.raises(ConfigError, match=r"test task.*maintain"):
        training_prompts(RFTConfig(prompts=str(prompts)))


def test_sft_refuses_data_with_a_test_task(tmp_path: Path, capsys: Any) -> None:
    pytest.importorskip("trl")
    data = _rows_file(
        tmp_path / "d.jsonl",
        [
            {"prompt": "Grab every good piece you come across.", "tree": FIND, "task": "find"},
            {"prompt": "Pick up the scrap and nothing else.", "tree": FIND, "task": "!good,scrap"},
        ],
    )
    argv = ["train", "sft", "--data", str(data), "-o", str(tmp_path / "m"), "--dev-fraction", "0"]
    assert main([*argv, "--no-eval"]) == 2
    assert "test task(s) !good,scrap" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


# -- (e) a test task is new: no train task's oracle tree solves it --------------------------------


def test_no_train_oracle_tree_exactly_succeeds_on_a_test_task() -> None:
    """The hand-written oracle tree of every train task, on two evaluation seeds (the suite's
    steps), never exactly succeeds on a test task: a model that only repeats a trained answer
    solves no test task. All trees x test tasks in one batch."""
    from sim.envs.foraging.trees import task_tree
    from sim.tasks import score_trees

    train, test = SUITE.split("train"), SUITE.split("test")
    trees = {t.name: task_tree(t.name) for t in train}
    pairs = [(tr.name, te) for tr in train for te in test]
    got = score_trees(
        [trees[name] for name, _ in pairs],
        [te.task for _, te in pairs],
        env=ENV,
        seeds=SUITE.seeds(2),
        steps=SUITE.steps,
        workers=2,
    )
    solved = [
        (name, te.name, s.success_rate, round(s.score, 3))
        for (name, te), s in zip(pairs, got, strict=True)
        if s.success_rate > 0
    ]
    assert not solved, f"train oracle trees that solve a test task: {solved}"


# -- (f) minions dataset check ------------------------------------------------------------------


def _row(prompt: str, task: str | None = "find", **kw: Any) -> dict[str, Any]:
    return {
        "tree": FIND,
        "task": task,
        "style": "layman",
        "prompt": prompt,
        "method": "search",
        "env": ENV,
        "steps": 10,
        "seeds": [0],
        "metrics": [{}],
        **kw,
    }


def test_check_fails_a_row_of_a_test_task(tmp_path: Path, capsys: Any) -> None:
    fine = _row("Grab every good piece you come across.")
    good = _rows_file(tmp_path / "good.jsonl", [fine])
    assert check_files([good]).ok
    for task in TEST_TASKS:
        path = _rows_file(tmp_path / "t.jsonl", [fine, _row("Sort the parts, please.", task)])
        report = check_files([path])
        assert not report.ok and not report.invalid
        assert report.test_tasks == [(report.test_tasks[0][0], task, "foraging-v1")]
        assert str(report.test_tasks[0][0]) == f"{path}:2"
        assert main(["dataset", "check", str(path)]) == 1
        out = capsys.readouterr().out
        assert f"{path}:2: row of the foraging-v1 test task {task!r}" in out
        assert "1 test-task rows" in out
    assert main(["dataset", "check", "--json", str(path)]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] is False and data["test_tasks"][0]["at"] == f"{path}:2"


def test_check_fails_a_prompt_that_copies_five_words_of_a_test_prompt(
    tmp_path: Path, capsys: Any
) -> None:
    counts: dict[tuple[str, ...], int] = {}
    for _, text in _paper() + _tests():
        for run in _runs(text):
            counts[run] = counts.get(run, 0) + 1
    task, prompt, run = next(  # five words only one evaluation prompt has
        (t, p, r) for t, p in SUITE.test_prompts() for r in sorted(_runs(p.text)) if counts[r] == 1
    )
    words = " ".join(run)
    text = f"Robots, {words}, thanks."
    assert leakage.leaks(text) is None  # no near-copy: only the run gives it away
    rows = [_row("Grab every good piece you come across."), _row(text, "good:storage")]
    path = _rows_file(tmp_path / "r.jsonl", rows)
    report = check_files([path])
    assert not report.ok and not report.test_tasks and not report.paper
    ((where, got, shared, held),) = report.shared
    assert str(where) == f"{path}:2" and got == text and shared == words
    assert (held.task, held.style) == (task.name, prompt.register)
    assert main(["dataset", "check", str(path)]) == 1
    out = capsys.readouterr().out
    assert f"{path}:2: prompt shares the words {words!r}" in out
    assert f"{task.name}/{prompt.register}" in out
    assert main(["dataset", "check", "--json", str(path)]) == 1
    (item,) = json.loads(capsys.readouterr().out)["shared_runs"]
    assert item["words"] == words and item["held_out"] == f"{task.name}/{prompt.register}"


def test_check_fails_a_row_on_the_evaluation_seeds(tmp_path: Path) -> None:
    rows = [_row("Grab every good piece you come across.", seeds=[0, EVAL_SEED_START])]
    rows[0]["metrics"] = [{}, {}]
    report = check_files([_rows_file(tmp_path / "s.jsonl", rows)])
    assert not report.ok and [s for _, s in report.eval_seeds] == [[EVAL_SEED_START]]
    assert "evaluation seeds" in report.summary()
