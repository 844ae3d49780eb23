"""``minions tree render|convert|prompt`` end to end through ``minions.cli.main``."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import pytest

from minions.cli import main
from minions.core.btcpp import to_btcpp
from minions.core.primitives import actuator_action, condition, state_action
from minions.core.render import to_ascii, to_dot, to_mermaid
from minions.core.tree import parse_xml


class Scout:
    """An agent of this test file only; the CLI loads it as ``this_file.py:Scout``."""

    @condition(technical="a good part is detected", spoonfed="If you detect a good part")
    def is_good_part_detected(self) -> bool:
        return True

    @actuator_action(technical="pick it up", spoonfed="pick the part up")
    def pick_up_part(self) -> None:
        pass

    @state_action(technical="seek the source", spoonfed="head towards the source area")
    def state_seek_source_area(self) -> None:
        pass


AGENT = f"{__file__}:Scout"
XML = (
    "<BehaviorTree><Selector><Sequence><Condition>is_good_part_detected</Condition>"
    "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
    "<StateAction>state_seek_source_area</StateAction></Selector></BehaviorTree>"
)
TREE = parse_xml(XML)
TECHNICAL = "Your task is to pick it up if a good part is detected; otherwise seek the source."
SPOONFED = (
    "Your task is as follows. If you detect a good part, pick the part up. "
    "Otherwise, head towards the source area."
)


@pytest.fixture
def tree_file(tmp_path: Path) -> Path:
    path = tmp_path / "tree.xml"
    path.write_text(XML, encoding="utf-8")
    return path


@pytest.fixture
def btcpp_file(tmp_path: Path) -> Path:
    path = tmp_path / "tree.btcpp.xml"
    path.write_text(to_btcpp(TREE), encoding="utf-8")
    return path


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "argv",
    [["tree"], ["tree", "render"], ["tree", "convert"], ["tree", "prompt"]],
)
def test_help(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([*argv, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: minions tree")


def test_tree_without_action_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "tree")
    assert code == 2
    assert "render" in out and "convert" in out and "prompt" in out


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ([], to_ascii(TREE)),
        (["--format", "ascii", "--color", "never"], to_ascii(TREE)),
        (["--plain"], to_ascii(TREE, unicode=False)),
        (["--format", "dot"], to_dot(TREE)),
        (["--format", "mermaid"], to_mermaid(TREE)),
    ],
)
def test_render(
    capsys: pytest.CaptureFixture[str], tree_file: Path, args: list[str], expected: str
) -> None:
    code, out, err = run(capsys, "tree", "render", str(tree_file), *args)
    assert (code, err) == (0, "")
    assert out == expected + "\n"


def test_render_colour_always(capsys: pytest.CaptureFixture[str], tree_file: Path) -> None:
    code, out, _ = run(capsys, "tree", "render", str(tree_file), "--color", "always")
    assert code == 0
    assert "\x1b[" in out and "is_good_part_detected" in out


def test_render_btcpp_input_and_output_file(
    capsys: pytest.CaptureFixture[str], btcpp_file: Path, tmp_path: Path
) -> None:
    target = tmp_path / "tree.mmd"
    code, out, _ = run(
        capsys, "tree", "render", str(btcpp_file), "--format", "mermaid", "-o", str(target)
    )
    assert (code, out) == (0, "")
    assert target.read_text(encoding="utf-8") == to_mermaid(TREE) + "\n"


def test_render_stdin(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(XML.encode())))
    code, out, _ = run(capsys, "tree", "render", "-")
    assert (code, out) == (0, to_ascii(TREE) + "\n")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--to", "btcpp"], to_btcpp(TREE)),
        (["--to", "btcpp", "--tree-id", "Forage"], to_btcpp(TREE, tree_id="Forage")),
        (["--to", "minions"], TREE.to_xml(pretty=True) + "\n"),
        (["--to", "minions", "--compact"], XML + "\n"),
    ],
)
def test_convert_from_minions(
    capsys: pytest.CaptureFixture[str], tree_file: Path, args: list[str], expected: str
) -> None:
    code, out, err = run(capsys, "tree", "convert", str(tree_file), *args)
    assert (code, err) == (0, "")
    assert out == expected


def test_convert_round_trip_through_files(
    capsys: pytest.CaptureFixture[str], tree_file: Path, tmp_path: Path
) -> None:
    btcpp = tmp_path / "out.btcpp.xml"
    back = tmp_path / "back.xml"
    assert run(capsys, "tree", "convert", str(tree_file), "--to", "btcpp", "-o", str(btcpp))[0] == 0
    assert run(capsys, "tree", "convert", str(btcpp), "--to", "minions", "-o", str(back))[0] == 0
    assert parse_xml(back.read_text(encoding="utf-8")) == TREE


def test_convert_uses_the_agent_for_actions_without_metadata(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "groot.xml"
    path.write_text(
        '<root BTCPP_format="4"><BehaviorTree ID="T"><Fallback><Sequence>'
        '<Condition ID="is_good_part_detected"/><Action ID="pick_up_part"/></Sequence>'
        '<Action ID="state_seek_source_area"/></Fallback></BehaviorTree></root>',
        encoding="utf-8",
    )
    code, out, _ = run(
        capsys, "tree", "convert", str(path), "--to", "minions", "--compact", "--agent", AGENT
    )
    assert (code, out) == (0, XML + "\n")
    code, out, _ = run(capsys, "tree", "convert", str(path), "--to", "minions", "--compact")
    assert code == 0 and "<ActuatorAction>state_seek_source_area</ActuatorAction>" in out


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--style", "technical"], TECHNICAL + "\n"),
        (["--style", "spoonfed"], SPOONFED + "\n"),
        ([], f"technical: {TECHNICAL}\nspoonfed: {SPOONFED}\n"),
        (["--style", "both"], f"technical: {TECHNICAL}\nspoonfed: {SPOONFED}\n"),
    ],
)
def test_prompt(
    capsys: pytest.CaptureFixture[str], tree_file: Path, args: list[str], expected: str
) -> None:
    code, out, err = run(capsys, "tree", "prompt", str(tree_file), "--agent", AGENT, *args)
    assert (code, err) == (0, "")
    assert out == expected


def test_prompt_json_and_btcpp_input(capsys: pytest.CaptureFixture[str], btcpp_file: Path) -> None:
    code, out, _ = run(capsys, "tree", "prompt", str(btcpp_file), "--agent", AGENT, "--json")
    assert code == 0
    assert json.loads(out) == {"technical": TECHNICAL, "spoonfed": SPOONFED}


def test_prompt_without_agent(capsys: pytest.CaptureFixture[str], tree_file: Path) -> None:
    code, out, _ = run(
        capsys, "tree", "prompt", str(tree_file), "--no-agent", "--style", "technical"
    )
    assert (code, out) == (
        0,
        "Your task is to pick up part if good part detected; otherwise seek source area.\n",
    )


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["tree", "render", "{missing}"], 2, "cannot read '.*missing.xml': No such file"),
        (["tree", "render", "{bad}"], 2, "line 1: malformed XML"),
        (["tree", "render", "{dtd}"], 2, "DTD or entity declarations are refused"),
        (["tree", "render", "{tree}", "--format", "svg"], 2, "invalid choice: 'svg'"),
        (["tree", "convert", "{tree}"], 2, "the following arguments are required: --to"),
        (["tree", "convert", "{tree}", "--to", "json"], 2, "invalid choice: 'json'"),
        (["tree", "prompt", "{tree}", "--style", "layman"], 2, "invalid choice: 'layman'"),
        (
            ["tree", "prompt", "{tree}", "--agent", "no_such_module_xyz:A"],
            2,
            "cannot import module 'no_such_module_xyz'",
        ),
        (["tree", "prompt", "{tree}", "--agent", "nocolon"], 2, "agent must be"),
        (["tree", "convert", "{orphan}", "--to", "minions"], 2, "names no tree"),
        (["tree", "render"], 2, "the following arguments are required: TREE"),
    ],
)
def test_errors(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    tree_file: Path,
    argv: list[str],
    code: int,
    message: str,
) -> None:
    (tmp_path / "bad.xml").write_text("<BehaviorTree><Selector>", encoding="utf-8")
    (tmp_path / "dtd.xml").write_text(
        '<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]><BehaviorTree>&e;</BehaviorTree>',
        encoding="utf-8",
    )
    (tmp_path / "orphan.xml").write_text(
        '<root><BehaviorTree ID="A"><SubTree ID="B"/></BehaviorTree></root>', encoding="utf-8"
    )
    names = {
        "missing": str(tmp_path / "missing.xml"),
        "bad": str(tmp_path / "bad.xml"),
        "dtd": str(tmp_path / "dtd.xml"),
        "orphan": str(tmp_path / "orphan.xml"),
        "tree": str(tree_file),
    }
    argv = [arg.format(**names) for arg in argv]
    try:
        got = main(argv)
    except SystemExit as exc:  # argparse usage errors
        got = int(exc.code or 0)
    out, err = capsys.readouterr()
    assert got == code
    assert out == ""
    assert re.search(message, err), err
    assert "root:" not in err  # no content of another file


def test_unwritable_output_is_a_failure(
    capsys: pytest.CaptureFixture[str], tree_file: Path, tmp_path: Path
) -> None:
    code, _, err = run(
        capsys, "tree", "render", str(tree_file), "-o", str(tmp_path / "no" / "dir" / "x.txt")
    )
    assert code == 1
    assert "cannot write" in err
