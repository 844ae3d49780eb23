"""``minions simulate`` and ``minions bench sim`` end to end through ``main``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from minions.cli import main
from sim.envs.foraging.trees import MAINTAIN


@pytest.fixture
def tree_file(tmp_path: Path) -> Path:
    path = tmp_path / "maintain.xml"
    path.write_text(MAINTAIN)
    return path


def test_simulate_json(tree_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(
            [
                "simulate",
                str(tree_file),
                "--steps",
                "200",
                "--agents",
                "6",
                "--parts",
                "4",
                "--seed",
                "3",
                "--json",
            ]
        )
        == 0
    )
    m = json.loads(capsys.readouterr().out)
    assert m["n_agents"] == 6 and m["n_parts"] == 8 and m["steps"] == 200 and m["seed"] == 3
    assert set(m["task_success"]) == {"find", "clean", "maintain"}


def test_simulate_text_and_render(
    tree_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.gif"
    assert main(["simulate", str(tree_file), "--steps", "100", "--render", str(out)]) == 0
    text = capsys.readouterr().out
    assert "good_parts_picked_up" in text and "task maintain" in text and out.stat().st_size
    assert (
        main(
            [
                "simulate",
                str(tree_file),
                "--steps",
                "50",
                "--render",
                str(tmp_path / "x.png"),
                "--executor",
                "reference",
            ]
        )
        == 0
    )


@pytest.mark.parametrize(
    ("xml", "code", "message"),
    [
        (
            "<BehaviorTree><Condition>kill</Condition></BehaviorTree>",
            1,
            "RobotAgent has no Condition 'kill'",
        ),
        (
            "<BehaviorTree><StateAction>is_agent_in_base_area</StateAction></BehaviorTree>",
            1,
            "is a Condition, not a StateAction",
        ),
        ("<BehaviorTree><Condition>", 2, "malformed XML"),
        ("", 2, "empty document"),
    ],
)
def test_simulate_errors_are_messages(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], xml: str, code: int, message: str
) -> None:
    path = tmp_path / "t.xml"
    path.write_text(xml)
    assert main(["simulate", str(path)]) == code
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.startswith("minions simulate:")


def test_simulate_usage_errors(
    tmp_path: Path, tree_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", str(tmp_path / "missing.xml")]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert main(["simulate", str(tree_file), "--render", "x.jpg"]) == 2
    assert main(["simulate", str(tree_file), "--env", "Nope-v0"]) == 2
    assert "unknown environment" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["simulate", "--help"], ["bench", "sim", "--help"]])
def test_help(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0 and "usage" in capsys.readouterr().out


def test_bench_quick_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "sim", "--quick", "--json", "--workers", "2"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["robot_steps_per_s"] > 0 and figures["batched_failed"] == 0
    assert [row["agents"] for row in figures["scaling"]] == [10, 100]
    assert figures["reference_robot_steps_per_s"] == 1.9e4
    # every reference tree is timed and named, and the headline is over all of them
    names = [row["tree"] for row in figures["trees"]]
    assert names == ["maintain", "clean", "find", "sampled (seed 0)"]
    assert figures["sampled_tree_xml"].startswith("<BehaviorTree>")
    mean = sum(row["seconds"] for row in figures["trees"]) / 4
    assert figures["one_simulation_s"] == pytest.approx(mean)


def test_simulate_many_runs(tree_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", str(tree_file), "--runs", "4", "--steps", "300", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"] == 4 and len(out["metrics"]) == 4 and out["seeds"] == [0, 3]
    assert set(out["success_rate"]) == {"find", "clean", "maintain"}
    assert out["success_rate"]["find"] == 1.0
    assert main(["simulate", str(tree_file), "--runs", "2", "--steps", "50"]) == 0
    assert "exact" in capsys.readouterr().out


def test_simulate_tasks_both_rules(tree_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--task scores the runs for any composition: the maintain tree passes find under the
    paper's rule, never under the exact rule; a reversal and a negation parse."""
    argv = ["simulate", str(tree_file), "--runs", "2", "--steps", "1000", "--json"]
    tasks = ["maintain", "find", "good:waste,scrap:storage", "!good,scrap:source"]
    assert main([*argv, *(a for t in tasks for a in ("--task", t))]) == 0
    out = json.loads(capsys.readouterr().out)["tasks"]
    assert set(out) == {"maintain", "find", "good:waste,scrap:storage", "!good,scrap:source"}
    assert out["maintain"]["exact_success_rate"] == 1.0
    assert out["find"]["paper_success_rate"] == 1.0
    assert out["find"]["exact_success_rate"] == 0.0 and out["find"]["mean_score"] == 0.0
    assert out["good:waste,scrap:storage"]["exact_success_rate"] == 0.0
    assert main(["simulate", str(tree_file), "--steps", "50", "--task", "good:moon"]) == 2
    assert "unknown area 'moon'" in capsys.readouterr().err
    assert main(["simulate", str(tree_file), "--runs", "0"]) == 2
