"""The benchmark suite's tables: exact success per task kind, beside the floors and the ceiling.

Rows of a ``--suite`` run (``trials.jsonl`` rows with ``suite``, ``split``, ``task_kind``,
``exact``) are grouped by model, condition and shot count. A trial's value is the share of its
seeds where the exact rule held (:func:`.stats.exact`); a cell is the mean over its trials with
a 95% bootstrap interval stratified by task (every task keeps its weight in each resample). The
floors (the best constant tree, random grammar samples) and the ceiling (the oracle tree per
task) come from ``DIR/floors.json`` (:mod:`.floors`): one value per task, averaged the same way.
The untrained base is a model of the grid: run it beside the trained one.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import stats

KIND_ORDER = ("reversal", "negation", "unseen-pair", "held-out-paper")


def is_suite_run(rows: Sequence[Mapping[str, Any]]) -> bool:
    return bool(rows) and all(r.get("suite") for r in rows)


def _kinds(rows: Sequence[Mapping[str, Any]], floors: Mapping[str, Any]) -> list[str]:
    seen = {str(r.get("task_kind")) for r in rows} | set((floors.get("kinds") or {}).values())
    return [k for k in KIND_ORDER if k in seen] + sorted(seen - set(KIND_ORDER))


def _cell(rows: Sequence[Mapping[str, Any]], measure: Any) -> stats.Estimate:
    by_task: dict[str, list[float]] = {}
    for r in rows:
        by_task.setdefault(str(r["task"]), []).append(float(measure(r)))
    return stats.bootstrap_cells([np.asarray(v, dtype=float)[:, None] for v in by_task.values()])


def _floor_cell(per_task: Mapping[str, Mapping[str, float]], names: Sequence[str]) -> float | None:
    values = [per_task[n]["exact"] for n in names if n in per_task]
    return stats.mean_over(values) if values else None


def records(
    rows: Sequence[Mapping[str, Any]], floors: Mapping[str, Any] | None = None
) -> list[dict[str, Any]]:
    """One record per line of the table: the oracle, each (model, condition, shots), the floors."""
    floors = floors or {}
    kinds = _kinds(rows, floors)
    kind_of = dict(floors.get("kinds") or {})
    kind_of |= {str(r["task"]): str(r.get("task_kind")) for r in rows}
    out: list[dict[str, Any]] = []

    def floor(label: str, per_task: Mapping[str, Mapping[str, float]]) -> dict[str, Any]:
        rec: dict[str, Any] = {"row": label, "trials": len(per_task)}
        for kind in kinds:
            names = [n for n, k in kind_of.items() if k == kind]
            rec[kind] = _floor_cell(per_task, names)
        rec["all"] = _floor_cell(per_task, list(per_task))
        rec["paper_rule"] = stats.mean_over([v["paper"] for v in per_task.values()])
        rec["score"] = stats.mean_over([v["score"] for v in per_task.values()])
        return rec

    if floors.get("oracle"):
        out.append(floor("oracle tree per task (ceiling)", floors["oracle"]["tasks"]))
    groups: dict[tuple[str, str, int], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r["model"]), str(r["condition"]), int(r["shots"])), []).append(r)
    for (model, condition, shots), mine in groups.items():
        rec: dict[str, Any] = {
            "row": f"{model} ({condition}, {shots}-shot)",
            "model": model,
            "condition": condition,
            "shots": shots,
            "trials": len(mine),
        }
        for kind in kinds:
            part = [r for r in mine if r.get("task_kind") == kind]
            est = _cell(part, stats.exact) if part else None
            rec[kind] = None if est is None else est.mean
            if est is not None:
                rec[f"{kind}_lo"], rec[f"{kind}_hi"] = est.lo, est.hi
        est = _cell(mine, stats.exact)
        rec["all"], rec["all_lo"], rec["all_hi"] = est.mean, est.lo, est.hi
        rec["paper_rule"] = _cell(mine, stats.paper_success).mean
        rec["score"] = _cell(mine, stats.score).mean
        rec["validity"] = stats.mean_over([bool(r.get("valid")) for r in mine])
        out.append(rec)
    if floors.get("constant"):
        out.append(floor("best constant tree (floor)", floors["constant"]["tasks"]))
    if floors.get("random"):
        n = floors["random"].get("trees", "?")
        out.append(floor(f"random grammar trees, {n} (floor)", floors["random"]["tasks"]))
    return out


def _pct(rec: Mapping[str, Any], key: str) -> str:
    value = rec.get(key)
    if value is None:
        return "—"
    if f"{key}_lo" in rec and rec[f"{key}_lo"] is not None:
        return f"{100 * value:.1f} [{100 * rec[f'{key}_lo']:.1f}, {100 * rec[f'{key}_hi']:.1f}]"
    return f"{100 * value:.1f}"


def table_md(
    rows: Sequence[Mapping[str, Any]],
    floors: Mapping[str, Any] | None,
    run: Mapping[str, Any] | None = None,
) -> str:
    floors = floors or {}
    recs = records(rows, floors)
    kinds = _kinds(rows, floors)
    settings = (run or {}).get("settings", {})
    suite = rows[0].get("suite") if rows else floors.get("suite")
    split = rows[0].get("split") if rows else floors.get("split")
    seeds = settings.get("seeds") or floors.get("seeds") or []
    head = ["", *kinds, "all", "paper rule (all)", "score (all)", "trials"]
    lines = [
        f"# {suite} {split} split: exact success %",
        "",
        f"{len({r['task'] for r in rows})} tasks, {len(rows)} trials; {len(seeds)} evaluation "
        f"seeds per trial ({seeds[0] if seeds else '?'}..), {settings.get('steps', '?')} steps; "
        f"decoding temperature {settings.get('temperature', '?')} (0 = greedy), max "
        f"{settings.get('max_tokens', '?')} tokens. A trial succeeds on a seed when every goal "
        "is met and there is no side effect (the exact rule of the environment's tasks); the "
        "paper's rule (each metric above zero; where the environment has none, its exact rule) "
        "is beside it. Brackets: 95% bootstrap over "
        "trials, stratified by task. Floors and ceiling: one tree per task or for all tasks, "
        "chosen on training seeds, scored on the same evaluation seeds.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + " --- |" * len(head),
    ]
    for rec in recs:
        cells = [str(rec["row"]), *(_pct(rec, k) for k in kinds), _pct(rec, "all")]
        cells += [_pct(rec, "paper_rule")]
        cells += ["—" if rec.get("score") is None else f"{rec['score']:.3f}", str(rec["trials"])]
        lines.append("| " + " | ".join(cells) + " |")
    adapted: dict[str, set[str]] = {}
    for r in rows:
        if r.get("adapted"):
            adapted.setdefault(str(r["model"]), set()).add(str(r["task"]))
    for model, tasks in adapted.items():
        lines += [
            "",
            f"`{model}` was adapted (`minions train adapt` or `train goals`, from the task specs "
            f"alone: its own prompts, training seeds) to {len(tasks)} of these tasks: "
            + ", ".join(f"`{t}`" for t in sorted(tasks))
            + ". Its figures on them measure adaptation, not instructions never trained on.",
        ]
    if floors.get("constant"):
        tree = floors["constant"]["tree"]
        lines += [
            "",
            f"The best constant tree ({floors['constant']['candidates']} candidates):",
            "",
        ]
        lines += ["```xml", tree, "```"]
    by_task = _per_task(rows, floors)
    if by_task:
        lines += ["", "Per task (exact success %):", ""]
        cols = list(next(iter(by_task.values())))
        lines.append("| task | kind | " + " | ".join(cols) + " |")
        lines.append("|" + " --- |" * (len(cols) + 2))
        for task, vals in by_task.items():
            kind = (floors.get("kinds") or {}).get(task) or next(
                (str(r.get("task_kind")) for r in rows if r["task"] == task), ""
            )
            lines.append(
                f"| `{task}` | {kind} | "
                + " | ".join("—" if v is None else f"{100 * v:.1f}" for v in vals.values())
                + " |"
            )
    return "\n".join(lines) + "\n"


def _per_task(
    rows: Sequence[Mapping[str, Any]], floors: Mapping[str, Any]
) -> dict[str, dict[str, float | None]]:
    tasks = list(dict.fromkeys([*(floors.get("kinds") or {}), *(str(r["task"]) for r in rows)]))
    groups = list(dict.fromkeys((r["model"], r["condition"], r["shots"]) for r in rows))
    out: dict[str, dict[str, float | None]] = {}
    for task in tasks:
        vals: dict[str, float | None] = {}
        if floors.get("oracle"):
            vals["oracle"] = (floors["oracle"]["tasks"].get(task) or {}).get("exact")
        for g in groups:
            mine = [r for r in rows if (r["model"], r["condition"], r["shots"]) == g]
            mine = [r for r in mine if r["task"] == task]
            vals[f"{g[0]} {g[2]}-shot"] = (
                stats.mean_over([stats.exact(r) for r in mine]) if mine else None
            )
        if floors.get("constant"):
            vals["constant"] = (floors["constant"]["tasks"].get(task) or {}).get("exact")
        if floors.get("random"):
            vals["random"] = (floors["random"]["tasks"].get(task) or {}).get("exact")
        out[task] = vals
    return out


def write(
    directory: str | Path, rows: Sequence[Mapping[str, Any]], run: Mapping[str, Any]
) -> list[Path]:
    """``suite.md`` and ``suite.csv`` of a suite run directory."""
    out = Path(directory)
    floors_path = out / "floors.json"
    floors = json.loads(floors_path.read_text(encoding="utf-8")) if floors_path.exists() else {}
    md = out / "suite.md"
    md.write_text(table_md(rows, floors, run), encoding="utf-8")
    recs = records(rows, floors)
    keys = list(dict.fromkeys(k for r in recs for k in r))
    path = out / "suite.csv"
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        for rec in recs:
            writer.writerow({k: rec.get(k) for k in keys})
    return [md, path]
