from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from minions.cli import COMMANDS, build_parser, main

AGENT = "tests.conftest:Rover"


def _subcommands() -> list[list[str]]:
    parser = build_parser()
    found: list[list[str]] = []

    def walk(p: object, prefix: list[str]) -> None:
        for action in getattr(p, "_actions", []):
            choices = getattr(action, "choices", None)
            if isinstance(choices, dict):
                for name, sub in choices.items():
                    found.append([*prefix, name])
                    walk(sub, [*prefix, name])

    walk(parser, [])
    return found


def test_every_written_command_is_listed() -> None:
    names = {cmd[0] for cmd in _subcommands()}
    assert {"validate", "grammar", "bench"} <= names
    assert names <= set(COMMANDS)


def test_the_listed_help_lines_are_the_modules_own() -> None:
    sub: Any = next(
        a for a in build_parser()._actions if isinstance(getattr(a, "choices", None), dict)
    )
    listed = {a.dest: a.help for a in sub._choices_actions}
    assert listed == COMMANDS


def test_help_imports_only_what_the_command_needs() -> None:
    import subprocess
    import sys

    code = (
        "import sys; from minions.cli import main\n"
        "try: main({argv!r})\n"
        "except SystemExit: pass\n"
        "print(sorted(m for m in ('numpy', 'lxml', 'minions.core.tree', 'sim', 'trainers') "
        "if m in sys.modules))"
    )
    for argv, expected in ((["--help"], "[]"), (["nope"], "[]")):
        out = subprocess.run(
            [sys.executable, "-c", code.format(argv=argv)], capture_output=True, text=True
        )
        assert out.stdout.strip().splitlines()[-1] == expected, (argv, out.stdout, out.stderr)
    out = subprocess.run(
        [sys.executable, "-c", code.format(argv=["validate", "--help"])],
        capture_output=True,
        text=True,
    )
    assert "usage: minions validate" in out.stdout and "'trainers'" not in out.stdout


@pytest.mark.parametrize("argv", [[], *_subcommands()], ids=lambda a: " ".join(a) or "minions")
def test_help_everywhere(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([*argv, "--help"])
    assert info.value.code == 0
    assert "usage: minions" in capsys.readouterr().out


def test_no_command_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_usage_error_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["validate"])
    assert info.value.code == 2


def _write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


VALID = (
    "<BehaviorTree><Sequence><Condition>sees_rock</Condition>"
    "<ActuatorAction>drill</ActuatorAction></Sequence></BehaviorTree>"
)


def test_validate_valid_xml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", _write(tmp_path, "t.xml", VALID), "--agent", AGENT]) == 0
    assert "t.xml: valid" in capsys.readouterr().out


def test_validate_invalid_names_problem_and_place(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = VALID.replace("drill<", "fly<")
    assert main(["validate", _write(tmp_path, "t.xml", bad), "--agent", AGENT]) == 1
    out = capsys.readouterr().out
    assert "invalid" in out and "/BehaviorTree/Sequence/ActuatorAction" in out
    assert "'fly' is not a primitive of Rover" in out and "line 1" in out


def test_validate_jsonl_json_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = [
        json.dumps({"tree": VALID}),
        json.dumps({"tree": "<BehaviorTree/>"}),
        "{oops",
        json.dumps({"no": "tree"}),
    ]
    path = _write(tmp_path, "d.jsonl", "\n".join(lines) + "\n")
    assert main(["validate", path, "--agent", AGENT, "--json"]) == 1
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["valid"] for r in rows] == [True, False, False, False]
    # an empty root breaks both the grammar (a child is missing) and BehaviorTree's one child
    assert {issue["code"] for issue in rows[1]["issues"]} == {"missing-node", "too-few-children"}
    assert set(rows[1]["issues"][0]) >= {"code", "message", "line", "path"}
    assert rows[2]["issues"][0]["code"] == "input"
    assert rows[0]["source"].endswith("d.jsonl:1")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["validate", "/no/such/file.xml"], "no such file"),
        (["validate", "README.md"], "expected a .xml or .jsonl file"),
        (
            ["validate", "tests/corpus/valid/one_action.xml", "--agent", "nope"],
            "package.module:Class",
        ),
        (
            [
                "validate",
                "tests/corpus/valid/one_action.xml",
                "--agent",
                AGENT,
                "--grammar",
                "missing.json",
            ],
            "does not exist",
        ),
    ],
)
def test_validate_usage_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_grammar_compile_and_sample_round_trip(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "g.gbnf"
    assert main(["grammar", "compile", "--agent", AGENT, "-o", str(out)]) == 0
    assert out.read_text().splitlines()[2].startswith("root ::= ")
    assert main(["grammar", "compile", "--agent", AGENT, "--format", "lark"]) == 0
    assert "start: " in capsys.readouterr().out
    assert main(["grammar", "sample", "-n", "25", "--seed", "4", "--agent", AGENT]) == 0
    sampled = capsys.readouterr().out
    rows = [json.loads(line) for line in sampled.splitlines()]
    assert len(rows) == 25 and all("genotype" in r for r in rows)
    path = _write(tmp_path, "s.jsonl", sampled)
    assert main(["validate", path, "--agent", AGENT]) == 0
    assert capsys.readouterr().out.count(": valid") == 25
    assert main(["grammar", "sample", "-n", "25", "--seed", "4", "--agent", AGENT]) == 0
    assert capsys.readouterr().out == sampled


def test_grammar_sample_params_and_placeholders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    params = _write(tmp_path, "p.json", json.dumps({"SEQn": {"list_always": 2}, "B": {"only": 0}}))
    assert main(["grammar", "sample", "-n", "5", "--params", params, "--placeholders"]) == 0
    for line in capsys.readouterr().out.splitlines():
        tree = json.loads(line)["tree"]
        assert tree.count("<Sequence>") == 2 and "<Selector>" in tree and ">...<" in tree
    bad = _write(tmp_path, "bad.json", json.dumps({"SEQn": {"list_maxx": 2}}))
    assert main(["grammar", "sample", "--params", bad, "--placeholders"]) == 2
    assert "unknown parameter(s) list_maxx" in capsys.readouterr().err


def test_grammar_check(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["grammar", "check"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["start"] == "B" and info["max_depth"] == 4
