"""The result plots as PNG (matplotlib, the ``plot`` extra): performance, validity, metrics.

Each plot reads the records of the tables (:mod:`.tables`), so a figure never disagrees with a
table. Our bars carry their 95% bootstrap intervals; the paper's bars (pale, hatched) have none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from minions import MissingDependency

from .tables import Table

OURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise MissingDependency("matplotlib", "plot") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(record: Mapping[str, Any]) -> str:
    return f"{record['model']}\n{record['condition']}"


def _bars(
    ax: Any,
    records: Sequence[Mapping[str, Any]],
    measures: Sequence[tuple[str, str]],
    *,
    scale: float = 100.0,
) -> None:
    """Grouped bars: one group per record, one bar per measure, intervals where known."""
    n = max(1, len(measures))
    width = 0.8 / n
    for j, (key, name) in enumerate(measures):
        for paper in (False, True):
            xs: list[float] = []
            heights: list[float] = []
            errs: list[list[float]] = [[], []]
            for i, record in enumerate(records):
                value = record.get(key)
                if value is None or (record.get("source") == "paper") != paper:
                    continue
                lo, hi = record.get(f"{key}_lo"), record.get(f"{key}_hi")
                xs.append(i + (j - (n - 1) / 2) * width)
                heights.append(value * scale)
                errs[0].append(max(0.0, (value - lo) * scale) if lo is not None else 0.0)
                errs[1].append(max(0.0, (hi - value) * scale) if hi is not None else 0.0)
            if not xs:
                continue
            if paper:
                ax.bar(
                    xs, heights, width, color=OURS[j % len(OURS)], alpha=0.35, hatch="//",
                    edgecolor="#404040",
                )  # fmt: skip
            else:
                ax.bar(
                    xs, heights, width, color=OURS[j % len(OURS)], yerr=errs, capsize=2, label=name
                )
    ax.set_xticks(range(len(records)))
    ax.set_xticklabels([_label(r) for r in records], rotation=60, ha="right", fontsize=7)
    ax.grid(axis="y", alpha=0.3)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def write_plots(tables: Sequence[Table], directory: str | Path) -> list[Path]:
    """``performance.png``, ``validity.png`` and ``metrics.png`` in ``directory``."""
    plt = _pyplot()
    out = Path(directory)
    by_name = {t.name: t for t in tables}
    written = []

    perf = by_name["mean_performance"].records
    fig, ax = plt.subplots(figsize=(max(6.0, 0.55 * len(perf) + 2), 4.5))
    _bars(ax, perf, [("performance", "performance (paper's rule)"), ("score", "task score")])
    ax.set_ylabel("% (score × 100)")
    ax.set_ylim(0, 100)
    ax.set_title("Mean task performance by model and condition (paper: pale, hatched)")
    ax.legend(fontsize=8)
    written.append(_save(fig, out / "performance.png"))
    plt.close(fig)

    val = by_name["validity"].records
    fig, ax = plt.subplots(figsize=(max(6.0, 0.55 * len(val) + 2), 4.5))
    _bars(
        ax,
        val,
        [
            ("syntactic_validity", "syntactic validity"),
            ("validity", "valid for the agent"),
            ("hallucination", "hallucination"),
        ],
    )
    ax.set_ylabel("% of trials")
    ax.set_ylim(0, 105)
    ax.set_title("Validity and hallucination (paper: pale, hatched)")
    ax.legend(fontsize=8)
    written.append(_save(fig, out / "validity.png"))
    plt.close(fig)

    table = by_name["task_metrics"]
    tasks = list(dict.fromkeys(r["task"] for r in table.records))
    metric_keys = [k for k in table.records[0] if _is_metric(table, k)] if table.records else []
    fig, axes = plt.subplots(
        1, max(1, len(tasks)), figsize=(5 * max(1, len(tasks)), 4.8), squeeze=False
    )
    for ax, task in zip(axes[0], tasks, strict=False):
        records = [r for r in table.records if r["task"] == task]
        used = [m for m in metric_keys if any(r.get(m) is not None for r in records)]
        _bars(ax, records, [(m, m.replace("_", " ")) for m in used])
        ax.set_ylim(0, 105)
        ax.set_title(task)
        ax.legend(fontsize=6)
    axes[0][0].set_ylabel("% of trials with the metric above zero")
    written.append(_save(fig, out / "metrics.png"))
    plt.close(fig)
    return written


def _is_metric(table: Table, key: str) -> bool:
    skip = {"task", "source", "model", "condition", "trials", "success", "score", "shots"}
    return key not in skip and not key.endswith(("_lo", "_hi"))
