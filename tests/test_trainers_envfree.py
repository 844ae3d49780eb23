"""No module under ``trainers/`` names an environment's parts, areas, goals or primitives.

The trainers, datasets and the experiment take any environment (``--env``): its robot, task
model, words (:func:`sim.tasks.prompt_writer`) and composer (:meth:`sim.env.Env.composed_trees`)
come from the environment. This test reads every module's code (docstrings and comments are
prose and may give examples) and fails on a string or a name that is one of a registered
environment's primitives, or a string that is a word of its tasks (a part type, an area, a goal
kind or target: ``"scrap"``, ``"storage"``, ``"north"``, ``"aggregate"``) or a task name.
"""

from __future__ import annotations

import ast
import itertools
import re
from pathlib import Path

import sim
from minions.core.errors import ConfigError
from minions.core.primitives import primitives_of
from sim.suites import suites_of
from sim.tasks import list_tasks

TRAINERS = Path(__file__).resolve().parents[1] / "trainers"

ALLOWED = {
    "source": "a results table's column: where a row comes from (ours or the paper's)",
}
"""Strings that are an environment's word by coincidence, each with what it means here."""
ALLOWED_PRIMITIVES = {"stop": "a completion's finish reason (the end token closed it)"}


def _vocabulary() -> tuple[set[str], set[str]]:
    """(primitive names, task words and names) of every environment the library registers."""
    primitives: set[str] = set()
    words: set[str] = set()
    for env in sim.list_envs():
        cls = sim.registry[env].env_class()
        if not cls.__module__.startswith("sim."):  # a test's own world: its words are its own
            continue
        primitives |= set(primitives_of(cls.agent_class).names())
        try:
            tasks = list(list_tasks(env))
        except ConfigError:  # a test's own environment that registers no tasks
            tasks = []
        tasks += [i.task for s in suites_of(env) for i in s.tasks]
        for task in tasks:
            words.add(task.name)
            words |= {w for w in re.split(r"[,:!\s]+", task.name) if w}
    return primitives, words


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
        # attribute docstrings: a bare string right after an assignment
        for field in ("body", "orelse"):
            stmts = getattr(node, field, None)
            if isinstance(stmts, list):
                for a, b in itertools.pairwise(stmts):
                    if (
                        isinstance(a, ast.Assign | ast.AnnAssign)
                        and isinstance(b, ast.Expr)
                        and isinstance(b.value, ast.Constant)
                    ):
                        ids.add(id(b.value))
    return ids


def _offences(path: Path, primitives: set[str], words: set[str]) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    docs = _docstrings(tree)
    out = []
    for node in ast.walk(tree):
        where = f"{path.relative_to(TRAINERS.parent)}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            text = node.value
            tokens = re.findall(r"\w+", text)
            named = [t for t in tokens if t in primitives and t not in ALLOWED_PRIMITIVES]
            if named:
                out.append(f"{where}: primitive {named[0]!r} in {text[:60]!r}")
            elif text.strip() in words and text.strip() not in ALLOWED:
                out.append(f"{where}: task word {text.strip()!r}")
        elif isinstance(node, ast.Name | ast.Attribute):
            name = node.id if isinstance(node, ast.Name) else node.attr
            if name in primitives:
                out.append(f"{where}: primitive {name!r} as a name")
    return out


def test_the_vocabulary_is_the_registered_environments() -> None:
    primitives, words = _vocabulary()
    # both worlds are seen: the check would catch either's words
    assert {"pick_up_part", "state_seek_north_zone"} <= primitives
    assert {"scrap", "storage", "north", "hazard", "aggregate", "find"} <= words


def test_no_trainers_module_names_an_environment() -> None:
    primitives, words = _vocabulary()
    offences = [
        o for path in sorted(TRAINERS.rglob("*.py")) for o in _offences(path, primitives, words)
    ]
    assert not offences, "\n".join(offences)


def test_the_check_catches_a_module_that_names_one(tmp_path: Path) -> None:
    primitives, words = _vocabulary()
    bad = TRAINERS / "_probe_for_the_check.py"
    try:
        bad.write_text(
            '"""A docstring may say scrap and state_seek_north_zone."""\n'
            'PART = "scrap"\n'
            'TREE = "<Condition>is_in_hazard</Condition>"\n'
            "x = is_alone\n",
            encoding="utf-8",
        )
        found = _offences(bad, primitives, words)
    finally:
        bad.unlink()
    assert len(found) == 3, found
