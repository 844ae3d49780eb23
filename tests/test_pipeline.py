"""``minions pipeline``: the whole loop in one command, killed in a stage and resumed.

The end-to-end test runs every stage at ``--tiny`` settings with the real embedded model (a few
rows, two training steps, one adapt iteration, one test task), kills the pipeline while its SFT
stage runs, resumes it, and checks that the finished stages were not run again and that the final
model directory is one ``minions generate`` accepts.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from minions.cli import main
from minions.commands.pipeline import GOAL_STAGES, STAGES, TINY, commands


def _state(out: Path) -> dict:  # type: ignore[type-arg]
    path = out / "pipeline.json"
    try:
        return json.loads(path.read_text())  # type: ignore[no-any-return]
    except (OSError, ValueError):
        return {}


def test_the_stages_commands_keep_evaluation_data_out(tmp_path: Path) -> None:
    from sim.suites import get_suite

    suite = get_suite("foraging-v1")
    cmds = commands("Foraging-v1", tmp_path, suite, TINY)
    assert list(cmds) == [*STAGES, *GOAL_STAGES]
    # the SFT stage starts from the untrained embedded model, 0-shot
    sft = cmds["sft"]
    assert sft[sft.index("--model") + 1] == "smollm2-135m" and "--no-eval" in sft
    # adapt gets the test tasks' names only; its prompts come from templates
    adapt = cmds["adapt"]
    assert "--tasks" in adapt and "--prompts" not in " ".join(adapt)
    # beside a replay of the dataset stage's rows (training tasks only), so they keep their trees
    assert adapt[adapt.index("--replay") + 1] == str(tmp_path / "dataset" / "train.jsonl")
    # both evaluations: the test split, 0-shot, constrained; the first beside the untrained base
    for stage in ("eval-sft", "eval-adapt"):
        cmd = cmds[stage]
        assert cmd[cmd.index("--split") + 1] == "test" and cmd[cmd.index("--shots") + 1] == "0"
    assert cmds["eval-sft"][cmds["eval-sft"].index("--models") + 1].startswith("smollm2-135m,")


def test_bad_invocations_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["pipeline", "--env", "Nowhere-v0", "-o", str(tmp_path / "a")]) == 2
    assert "unknown environment" in capsys.readouterr().err
    assert main(["pipeline", "-o", str(tmp_path / "b"), "--budget-hours", "0"]) == 2
    assert "--budget-hours" in capsys.readouterr().err
    assert main(["pipeline", "-o", str(tmp_path / "c"), "--tasks", "find"]) == 2
    assert "not test tasks" in capsys.readouterr().err
    full = tmp_path / "d"
    full.mkdir()
    (full / "something").write_text("x")
    assert main(["pipeline", "-o", str(full)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (full / "something").read_text() == "x"  # nothing lost


def test_a_resume_with_other_settings_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "pipeline.json").write_text(
        json.dumps({"env": "Foraging-v1", "suite": "foraging-v1", "settings": {}, "stages": {}})
    )
    assert main(["pipeline", "-o", str(out), "--resume", "--tiny"]) == 2
    assert "other settings" in capsys.readouterr().err


@pytest.mark.slow
def test_the_pipeline_runs_end_to_end_and_resumes_after_a_kill(tmp_path: Path) -> None:
    out = tmp_path / "pipe"
    argv = [sys.executable, "-m", "minions.cli", "pipeline", "--tiny", "-o", str(out)]
    proc = subprocess.Popen(
        argv, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 600
    try:
        while time.time() < deadline:
            stages = _state(out).get("stages", {})
            if stages.get("sft", {}).get("status") == "running":
                time.sleep(8)  # the SFT child is loading or training
                break
            assert proc.poll() is None, "the pipeline ended before its SFT stage"
            time.sleep(0.5)
        else:
            pytest.fail("the SFT stage never started")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed = _state(out)["stages"]
    assert killed["dataset"]["status"] == "done" and killed["sft"]["status"] == "running"

    done = subprocess.run([*argv, "--resume"], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    state = _state(out)
    for stage in STAGES:
        assert state["stages"][stage]["status"] == "done", stage
        assert state["stages"][stage]["seconds"] > 0
        assert state["stages"][stage]["peak_mb"] > 0
    assert state["stages"]["dataset"]["runs"] == 1  # done before the kill: not run again
    assert state["stages"]["sft"]["runs"] == 1  # the killed run never finished; this one did
    assert "--resume" in state["stages"]["sft"]["command"]
    table = (out / "pipeline.md").read_text()
    assert all(f"| {stage} | done |" in table for stage in STAGES)
    assert "% exact" in table
    model = out / "model"
    assert json.loads((model / "minions.json").read_text())
    gen = subprocess.run(
        [sys.executable, "-m", "minions.cli", "generate", "Find parts", "--model", str(model)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert gen.returncode == 0, gen.stderr[-2000:]
    assert "<BehaviorTree>" in gen.stdout


USER_ENV = str(Path(__file__).with_name("envs") / "quarry_env.py") + ":QuarryEnv"
"""A user's environment in a file of its own (``tests/envs/quarry_env.py``): no library edit."""


def _run_json(task: str, env: str, model: Path, cwd: Path) -> dict[str, Any]:
    """``minions run TASK --env ENV --model MODEL --json`` in a child process: its record."""
    ran = subprocess.run(
        [sys.executable, "-m", "minions.cli", "run", task, "--env", env, "--model",
         str(model), "--no-gif", "--json"],
        capture_output=True, text=True, timeout=300, cwd=cwd,
    )  # fmt: skip
    assert ran.returncode in (0, 1), ran.stderr[-2000:]
    record: dict[str, Any] = json.loads(ran.stdout)
    return record


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env", "task"),
    [("Zones-v0", "Gather in the north zone."), (USER_ENV, "Take the ore to the dump.")],
    ids=["zones", "user-file"],
)
def test_the_pipeline_on_another_world(tmp_path: Path, env: str, task: str) -> None:
    """The whole loop on a world without a composer: the dataset comes from the search, the
    trainers get the world's robot, the evaluations its suite; ``run`` takes the model."""
    out = tmp_path / "pipe"
    argv = [sys.executable, "-m", "minions.cli", "pipeline", "--tiny", "-o", str(out)]
    done = subprocess.run([*argv, "--env", env], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    state = _state(out)
    assert all(state["stages"][stage]["status"] == "done" for stage in STAGES)
    rows = [json.loads(x) for x in (out / "dataset" / "train.jsonl").read_text().splitlines()]
    assert rows and all(r["method"] == "search" for r in rows)  # no composer, no written trees
    assert {r["env"] for r in rows} == {state["env"]}
    suite = "zones-v0" if env == "Zones-v0" else "quarry-v0"
    assert state["suite"] == suite
    assert f"--suite {suite}" in " ".join(state["stages"]["eval-sft"]["command"])
    assert "--simplify" in state["stages"]["dataset"]["command"]  # searched trees, cut down
    record = _run_json(task, env, out / "model", tmp_path)
    assert record["generation"]["valid"], record  # the world's grammar: its robot's tree
    metrics = record["simulation"]  # simulated in the world it was written for
    assert metrics and ("n_ore_parts" in metrics) == (env == USER_ENV)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env", "task"),
    [("Zones-v0", "Gather in the north zone."), (USER_ENV, "Take the ore to the dump.")],
    ids=["zones", "user-file"],
)
def test_the_goals_first_pipeline(tmp_path: Path, env: str, task: str) -> None:
    """``--goals-first``: the goals stage (an adapter naming goal strings, a searched tree per
    goal string) and its evaluation; ``run`` takes the model and answers with a library tree."""
    out = tmp_path / "pipe"
    argv = [sys.executable, "-m", "minions.cli", "pipeline", "--tiny", "--goals-first"]
    done = subprocess.run(
        [*argv, "-o", str(out), "--env", env], capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    state = _state(out)
    assert set(state["stages"]) == set(GOAL_STAGES)
    assert all(state["stages"][stage]["status"] == "done" for stage in GOAL_STAGES)
    assert "searched trees" in state["stages"]["goals"]["figure"]
    assert "exact" in state["stages"]["eval-goals"]["figure"]
    library = json.loads((out / "model" / "goals.json").read_text())
    assert library["env"] == state["env"] and not (out / "model" / "search-cache.jsonl").exists()
    record = _run_json(task, env, out / "model", tmp_path)
    assert record["generation"]["valid"], record
    assert record["generation"]["goals"] in library["trees"]
    again = subprocess.run(
        [*argv, "-o", str(out), "--env", env, "--resume"], capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert again.returncode == 0 and "done earlier, skipped" in again.stdout


def test_a_user_env_file_is_loaded_or_refused_clearly(tmp_path: Path) -> None:
    from minions import ConfigError
    from sim.env import load_env, registry

    env_id = load_env(USER_ENV)
    assert env_id == "Quarry-v0" and load_env(USER_ENV) == env_id  # imported once
    # a spawned worker gets the file's path, not this process's module name
    assert str(registry[env_id].portable().entry_point).endswith("quarry_env.py:QuarryEnv")
    with pytest.raises(ConfigError, match="does not exist"):
        load_env(str(tmp_path / "nowhere.py") + ":MyEnv")
    not_env = tmp_path / "plain.py"
    not_env.write_text("class MyEnv:\n    pass\n")
    with pytest.raises(ConfigError, match="not an Env subclass"):
        load_env(f"{not_env}:MyEnv")
    with pytest.raises(ConfigError, match="unknown environment 'Nowhere-v0'"):
        load_env("Nowhere-v0")


def test_a_resume_with_more_adapt_iterations_reopens_the_loop(tmp_path: Path) -> None:
    from dataclasses import replace

    from minions.commands.pipeline import Pipeline, for_env
    from sim.suites import get_suite

    suite = get_suite("foraging-v1")
    first = for_env(replace(TINY, adapt_iterations=1), "Foraging-v1", suite, tiny=True)
    pipe = Pipeline(tmp_path, "Foraging-v1", suite, first, 1.0)
    pipe.state["stages"] = {
        "adapt": {"status": "done", "iterations": 1, "seconds": 10.0, "peak_mb": 1.0},
        "eval-adapt": {"status": "done", "seconds": 5.0, "peak_mb": 1.0, "figure": "x"},
    }
    (tmp_path / "eval-adapt").mkdir()
    (tmp_path / "eval-adapt" / "trials.jsonl").write_text("{}\n")
    pipe.save()

    same = Pipeline(tmp_path, "Foraging-v1", suite, first, 1.0)
    same.load()  # as many iterations as were run: nothing reopens
    assert same.done("adapt") and same.done("eval-adapt")

    more = Pipeline(tmp_path, "Foraging-v1", suite, replace(first, adapt_iterations=3), 1.0)
    more.load()
    assert not more.done("adapt") and "eval-adapt" not in more.state["stages"]
    assert (tmp_path / "eval-adapt-1" / "trials.jsonl").is_file()  # the earlier figures stay
    assert not (tmp_path / "eval-adapt").exists()  # the new model gets a fresh evaluation
    assert more.spent() == 15.0  # the moved evaluation's time still counts
    assert "eval-adapt-1" in more.table()
