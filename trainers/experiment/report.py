"""``minions experiment tables DIR``: the tables, plots and one-page summary from the trials."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from minions import MissingDependency

from . import stats
from .store import load_trials, read_run
from .tables import Table, build_tables, write_tables


def _penalties(rows: Sequence[Mapping[str, Any]]) -> str:
    """The repetition penalty each model decoded with (a trained model has its own)."""
    by_model: dict[str, set[float]] = {}
    for r in rows:
        penalty = (r.get("decoding") or {}).get("repetition_penalty")
        if penalty is not None:
            by_model.setdefault(str(r["model"]), set()).add(float(penalty))
    if not by_model:
        return "?"
    if len({p for ps in by_model.values() for p in ps}) == 1:
        return f"{next(iter(next(iter(by_model.values()))))}"
    return ", ".join(f"{m} {'/'.join(f'{p:g}' for p in sorted(ps))}" for m, ps in by_model.items())


def _seconds(runs: Sequence[Mapping[str, Any]]) -> float:
    return sum(float(r.get("seconds") or 0) for r in runs)


def _pct(record: Mapping[str, Any], name: str) -> str:
    value = record.get(name)
    if value is None:
        return "NA"
    lo, hi = record[f"{name}_lo"], record[f"{name}_hi"]
    return f"{100 * value:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _paper(value: float | None) -> str:
    return "NA" if value is None else f"{100 * value:.1f}"


def _held_out(tasks: Sequence[str], env: str) -> dict[str, str]:
    """Per task: whether a benchmark suite of ``env`` trains on it or holds it out."""
    from sim.suites import suites_of

    out: dict[str, str] = {}
    for suite in suites_of(env):
        for task in tasks:
            try:
                out[task] = "held out (test)" if suite.is_test(task) else "trained (train)"
            except Exception:
                continue
    return out


def summary(
    rows: Sequence[Mapping[str, Any]], tables: Sequence[Table], run: Mapping[str, Any]
) -> str:
    """A one-page Markdown summary of a run directory."""
    settings = run.get("settings", {})
    runs = run.get("runs", [])
    perf = {(r["model"], r["condition"]): r for r in tables[-1].records if r["source"] == "ours"}
    valid = {(r["model"], r["condition"]): r for r in tables[0].records if r["source"] == "ours"}
    metrics = next(t for t in tables if t.name == "task_metrics").records
    by_task = {(r["task"], r["model"], r["condition"]): r for r in metrics if r["source"] == "ours"}
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    gen = sum(float(r.get("gen_seconds") or 0) for r in rows)
    sims = sum(float(r.get("sim_seconds") or 0) for r in rows)
    lines = [
        "# Experiment summary",
        "",
        f"{len(rows)} trials: {len({r['model'] for r in rows})} models × "
        f"{len({r['condition'] for r in rows})} conditions × "
        f"{len({r['task'] for r in rows})} tasks × {len({r['style'] for r in rows})} styles × "
        f"shots {sorted({r['shots'] for r in rows})}; "
        f"{len(settings.get('seeds', []))} simulation seeds per trial "
        f"({settings.get('steps')} steps, {settings.get('env')}); decoding temperature "
        f"{settings.get('temperature')} (0 = greedy), max {settings.get('max_tokens')} tokens, "
        f"repetition penalty {_penalties(rows)}, prompts "
        f"`{run.get('prompts', '?')}`.",
        "",
        f"Wall time of the runs: {_seconds(runs) / 60:.1f} min over {len(runs)} invocation(s) "
        f"(generation {gen / 60:.1f} min, simulation {sims / 60:.1f} min, summed over trials).",
        "",
        "| source | model | condition | trials | syntactic validity % | validity % | "
        "hallucination % | performance % | success % | score |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key, p in perf.items():
        v = valid.get(key, {})
        score = "NA" if p.get("score") is None else f"{p['score']:.3f}"
        lines.append(
            f"| ours | {key[0]} | {key[1]} | {p['trials']} | {_pct(v, 'syntactic_validity')} | "
            f"{_pct(v, 'validity')} | {_pct(v, 'hallucination')} | {_pct(p, 'performance')} | "
            f"{_pct(p, 'success')} | {score} |"
        )
    paper_valid = {
        (r["model"], r["condition"]): r for r in tables[0].records if r["source"] == "paper"
    }
    for r in tables[-1].records:
        if r["source"] != "paper" or r["model"] == "Method mean":
            continue
        v = paper_valid.get((r["model"], r["condition"]), {})
        lines.append(
            f"| paper | {r['model']} | {r['condition']} | {r['trials']} | "
            f"{_paper(v.get('syntactic_validity'))} | — | {_paper(v.get('hallucination'))} | "
            f"{_paper(r.get('performance'))} | — | — |"
        )
    held = _held_out(tasks, str(settings.get("env") or "Foraging-v1"))
    lines += [
        "",
        "Per task (ours): success % under the paper's rule (every metric of the task above "
        "zero), under the exact rule (goals met, nothing else moved), and the exact score. "
        "Trained or held out: "
        + "; ".join(f"`{t}` {held.get(t, '?')}" for t in tasks)
        + " (the foraging-v1 suite's split: a trained task's figure says little about "
        "following instructions; `minions experiment run --suite foraging-v1` measures that).",
        "",
        "| model | condition | "
        + " | ".join(f"{t} paper % | {t} exact % | {t} score" for t in tasks)
        + " |",
        "| --- | --- |" + " --- | --- | --- |" * len(tasks),
    ]
    for key in perf:
        cells = []
        for task in tasks:
            r = by_task.get((task, *key), {})
            score = "NA" if r.get("score") is None else f"{r['score']:.3f}"
            mine = [x for x in rows if x["task"] == task and (x["model"], x["condition"]) == key]
            exact = (  # rows written before the exact rule existed have no "exact"
                stats.bootstrap_mean([stats.exact(x) for x in mine]).text()
                if mine and all("exact" in x for x in mine)
                else "NA"
            )
            cells += [_pct(r, "success"), exact, score]
        lines.append(f"| {key[0]} | {key[1]} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Brackets: 95% bootstrap intervals over trials (2000 resamples, seed 0). Performance is "
        "the paper's rule (share of trials with each task metric above zero, averaged over the "
        "task-metric cells); the paper's rows are Gemma 3 instruct models (QAT, 8-bit), "
        "27 trials of one simulation each; its Baseline matches our `unconstrained` condition "
        "of an untrained model. Full tables with the paper's per-task cells: `tables.md`.",
        "",
        "Files: `trials.jsonl` (one row per trial), `tables.md`, "
        + ", ".join(f"`{t.name}.csv`" for t in tables)
        + ", `performance.png`, `validity.png`, `metrics.png`, `run.json` (settings, runs).",
    ]
    return "\n".join(lines) + "\n"


def make_report(
    directory: str | Path, *, plots: bool = True, log: Callable[[str], None] | None = None
) -> list[Path]:
    """(Re)write the tables, plots and summary of ``directory`` from its ``trials.jsonl``."""
    out = Path(directory)
    rows = load_trials(out)
    from . import suite

    if suite.is_suite_run(rows):
        return suite.write(out, rows, read_run(out))
    tables = build_tables(rows)
    written = write_tables(tables, out)
    if plots:
        try:
            from .plots import write_plots

            written += write_plots(tables, out)
        except MissingDependency as exc:
            if log is not None:
                log(f"plots skipped: {exc}")
    path = out / "summary.md"
    path.write_text(summary(rows, tables, read_run(out)), encoding="utf-8")
    written.append(path)
    return written
