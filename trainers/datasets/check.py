"""``minions dataset check``: invalid rows and overlapping prompts in dataset files.

A check fails when it read no rows at all (empty files, or only a torn last line): a check of
nothing is no pass. A file fails when a row is invalid
(:class:`~trainers.datasets.rows.RowChecker`), when a prompt is a copy or a near-copy of one of
the paper's nine evaluation prompts (any task), when the same prompt (normalised) appears in two
files, or when two files hold near-duplicate prompts for the same task. Near-duplicates of
*another* task's prompt are not leakage: "bring good parts to the storage" and "bring good parts
to the construction site" ask for different trees, and telling them apart is what a held-out
task measures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import leakage
from .io import read_rows
from .rows import RowChecker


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
    exact: list[tuple[Where, Where, str]] = field(default_factory=list)
    near: list[tuple[Where, Where, float]] = field(default_factory=list)

    @property
    def empty(self) -> bool:
        """No rows were read from any file: there was nothing to check, so the check fails."""
        return self.rows == 0

    @property
    def ok(self) -> bool:
        return not (self.empty or self.invalid or self.paper or self.exact or self.near)

    def summary(self, limit: int = 20) -> str:
        lines = [f"{self.rows} rows in {len(self.files)} file(s)"]
        for where, issues in self.invalid[:limit]:
            lines.append(f"{where}: invalid row: {'; '.join(issues)}")
        for where, prompt, held in self.paper[:limit]:
            lines.append(
                f"{where}: prompt copies the paper's {held.task}/{held.style} evaluation prompt:"
                f" {prompt!r}"
            )
        for a, b, prompt in self.exact[:limit]:
            lines.append(f"{a} and {b}: the same prompt in two files: {prompt!r}")
        for a, b, sim in self.near[:limit]:
            lines.append(f"{a} and {b}: near-duplicate prompts for the same task ({sim:.2f})")
        counts = (len(self.invalid), len(self.paper), len(self.exact), len(self.near))
        if self.empty:
            lines.append("FAILED: no rows read (empty files, or only a torn last line)")
        elif self.ok:
            lines.append("ok")
        else:
            lines.append(
                "FAILED: {} invalid rows, {} paper-prompt copies, {} exact and {} near "
                "overlaps between files".format(*counts)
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
    for path in paths:
        seen_here: set[str] = set()
        for i, row in enumerate(read_rows(path), start=1):
            report.rows += 1
            where = Where(str(path), i)
            issues = checker.issues(row)
            if issues:
                report.invalid.append((where, issues))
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
