"""``minions dataset check``: invalid rows, evaluation data and overlapping prompts in dataset
files.

A check fails when it read no rows at all (empty files, or only a torn last line): a check of
nothing is no pass. A file fails when a row

* is invalid (:class:`~trainers.datasets.rows.RowChecker`);
* holds a benchmark suite's test task (compared by effect, against the suites of the row's
  environment, :func:`sim.suites.suites_of`): test tasks are held out for evaluation;
* was simulated on the benchmark's evaluation seeds (10^6 up, :func:`sim.suites.check_train_seeds`);
* has a prompt that is a copy or a near-copy of one of the paper's nine evaluation prompts (any
  task);
* has a prompt that shares a run of five words with any evaluation prompt (the paper's nine and
  every suite's test prompts, :func:`~trainers.datasets.leakage.shared_run`; a prompt already
  reported as a copy of one is not reported again);

and files fail when the same prompt (normalised) appears in two of them, or two of them hold
near-duplicate prompts for the same task. Near-duplicates of *another* task's prompt are not
leakage: "bring good parts to the storage" and "bring good parts to the construction site" ask
for different trees, and telling them apart is what a held-out task measures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sim.suites import EVAL_SEED_START

from . import leakage
from .io import read_rows
from .rows import RowChecker

DEFAULT_ENV = "Foraging-v1"
"""The environment of a row that names none (a row without ``env`` is invalid too)."""


@dataclass(frozen=True)
class Where:
    file: str
    line: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}"


@dataclass
class CheckReport:
    rows: int = 0
    files: list[str] = field(default_factory=list)
    invalid: list[tuple[Where, list[str]]] = field(default_factory=list)
    paper: list[tuple[Where, str, leakage.HeldOut]] = field(default_factory=list)
    shared: list[tuple[Where, str, str, leakage.HeldOut]] = field(default_factory=list)
    """(where, prompt, the shared words, the evaluation prompt)"""
    test_tasks: list[tuple[Where, str, str]] = field(default_factory=list)
    """(where, the row's task, the suite that holds it out)"""
    eval_seeds: list[tuple[Where, list[int]]] = field(default_factory=list)
    exact: list[tuple[Where, Where, str]] = field(default_factory=list)
    near: list[tuple[Where, Where, float]] = field(default_factory=list)

    @property
    def empty(self) -> bool:
        """No rows were read from any file: there was nothing to check, so the check fails."""
        return self.rows == 0

    @property
    def ok(self) -> bool:
        return not (
            self.empty
            or self.invalid
            or self.paper
            or self.shared
            or self.test_tasks
            or self.eval_seeds
            or self.exact
            or self.near
        )

    def summary(self, limit: int = 20) -> str:
        lines = [f"{self.rows} rows in {len(self.files)} file(s)"]
        for where, issues in self.invalid[:limit]:
            lines.append(f"{where}: invalid row: {'; '.join(issues)}")
        for where, prompt, held in self.paper[:limit]:
            lines.append(
                f"{where}: prompt copies the paper's {held.task}/{held.style} evaluation prompt:"
                f" {prompt!r}"
            )
        for where, prompt, words, held in self.shared[:limit]:
            lines.append(
                f"{where}: prompt shares the words {words!r} with the {held.task}/{held.style} "
                f"evaluation prompt {held.text!r}: {prompt!r}"
            )
        for where, task, suite in self.test_tasks[:limit]:
            lines.append(
                f"{where}: row of the {suite} test task {task!r} (held out for evaluation)"
            )
        for where, seeds in self.eval_seeds[:limit]:
            lines.append(
                f"{where}: simulated on evaluation seeds {seeds[:5]}"
                f" (from {EVAL_SEED_START:,} up: the benchmark's)"
            )
        for a, b, prompt in self.exact[:limit]:
            lines.append(f"{a} and {b}: the same prompt in two files: {prompt!r}")
        for a, b, sim in self.near[:limit]:
            lines.append(f"{a} and {b}: near-duplicate prompts for the same task ({sim:.2f})")
        if self.empty:
            lines.append("FAILED: no rows read (empty files, or only a torn last line)")
        elif self.ok:
            lines.append("ok")
        else:
            lines.append(
                f"FAILED: {len(self.invalid)} invalid rows, {len(self.paper)} paper-prompt "
                f"copies, {len(self.shared)} prompts sharing {leakage.RUN} words with an "
                f"evaluation prompt, {len(self.test_tasks)} test-task rows, "
                f"{len(self.eval_seeds)} rows on evaluation seeds, {len(self.exact)} exact and "
                f"{len(self.near)} near overlaps between files"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "rows": self.rows,
            "no_rows_read": self.empty,
            "files": self.files,
            "invalid": [{"at": str(w), "issues": i} for w, i in self.invalid],
            "paper": [
                {"at": str(w), "prompt": p, "held_out": f"{h.task}/{h.style}"}
                for w, p, h in self.paper
            ],
            "shared_runs": [
                {
                    "at": str(w),
                    "prompt": p,
                    "words": words,
                    "held_out": f"{h.task}/{h.style}",
                    "held_out_prompt": h.text,
                }
                for w, p, words, h in self.shared
            ],
            "test_tasks": [{"at": str(w), "task": t, "suite": s} for w, t, s in self.test_tasks],
            "eval_seeds": [{"at": str(w), "seeds": s} for w, s in self.eval_seeds],
            "exact": [{"at": [str(a), str(b)], "prompt": p} for a, b, p in self.exact],
            "near": [{"at": [str(a), str(b)], "similarity": s} for a, b, s in self.near],
        }


def check_files(paths: Sequence[str | Path]) -> CheckReport:
    """Check every row of ``paths`` and the prompts between them (see the module docstring)."""
    report = CheckReport(files=[str(p) for p in paths])
    checker = RowChecker()
    held = leakage.paper_prompts()
    held_tokens = [(h, leakage.tokens(h.text)) for h in held]
    first_seen: dict[str, tuple[Where, str]] = {}
    by_task: dict[Any, dict[str, list[tuple[Where, tuple[str, ...]]]]] = {}
    paper_memo: dict[str, leakage.HeldOut | None] = {}
    run_memo: dict[str, tuple[str, leakage.HeldOut] | None] = {}
    test_memo: dict[tuple[str, str], str | None] = {}
    for path in paths:
        seen_here: set[str] = set()
        for i, row in enumerate(read_rows(path), start=1):
            report.rows += 1
            where = Where(str(path), i)
            issues = checker.issues(row)
            if issues:
                report.invalid.append((where, issues))
            task = row.get("task")
            if isinstance(task, str):
                env = row.get("env") if isinstance(row.get("env"), str) else DEFAULT_ENV
                key_t = (str(env), task)
                if key_t not in test_memo:
                    test_memo[key_t] = _holding_suite(task, str(env))
                suite = test_memo[key_t]
                if suite is not None:
                    report.test_tasks.append((where, task, suite))
            seeds = row.get("seeds")
            if isinstance(seeds, list):
                late = [s for s in seeds if isinstance(s, int) and s >= EVAL_SEED_START]
                if late:
                    report.eval_seeds.append((where, late))
            prompt = row.get("prompt")
            if not isinstance(prompt, str):
                continue
            key = leakage.normalise(prompt)
            toks = tuple(key.split())
            if key not in paper_memo:
                paper_memo[key] = next(
                    (h for h, ht in held_tokens if leakage.is_near(toks, ht)), None
                )
            hit = paper_memo[key]
            if hit is not None:
                report.paper.append((where, prompt, hit))
            else:
                if key not in run_memo:
                    run_memo[key] = leakage.shared_run(prompt)
                shared = run_memo[key]
                if shared is not None:
                    report.shared.append((where, prompt, shared[0], shared[1]))
            if key in seen_here:
                continue
            seen_here.add(key)
            if key in first_seen and first_seen[key][0].file != str(path):
                report.exact.append((first_seen[key][0], where, prompt))
            first_seen.setdefault(key, (where, prompt))
            by_task.setdefault(row.get("task"), {}).setdefault(str(path), []).append((where, toks))
    for files in by_task.values():
        names = list(files)
        for a in range(len(names)):
            for b in range(a + 1, len(names)):
                for wa, ta in files[names[a]]:
                    for wb, tb in files[names[b]]:
                        if ta != tb and leakage.is_near(ta, tb):
                            report.near.append((wa, wb, round(leakage.similarity(ta, tb), 3)))
    return report


def _holding_suite(task: str, env: str) -> str | None:
    """The name of a suite of ``env`` whose test split holds ``task`` (by effect), or None (no
    suite does; or the task or environment is unknown, which the row check reports)."""
    from minions import ConfigError
    from sim.suites import suites_of

    try:
        for suite in suites_of(env):
            if suite.is_test(task):
                return suite.name
    except ConfigError:
        return None
    return None
