"""``minions generate`` and ``minions run`` end to end with the embedded model."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from minions.cli import main

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("command", ["generate", "run"])
def test_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for flag in ("--model", "--backend", "--style", "--shots", "--seed", "--no-constrain", "--env"):
        assert flag in out
    if command == "generate":
        assert "--tasks" in out and "--json" in out and "--temperature" in out
    else:
        assert "--out" in out


def test_generate_one_task(capsys: pytest.CaptureFixture[str]) -> None:
    # default: the foraging world's goals-first model names the goals; the tree is its library's
    assert main(["generate", "Find good parts and pick them up", "--max-tokens", "160"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("<BehaviorTree>")
    assert "# valid" in captured.err and "# goals: good " in captured.err
    # the tree-writing adapter by name: the tree decoded under the grammar, forced tokens
    args = ["generate", "Find good parts and pick them up", "--model", "foraging-trees"]
    assert main([*args, "--max-tokens", "160"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("<BehaviorTree>")
    assert "# valid" in captured.err and "forced" in captured.err and "goals" not in captured.err


def test_generate_for_another_world_uses_its_robot_and_model(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from minions import primitives_of
    from sim.envs.zones.robot import ZoneRobot

    task = "Gather in the north zone."
    assert main(["generate", task, "--env", "Zones-v0", "--json", "--max-tokens", "200"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["valid"] is True and row["constrained"] is True
    names = {p.name for p in primitives_of(ZoneRobot)}
    leaves = re.findall(r">([a-z_]+)</(?:Condition|StateAction|ActuatorAction)>", row["tree"])
    assert leaves and set(leaves) <= names
    assert main(["generate", task, "--env", "Nowhere-v0"]) == 2
    assert "unknown environment" in capsys.readouterr().err


def test_generate_tasks_file_as_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tasks = tmp_path / "tasks.txt"
    tasks.write_text("# a comment\nFind good parts\n\nClean the arena\n")
    code = main(
        [
            "generate",
            "--tasks",
            str(tasks),
            "--json",
            "--shots",
            "1",
            "--style",
            "technical",
            "--temperature",
            "0.7",
            "--seed",
            "3",
            "--max-tokens",
            "160",
            "--model",
            "foraging-trees",
        ]
    )
    assert code == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["task"] for r in rows] == ["Find good parts", "Clean the arena"]
    for row in rows:
        assert row["valid"] is True and row["issues"] == [] and row["constrained"] is True
        assert row["tree"].startswith("<BehaviorTree>")
        assert row["tokens_generated"] >= row["tokens_forced"] > 0
        assert row["seconds"] > 0


def test_generate_no_constrain_reports_validity(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["generate", "fly to the moon", "--no-constrain", "--json", "--max-tokens", "40"])
    row = json.loads(capsys.readouterr().out)
    assert row["constrained"] is False
    assert code == (0 if row["valid"] else 1)


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["generate"], "give either a TASK or --tasks FILE"),
        (["generate", "x", "--tasks", "f.txt"], "give either a TASK or --tasks FILE"),
        (["generate", "--tasks", "/nonexistent/tasks.txt"], "cannot read tasks file"),
        (
            ["generate", "x", "--backend", "vllm"],
            "unknown backend 'vllm'; valid: llama, hf, openai",
        ),
        (["generate", "x", "--model", "nope"], "unknown model 'nope'"),
    ],
)
def test_generate_usage_errors(
    argv: list[str], match: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert match in capsys.readouterr().err


def test_run_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "Find the good parts and bring them to the storage",
            "--out",
            str(out),
            "--steps",
            "200",
            "--frames",
            "10",
            "--max-tokens",
            "200",
        ]
    )
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "BehaviorTree" in printed and "task find" in printed and "exact" in printed
    xml = (out / "tree.xml").read_text()
    assert xml.startswith("<BehaviorTree>")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["generation"]["valid"] is True
    assert set(metrics["simulation"]["task_success"]) == {"find", "clean", "maintain"}
    assert metrics["load_and_first_tree_seconds"] > 0
    gif = (out / "run.gif").read_bytes()
    assert gif[:6] in (b"GIF87a", b"GIF89a")


def test_run_json_without_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "run",
            "Clean the arena",
            "--out",
            str(tmp_path),
            "--no-gif",
            "--json",
            "--steps",
            "100",
            "--shots",
            "0",
            "--max-tokens",
            "160",
        ]
    )
    assert code == 0
    record = json.loads(capsys.readouterr().out)
    assert record["simulation"]["steps"] == 100 and record["gif"] is None
    assert not (tmp_path / "run.gif").exists()


def test_run_reports_an_incomplete_tree(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "Find parts", "--out", str(tmp_path), "--max-tokens", "6", "--no-gif"]
    code = main([*argv, "--model", "foraging-trees"])  # a goals-first model writes no tree
    assert code == 1
    assert "token limit (6)" in capsys.readouterr().err
    assert json.loads((tmp_path / "metrics.json").read_text())["simulation"] is None


def test_bench_decode_quick_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "decode", "--quick", "--json", "--backends", "llama,openai"]) == 0
    figures = json.loads(capsys.readouterr().out)
    llama = figures["backends"]["llama"]
    assert set(llama["modes"]) == {"constrained", "unconstrained", "gbnf", "native"}
    for key in (
        "constrained_ms_per_sampled_token",
        "unconstrained_ms_per_sampled_token",
        "mask_ms_per_sampled_token",
    ):
        assert llama[key] > 0, key
    # every mode ran the same policy, and the mask is a part of the constrained step
    assert llama["policy"]["repetition_last_n"] == 64
    assert llama["mask_ms_per_sampled_token"] < llama["constrained_ms_per_sampled_token"]
    constrained = llama["modes"]["constrained"]
    assert constrained["valid"] == constrained["trees"] == 1
    assert constrained["sampled_tokens"] + constrained["forced_tokens"] >= constrained["tokens"]
    assert llama["modes"]["gbnf"]["forced_tokens"] == 0
    assert 0 < llama["forced_share"] < 1
    # the first tree, with the prompt prefix evaluated vs read back from disk, in the same run
    assert llama["first_tree_warm_read_prefix"] is True
    assert 0 < llama["first_tree_warm_seconds"] < llama["first_tree_cold_seconds"]
    assert "openai" in figures["skipped"]
    # where a constrained step's time goes: the forward pass (with the forced tokens) and the loop
    assert constrained["forward_ms_per_sampled_token"] > 0
    assert constrained["loop_ms_per_sampled_token"] >= 0
    assert constrained["tokens_per_forward_pass"] > 1  # forced tokens ride in the passes
    assert llama["ratio_at_equal_forward_passes"] > 0
    assert llama["forced_lookup_ms_per_sampled_token"] > 0
    assert llama["mask_compute_ms_per_sampled_token"] > 0
    assert set(llama["forward_ms_by_batch"]) == {"1", "2", "3", "4"}
