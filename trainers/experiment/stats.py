"""Per-trial values from ``trials.jsonl`` rows, and seeded 95% bootstrap intervals for means.

The unit of resampling is the trial (one generated tree); its simulation seeds are averaged
first. A trial whose tree is invalid scores 0 on every measure (it cannot run); a trial whose
simulations all failed is left out of the task measures (it is still counted for validity).

* ``metric_share(row, m)`` — the paper's rule per metric: the share of the trial's seeds where
  metric ``m`` is above zero (with one seed, 1 or 0 as in the paper).
* ``success(row)`` — the share of seeds where every metric of the task is above zero.
* ``score(row)`` — the mean continuous task score in [0, 1] (``task.score``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

RESAMPLES = 2000
SEED = 0


@dataclass(frozen=True)
class Estimate:
    """A mean with its 95% bootstrap interval and the number of trials behind it."""

    mean: float | None
    lo: float | None
    hi: float | None
    n: int

    def pct(self, value: float | None) -> str:
        return "NA" if value is None else f"{100 * value:.1f}"

    def text(self, *, percent: bool = True) -> str:
        if self.mean is None:
            return "NA"
        if not percent:
            return f"{self.mean:.3f} [{self.lo:.3f}, {self.hi:.3f}]"
        return f"{self.pct(self.mean)} [{self.pct(self.lo)}, {self.pct(self.hi)}]"


def bootstrap_mean(values: Sequence[float | None], *, resamples: int = RESAMPLES) -> Estimate:
    """The mean of ``values`` and its percentile bootstrap interval (seeded, reproducible)."""
    data = np.asarray([v for v in values if v is not None], dtype=float)
    if data.size == 0:
        return Estimate(None, None, None, 0)
    rng = np.random.default_rng(SEED)
    means = data[rng.integers(0, data.size, size=(resamples, data.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return Estimate(float(data.mean()), float(lo), float(hi), int(data.size))


def bootstrap_cells(
    groups: Sequence[np.ndarray[Any, Any]], *, resamples: int = RESAMPLES
) -> Estimate:
    """The mean over table cells, each cell a column mean of its group's trials.

    ``groups`` holds one (trials × metrics) matrix per task; trials are resampled within their
    task (a stratified bootstrap), so every task keeps its weight in each resample.
    """
    groups = [g for g in groups if g.size]
    if not groups:
        return Estimate(None, None, None, 0)
    rng = np.random.default_rng(SEED)
    point = float(np.concatenate([g.mean(axis=0) for g in groups]).mean())
    cells = []
    for g in groups:
        idx = rng.integers(0, g.shape[0], size=(resamples, g.shape[0]))
        cells.append(g[idx].mean(axis=1))  # (resamples, metrics)
    means = np.concatenate(cells, axis=1).mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return Estimate(point, float(lo), float(hi), sum(g.shape[0] for g in groups))


def _seed_metrics(row: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    return [m for m in row.get("metrics") or [] if isinstance(m, Mapping)]


def simulated(row: Mapping[str, Any]) -> bool:
    """Whether the trial counts for the task measures (invalid, or at least one seed ran)."""
    return not row.get("valid") or bool(_seed_metrics(row))


def metric_share(row: Mapping[str, Any], metric: str) -> float | None:
    if not row.get("valid"):
        return 0.0
    seeds = _seed_metrics(row)
    if not seeds:
        return None
    return sum(float(m.get(metric, 0) or 0) > 0 for m in seeds) / len(seeds)


def success(row: Mapping[str, Any]) -> float | None:
    if not row.get("valid"):
        return 0.0
    seeds = _seed_metrics(row)
    if not seeds:
        return None
    names = row.get("task_metrics") or []
    return sum(all(float(m.get(k, 0) or 0) > 0 for k in names) for m in seeds) / len(seeds)


def score(row: Mapping[str, Any]) -> float | None:
    if not row.get("valid"):
        return 0.0
    values = [float(s) for s in row.get("scores") or [] if s is not None]
    return sum(values) / len(values) if values else None
