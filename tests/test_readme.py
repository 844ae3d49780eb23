"""The README stays a front page: short, its commands runnable, its figures traceable to docs/.

Every ``minions ...`` line in a code block (of the README and of the pages under ``docs/``) names
subcommands that answer ``--help``; every figure of the README's Results table appears in the
file under ``docs/`` its row names, and every other figure of the README in some file there;
every relative link of the README and of ``docs/`` points to a file that exists (and, with an
anchor, to a heading of it). The helpers are checked on bad samples too, so the tests fail when
the README breaks, not only when the helpers do.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
from collections.abc import Iterator
from functools import cache
from pathlib import Path
from typing import TypeAlias

import pytest

from minions.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAX_LINES = 320

FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.M | re.S)
COMMAND = re.compile(r"^\s*(?:\$\s+)?(?:nice(?:\s+-n\s+\d+)?\s+)?(?:\.venv/bin/)?minions\s+(.*)$")
INLINE = re.compile(r"`([^`\n]+)`")
LINK = re.compile(r"\]\(([^)\s]+)\)")
DOC_PATH = re.compile(r"docs/[\w./-]+")
# a figure: a decimal number or a percentage; versions (two dots) are not figures
FIGURE = re.compile(r"(?<![\w.])(\d+\.\d+|\d+(?=%))(?![\w]|\.\d)")

Tree: TypeAlias = dict[str, "Tree"]


# --- helpers ------------------------------------------------------------------------------------


def code_blocks(text: str) -> list[str]:
    """The bodies of the fenced code blocks of a markdown text."""
    return FENCE.findall(text)


def prose(text: str) -> str:
    """The text outside code: fenced blocks, inline code and link targets removed."""
    text = FENCE.sub("", text)
    text = INLINE.sub("", text)
    return LINK.sub("]", text)


def command_lines(text: str) -> list[list[str]]:
    """The words after ``minions`` of every command line in the code blocks of ``text``."""
    found = []
    for block in code_blocks(text):
        for line in block.splitlines():
            match = COMMAND.match(line)
            if match:
                found.append(match.group(1).split())
    return found


def inline_commands(text: str) -> list[list[str]]:
    """The words after ``minions`` of the inline code spans that are commands (the README's
    table of subcommands: ``minions grammar compile\\|sample\\|check``)."""
    spans = (span.replace("\\|", "|") for span in INLINE.findall(FENCE.sub("", text)))
    return [span.split()[1:] for span in spans if span.startswith("minions ")]


def over_limit(text: str) -> bool:
    """Whether a README text is longer than :data:`MAX_LINES`."""
    return len(text.splitlines()) > MAX_LINES


@cache
def subcommand_tree() -> Tree:
    """The CLI's subcommands, nested as argparse holds them (``{"grammar": {"compile": {}}}``)."""

    def walk(parser: argparse.ArgumentParser) -> Tree:
        tree: Tree = {}
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, child in action.choices.items():
                    tree[name] = walk(child)
        return tree

    return walk(build_parser())


def subcommand_paths(words: list[str], tree: Tree) -> list[tuple[str, ...]]:
    """The subcommand paths ``words`` names: the words up to the first option or non-command;
    ``render|convert|prompt`` names each alternative when every one is a subcommand."""
    paths: list[tuple[str, ...]] = [()]
    level = tree
    for word in words:
        if word.startswith("-"):
            break
        choices = word.split("|")
        if word in level:
            paths = [(*p, word) for p in paths]
            level = level[word]
        elif len(choices) > 1 and all(c in level for c in choices):
            paths = [(*p, c) for p in paths for c in choices]
            break  # alternatives end the path: their own subcommands differ
        else:
            break
    return paths


def help_status(path: tuple[str, ...]) -> tuple[int, str]:
    """The exit status and output of ``minions PATH --help``, run in-process."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        try:
            code: int | str | None = main([*path, "--help"])
        except SystemExit as exc:
            code = exc.code
    return (code if isinstance(code, int) else 1), out.getvalue()


def section(text: str, title: str) -> str:
    """The body of the ``## title`` section (up to the next heading of that level or above)."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^#{{1,2}} |\Z)", text, re.M | re.S)
    assert match, f"no '## {title}' section"
    return match.group(1)


def table_rows(text: str) -> list[str]:
    """The data rows of the markdown tables in ``text`` (header and separator rows left out)."""
    rows: list[str] = []
    table: list[str] = []
    for line in [*FENCE.sub("", text).splitlines(), ""]:
        if line.startswith("|"):
            table.append(line)
            continue
        rows += [r for r in table[1:] if not re.fullmatch(r"[|\s:-]+", r)]
        table = []
    return rows


def figures(text: str) -> list[str]:
    """The figures of a text outside code: decimals (``19.2``) and percentages (``0%`` → ``0``)."""
    return FIGURE.findall(prose(text))


def appears(figure: str, text: str) -> bool:
    """``figure`` occurs in ``text`` as a whole number (``19.2`` is not in ``119.25``)."""
    return re.search(rf"(?<![\d.]){re.escape(figure)}(?!\d|\.\d)", text) is not None


def named_docs(row: str) -> list[Path]:
    """The files under docs/ that a table row names (link targets or paths in the text)."""
    return sorted({ROOT / p.rstrip(".") for p in DOC_PATH.findall(row)})


def missing_figures(row: str) -> list[str]:
    """The figures of ``row`` found in none of the docs files it names (all of them, when it
    names none)."""
    texts = [p.read_text(encoding="utf-8") for p in named_docs(row) if p.is_file()]
    return [f for f in figures(row) if not any(appears(f, t) for t in texts)]


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def broken_links(doc: Path) -> list[str]:
    """The relative links of ``doc`` whose file, or whose anchor in it, does not exist."""
    broken = []
    for target in LINK.findall(prose_with_links(doc.read_text(encoding="utf-8"))):
        if re.match(r"[a-z]+:", target):
            continue  # a web address
        name, _, anchor = target.partition("#")
        path = (doc.parent / name).resolve() if name else doc
        if not path.exists() or (path.suffix == ".md" and anchor and anchor not in anchors(path)):
            broken.append(target)
    return broken


def prose_with_links(text: str) -> str:
    """The text outside fenced code and inline code (links kept)."""
    return INLINE.sub("", FENCE.sub("", text))


def anchors(doc: Path) -> set[str]:
    headings = re.findall(r"^#+ (.+)$", FENCE.sub("", doc.read_text(encoding="utf-8")), re.M)
    return {slug(h) for h in headings}


def doc_texts() -> Iterator[tuple[Path, str]]:
    for path in sorted(DOCS.rglob("*")):
        if path.is_file() and path.suffix in {".md", ".json", ".csv", ".jsonl", ".toml"}:
            yield path, path.read_text(encoding="utf-8")


def all_commands() -> list[tuple[str, ...]]:
    """Every distinct subcommand path named by a command line of the README or of docs/."""
    readme = README.read_text(encoding="utf-8")
    lines = command_lines(readme) + inline_commands(readme)
    for doc in sorted(DOCS.rglob("*.md")):
        lines += command_lines(doc.read_text(encoding="utf-8"))
    return sorted({path for words in lines for path in subcommand_paths(words, subcommand_tree())})


# --- the README -----------------------------------------------------------------------------


def test_the_readme_is_short() -> None:
    text = README.read_text(encoding="utf-8")
    assert not over_limit(text), (
        f"README.md has {len(text.splitlines())} lines (at most {MAX_LINES})"
    )


def test_the_readme_opens_with_the_two_commands() -> None:
    text = README.read_text(encoding="utf-8")
    first = code_blocks(text)[0].splitlines()
    assert [line.split()[:2] for line in first] == [["make", "demo"], ["make", "test"]]


def test_the_readme_shows_minions_commands() -> None:
    text = README.read_text(encoding="utf-8")
    assert any(words[:2] == ["experiment", "run"] for words in command_lines(text))
    glance = {words[0] for words in inline_commands(section(text, "The command line at a glance"))}
    assert glance == set(subcommand_tree()), "the table of subcommands lists every subcommand"


@pytest.mark.parametrize("path", all_commands(), ids=lambda p: " ".join(p) or "(none)")
def test_every_command_shown_answers_help(path: tuple[str, ...]) -> None:
    assert path, "a command line names no subcommand"
    code, out = help_status(path)
    assert code == 0, f"minions {' '.join(path)} --help exited {code}: {out[-500:]}"
    assert f"minions {' '.join(path)}" in out


def test_every_results_figure_is_in_the_docs_file_its_row_names() -> None:
    rows = table_rows(section(README.read_text(encoding="utf-8"), "Results"))
    assert rows, "the Results section has a table"
    for row in rows:
        docs = named_docs(row)
        assert docs, f"a Results row names no file under docs/: {row}"
        assert all(p.is_file() for p in docs), f"a Results row names a missing file: {row}"
        assert figures(row), f"a Results row has no figure: {row}"
        assert missing_figures(row) == [], f"{missing_figures(row)} not in {docs}: {row}"


def test_every_other_readme_figure_is_somewhere_under_docs() -> None:
    texts = [t for _, t in doc_texts()]
    figs = figures(README.read_text(encoding="utf-8"))
    missing = sorted({f for f in figs if not any(appears(f, t) for t in texts)})
    assert missing == [], f"README figures found in no file under docs/: {missing}"


@pytest.mark.parametrize(
    "doc",
    [README, *sorted(DOCS.rglob("*.md"))],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_every_relative_link_resolves(doc: Path) -> None:
    assert broken_links(doc) == []


# --- the helpers fail on bad samples ----------------------------------------------------------


BAD = """# x

```bash
minions nosuch-command --flag
$ minions grammar compile --format gbnf
nice -n 10 minions tree render|convert|prompt TREE.xml
make demo
```

## Results

| model | all | from |
| --- | --- | --- |
| a model | 19.2 [14.1, 99.9] and 42% | [suite.md](docs/benchmark/foraging-v1/suite.md) |
| another | 7.7 | no file named |

## Next
"""


def test_command_lines_are_parsed_as_shown() -> None:
    tree = subcommand_tree()
    lines = command_lines(BAD)
    assert lines[0] == ["nosuch-command", "--flag"] and len(lines) == 3
    assert subcommand_paths(lines[0], tree) == [()]
    assert subcommand_paths(lines[1], tree) == [("grammar", "compile")]
    assert subcommand_paths(lines[2], tree) == [
        ("tree", "render"),
        ("tree", "convert"),
        ("tree", "prompt"),
    ]
    assert subcommand_paths(["dataset", "recipe", "compose", "-o", "x"], tree) == [
        ("dataset", "recipe")
    ]


def test_an_unknown_subcommand_fails_help() -> None:
    code, out = help_status(("grammar", "no-such-subcommand"))
    assert code == 2 and "invalid choice" in out


def test_a_figure_missing_from_the_named_file_is_found() -> None:
    rows = table_rows(section(BAD, "Results"))
    assert len(rows) == 2
    assert figures(rows[0]) == ["19.2", "14.1", "99.9", "42"]
    assert missing_figures(rows[0]) == ["99.9", "42"]  # 19.2 and 14.1 are in suite.md
    assert named_docs(rows[1]) == [] and missing_figures(rows[1]) == ["7.7"]


@pytest.mark.parametrize(
    ("figure", "text", "expected"),
    [
        ("19.2", "all 19.2 [14.1, 24.4]", True),
        ("19.2", "119.25", False),
        ("19.2", "19.25", False),
        ("100", "100.0", False),
        ("100", "in 100% of trials", True),
        ("0.0", "0.0 [0.0, 0.0]", True),
    ],
)
def test_figures_match_whole_numbers(figure: str, text: str, expected: bool) -> None:
    assert appears(figure, text) is expected


def test_figures_skip_code_versions_and_links() -> None:
    text = "llama 0.3.36, `torch==2.13.0`, [a](docs/x-1.5.md), 4.9 MB, 97.5% in v1\n```\n1.5\n```\n"
    assert figures(text) == ["4.9", "97.5"]


def test_section_ends_at_the_next_heading() -> None:
    assert "## Next" not in section(BAD, "Results")
    with pytest.raises(AssertionError, match="no '## Nope' section"):
        section(BAD, "Nope")


def test_a_broken_link_is_found(tmp_path: Path) -> None:
    (tmp_path / "there.md").write_text("# A heading (`x`)\n", encoding="utf-8")
    doc = tmp_path / "doc.md"
    doc.write_text(
        "[ok](there.md) [ok](there.md#a-heading-x) [web](https://example.org/) [self](#top)\n"
        "[gone](missing.md) [bad anchor](there.md#nope)\n\n# Top\n`[code](not-a-link.md)`\n",
        encoding="utf-8",
    )
    assert broken_links(doc) == ["missing.md", "there.md#nope"]


def test_the_line_limit_counts_lines() -> None:
    assert not over_limit("line\n" * MAX_LINES)
    assert over_limit("line\n" * (MAX_LINES + 1))


def test_inline_commands_unescape_table_pipes() -> None:
    row = "| `minions tree render\\|convert` | draws | `minions.json` | `make demo` |"
    assert inline_commands(row) == [["tree", "render|convert"]]
    assert subcommand_paths(["tree", "render|convert"], subcommand_tree()) == [
        ("tree", "render"),
        ("tree", "convert"),
    ]
