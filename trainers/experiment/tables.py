"""The paper's four result tables, recomputed from ``trials.jsonl``, with its numbers beside ours.

Every figure is a percentage of trials (or, for the task score, a mean in [0, 1]) with its 95%
bootstrap interval in brackets. The paper's rows (Gemma 3 1B / 4B / 12B, Baseline / Method A /
Method B, from ``minions/data/paper_results.json``) sit in the same tables, marked ``paper``;
ours are marked ``ours``. The paper's baseline is an untrained model without a grammar: the
cell that matches it is our ``unconstrained`` condition of an untrained model.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import stats
from .config import CONDITIONS
from .stats import Estimate

PAPER_METRICS = (
    "good_parts_picked_up",
    "scrap_parts_picked_up",
    "good_parts_in_storage",
    "scrap_parts_in_waste",
)
METHOD_LABELS = {"baseline": "Baseline", "A": "Method A", "B": "Method B"}
SHOT_LABELS = {0: "zero-shot", 1: "one-shot", 2: "two-shot"}


def paper_results() -> dict[str, Any]:
    """The paper's published numbers (percentages; None where it prints NA)."""
    ref = resources.files("minions") / "data" / "paper_results.json"
    data: dict[str, Any] = json.loads(ref.read_text(encoding="utf-8"))
    return data


@dataclass
class Table:
    """One result table: Markdown cells for people, numeric columns for the CSV."""

    name: str
    title: str
    note: str
    header: list[str]
    cells: list[list[str]] = field(default_factory=list)
    records: list[dict[str, Any]] = field(default_factory=list)

    def add(self, cells: Sequence[str], record: Mapping[str, Any]) -> None:
        self.cells.append(list(cells))
        self.records.append(dict(record))

    def markdown(self) -> str:
        lines = [f"### {self.title}", "", self.note, ""]
        lines.append("| " + " | ".join(self.header) + " |")
        lines.append("|" + "|".join(" --- " for _ in self.header) + "|")
        lines += ["| " + " | ".join(row) + " |" for row in self.cells]
        return "\n".join(lines) + "\n"

    def csv(self) -> str:
        keys: list[str] = []
        for record in self.records:
            keys += [k for k in record if k not in keys]
        out = io.StringIO()
        writer = csv.DictWriter(out, fieldnames=keys, lineterminator="\n")
        writer.writeheader()
        for record in self.records:
            writer.writerow({k: _csv_value(record.get(k)) for k in keys})
        return out.getvalue()


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return round(value, 6)
    return value


def _est(record: dict[str, Any], name: str, est: Estimate) -> str:
    record[name] = est.mean
    record[f"{name}_lo"] = est.lo
    record[f"{name}_hi"] = est.hi
    return est.text()


def _score(record: dict[str, Any], est: Estimate) -> str:
    record["score"] = est.mean
    record["score_lo"] = est.lo
    record["score_hi"] = est.hi
    return est.text(percent=False)


def _paper_pct(value: float | None) -> str:
    return "NA" if value is None else f"{value:.1f}"


def _order(rows: Iterable[Mapping[str, Any]], key: str) -> list[Any]:
    return list(dict.fromkeys(r[key] for r in rows))


def _groups(rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, str]]:
    """(model, condition) pairs in first-seen model order and the conditions' order."""
    ranks = {c: i for i, c in enumerate(CONDITIONS)}
    models = _order(rows, "model")
    pairs = {(r["model"], r["condition"]) for r in rows}
    return sorted(pairs, key=lambda p: (models.index(p[0]), ranks.get(p[1], 99), p[1]))


def metric_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Every task metric in the rows, the paper's four first."""
    seen = [m for r in rows for m in r.get("task_metrics") or []]
    return [m for m in PAPER_METRICS if m in seen] + [
        m for m in dict.fromkeys(seen) if m not in PAPER_METRICS
    ]


def _pretty(metric: str) -> str:
    return metric.replace("_parts_", " ").replace("_", " ")


def validity_table(rows: Sequence[Mapping[str, Any]], paper: Mapping[str, Any]) -> Table:
    table = Table(
        "validity",
        "Syntactic validity and hallucination rate by model and condition",
        "Syntactic validity: the tree parses and its structure is one the grammar derives "
        "(any leaf text). Validity: also every leaf is a primitive of the agent, of its node "
        "type. Hallucination: among syntactically valid trees, the share naming a primitive the "
        "agent lacks (the paper: NA where no tree was valid). Paper: "
        f"`{paper['validity']['table']}`.",
        ["source", "model", "condition", "trials", "syntactic validity %", "validity %",
         "hallucination %"],
    )  # fmt: skip
    for model, condition in _groups(rows):
        mine = [r for r in rows if r["model"] == model and r["condition"] == condition]
        record: dict[str, Any] = {
            "source": "ours",
            "model": model,
            "condition": condition,
            "trials": len(mine),
        }
        syn = stats.bootstrap_mean([float(bool(r.get("syntax_valid"))) for r in mine])
        val = stats.bootstrap_mean([float(bool(r.get("valid"))) for r in mine])
        hal = stats.bootstrap_mean(
            [float(bool(r.get("hallucinated"))) for r in mine if r.get("syntax_valid")]
        )
        cells = [
            "ours",
            model,
            condition,
            str(len(mine)),
            _est(record, "syntactic_validity", syn),
            _est(record, "validity", val),
            _est(record, "hallucination", hal),
        ]
        table.add(cells, record)
    for p in paper["validity"]["rows"]:
        method = METHOD_LABELS[p["method"]]
        record = {"source": "paper", "model": p["model"], "condition": method, "trials": 27}
        record["syntactic_validity"] = _frac(p["syntactic_validity"])
        record["hallucination"] = _frac(p["hallucination_rate"])
        table.add(
            [
                "paper",
                p["model"],
                method,
                "27" if p["model"] != "Method mean" else "81",
                _paper_pct(p["syntactic_validity"]),
                "—",
                _paper_pct(p["hallucination_rate"]),
            ],
            record,
        )
    return table


def _frac(value: float | None) -> float | None:
    return None if value is None else value / 100


def _metric_cells(
    mine: Sequence[Mapping[str, Any]], metrics: Sequence[str], task_metrics: Sequence[str]
) -> tuple[list[str], dict[str, Any]]:
    cells: list[str] = []
    record: dict[str, Any] = {}
    for metric in metrics:
        if metric not in task_metrics:
            cells.append("NA")
            record[metric] = None
            continue
        cells.append(_est(record, metric, stats.bootstrap_mean(
            [stats.metric_share(r, metric) for r in mine]
        )))  # fmt: skip
    cells.append(_est(record, "success", stats.bootstrap_mean(
        [stats.success(r) for r in mine]
    )))  # fmt: skip
    cells.append(_score(record, stats.bootstrap_mean(
        [stats.score(r) for r in mine]
    )))  # fmt: skip
    return cells, record


def task_metrics_table(rows: Sequence[Mapping[str, Any]], paper: Mapping[str, Any]) -> Table:
    metrics = metric_columns(rows)
    table = Table(
        "task_metrics",
        "Task metrics by model",
        "Per task, the share of trials whose metric is above zero (the paper's rule; with "
        "several simulation seeds, the share of a trial's seeds, averaged over trials); "
        "success: every metric of the task above zero; score: the continuous task score in "
        "[0, 1]. Invalid trees and failed simulation seeds count as 0. NA: not a metric of the "
        "task. Paper: "
        f"`{paper['task_metrics']['table']}`.",
        ["task", "source", "model", "condition", "trials",
         *[f"{_pretty(m)} %" for m in metrics], "success %", "score"],
    )  # fmt: skip
    for task in _order(rows, "task"):
        of_task = [r for r in rows if r["task"] == task]
        task_metrics = of_task[0].get("task_metrics") or []
        for model, condition in _groups(of_task):
            mine = [r for r in of_task if r["model"] == model and r["condition"] == condition]
            cells, record = _metric_cells(mine, metrics, task_metrics)
            head = {"task": task, "source": "ours", "model": model, "condition": condition}
            table.add(
                [task, "ours", model, condition, str(len(mine)), *cells],
                {**head, "trials": len(mine), **record},
            )
        for p in paper["task_metrics"]["rows"]:
            if p["task"] != task:
                continue
            method = METHOD_LABELS[p["method"]]
            values = p["metrics"]
            cells = [_paper_pct(values[m]) if m in values else "NA" for m in metrics]
            record = {m: _frac(values.get(m)) for m in metrics}
            table.add(
                [task, "paper", p["model"], method, "9", *cells, "—", "—"],
                {"task": task, "source": "paper", "model": p["model"], "condition": method,
                 "trials": 9, **record},
            )  # fmt: skip
    return table


def by_shots_table(rows: Sequence[Mapping[str, Any]], paper: Mapping[str, Any]) -> Table:
    metrics = metric_columns(rows)
    table = Table(
        "task_metrics_by_shots",
        "Task metrics by prompt technique (shots)",
        "As the table above, split by the number of examples in the prompt. The paper's rows "
        "pool its three models (27 trials each). Paper: "
        f"`{paper['task_metrics_by_shots']['table']}`.",
        ["task", "shots", "source", "model", "condition", "trials",
         *[f"{_pretty(m)} %" for m in metrics], "success %", "score"],
    )  # fmt: skip
    for task in _order(rows, "task"):
        of_task = [r for r in rows if r["task"] == task]
        task_metrics = of_task[0].get("task_metrics") or []
        for shots in sorted(_order(of_task, "shots")):
            at = [r for r in of_task if r["shots"] == shots]
            label = SHOT_LABELS.get(shots, f"{shots}-shot")
            for model, condition in _groups(at):
                mine = [r for r in at if r["model"] == model and r["condition"] == condition]
                cells, record = _metric_cells(mine, metrics, task_metrics)
                table.add(
                    [task, label, "ours", model, condition, str(len(mine)), *cells],
                    {"task": task, "shots": shots, "source": "ours", "model": model,
                     "condition": condition, "trials": len(mine), **record},
                )  # fmt: skip
            for p in paper["task_metrics_by_shots"]["rows"]:
                if p["task"] != task or p["shots"] != shots:
                    continue
                method = METHOD_LABELS[p["method"]]
                values = p["metrics"]
                cells = [_paper_pct(values[m]) if m in values else "NA" for m in metrics]
                table.add(
                    [task, label, "paper", "Gemma 3 1B+4B+12B", method, "27", *cells, "—", "—"],
                    {"task": task, "shots": shots, "source": "paper",
                     "model": "Gemma 3 1B+4B+12B", "condition": method, "trials": 27,
                     **{m: _frac(values.get(m)) for m in metrics}},
                )  # fmt: skip
    return table


def performance_cells(
    rows: Sequence[Mapping[str, Any]],
) -> Estimate:
    """The paper's "mean task performance (all metrics)": the mean of the task-metric cells."""
    groups = []
    for task in _order(rows, "task"):
        mine = [r for r in rows if r["task"] == task]
        names = mine[0].get("task_metrics") or [] if mine else []
        if not mine or not names:
            continue
        matrix = np.array([[stats.metric_share(r, m) for m in names] for r in mine], dtype=float)
        groups.append(matrix)
    return stats.bootstrap_cells(groups)


def performance_table(rows: Sequence[Mapping[str, Any]], paper: Mapping[str, Any]) -> Table:
    table = Table(
        "mean_performance",
        "Mean task performance by model and condition",
        "Performance: the mean of the task-metric cells of the task-metrics table (each cell "
        "the share of a task's trials with that metric above zero), with a bootstrap that "
        "resamples trials within each task. Success: the share of trials (seeds) where every "
        "metric of the task is above zero. Score: the mean continuous task score. Paper: "
        f"`{paper['mean_performance']['table']}` — "
        + paper["mean_performance"]["note"]
        + ".",
        ["source", "model", "condition", "trials", "seeds", "performance %", "success %",
         "score"],
    )  # fmt: skip
    for model, condition in _groups(rows):
        mine = [r for r in rows if r["model"] == model and r["condition"] == condition]
        seeds = max((len(r.get("seeds") or []) for r in mine), default=0)
        record: dict[str, Any] = {
            "source": "ours",
            "model": model,
            "condition": condition,
            "trials": len(mine),
            "seeds": seeds,
        }
        cells = [
            "ours",
            model,
            condition,
            str(len(mine)),
            str(seeds),
            _est(record, "performance", performance_cells(mine)),
            _est(record, "success", stats.bootstrap_mean(
                [stats.success(r) for r in mine]
            )),
            _score(record, stats.bootstrap_mean(
                [stats.score(r) for r in mine]
            )),
        ]  # fmt: skip
        table.add(cells, record)
    for p in paper["mean_performance"]["rows"]:
        method = METHOD_LABELS[p["method"]]
        table.add(
            ["paper", p["model"], method, "27", "1", _paper_pct(p["mean_performance"]), "—", "—"],
            {"source": "paper", "model": p["model"], "condition": method, "trials": 27,
             "seeds": 1, "performance": _frac(p["mean_performance"])},
        )  # fmt: skip
    return table


def build_tables(rows: Sequence[Mapping[str, Any]]) -> list[Table]:
    """The four tables of the paper, ours beside its numbers."""
    paper = paper_results()
    return [
        validity_table(rows, paper),
        task_metrics_table(rows, paper),
        by_shots_table(rows, paper),
        performance_table(rows, paper),
    ]


def write_tables(tables: Sequence[Table], directory: str | Path) -> list[Path]:
    """``DIR/tables.md`` and one ``DIR/<name>.csv`` per table."""
    out = Path(directory)
    written = []
    md = ["# Results", ""]
    for table in tables:
        md.append(table.markdown())
        path = out / f"{table.name}.csv"
        path.write_text(table.csv(), encoding="utf-8")
        written.append(path)
    (out / "tables.md").write_text("\n".join(md), encoding="utf-8")
    return [out / "tables.md", *written]
