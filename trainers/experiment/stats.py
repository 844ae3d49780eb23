"""Per-trial values from ``trials.jsonl`` rows, and seeded 95% bootstrap intervals for means.

The unit of resampling is the trial (one generated tree); its simulation seeds are averaged
first. One rule holds for every mean, here, in :mod:`.tables` and in :mod:`trainers.evaluate`:
nothing drops out of a denominator.

* A trial whose tree is invalid scores 0 on every measure (it cannot run).
* A failed simulation seed scores 0 on every measure and still counts among the trial's seeds.
  A seed's entry is failed when it is not a dict (``None``, what the runner writes) or is
  ``{"error": ...}`` (what ``sim.tasks`` writes); a seed the row lists with no entry at all
  is missing and counts the same.
* A trial whose seeds all failed therefore scores 0 (never None) and still counts among the
  trials.

:func:`mean_over` is the one mean (a None, a failed or missing value, counts as 0.0);
:func:`seed_mean` and :func:`seed_share` average a trial's seeds through it, and
:func:`bootstrap_mean` / :func:`bootstrap_cells` take their point estimates from it.

* ``metric_share(row, m)`` — the paper's rule per metric: the share of the trial's seeds where
  metric ``m`` is above zero (with one seed, 1 or 0 as in the paper).
* ``success(row)`` — the share of seeds where every metric of the task is above zero.
* ``score(row)`` — the mean continuous task score in [0, 1] (``task.score``; an unknown score
  counts 0 like a failed seed).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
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


def _zeroed(values: Iterable[float | bool | None]) -> list[float]:
    return [0.0 if v is None else float(v) for v in values]


def mean_over(values: Iterable[float | bool | None]) -> float:
    """The mean of every table and summary: a None (failed or missing) counts as 0.0.

    Nothing leaves the denominator; no values at all give 0.0.
    """
    data = _zeroed(values)
    return sum(data) / len(data) if data else 0.0


def ran(entry: object) -> dict[str, Any] | None:
    """One seed's metrics, or None when the seed failed: not a dict, or ``{"error": ...}``."""
    if not isinstance(entry, dict) or "error" in entry:
        return None
    return entry


def failed(entry: object) -> bool:
    """Whether one seed's entry is a failed simulation (see :func:`ran`)."""
    return ran(entry) is None


def seed_mean(
    entries: Iterable[object], measure: Callable[[dict[str, Any]], float | bool | None]
) -> float:
    """The mean of ``measure`` over one trial's seeds, a failed seed (:func:`failed`) as 0."""
    return mean_over(None if (m := ran(e)) is None else measure(m) for e in entries)


def above_zero(metrics: Mapping[str, Any], names: Iterable[str]) -> bool:
    """Every metric of ``names`` above zero in one seed's metrics (the paper's rule)."""
    return all(float(metrics.get(k, 0) or 0) > 0 for k in names)


def seed_share(entries: Iterable[object], names: Sequence[str]) -> float:
    """The share of one trial's seeds where every metric of ``names`` is above zero."""
    return seed_mean(entries, lambda m: above_zero(m, names))


def bootstrap_mean(values: Sequence[float | None], *, resamples: int = RESAMPLES) -> Estimate:
    """The mean of ``values`` (:func:`mean_over`) and its percentile bootstrap interval.

    Seeded and reproducible; a None counts as 0.0. No values at all: NA (``n == 0``).
    """
    data = np.asarray(_zeroed(values), dtype=float)
    if data.size == 0:
        return Estimate(None, None, None, 0)
    rng = np.random.default_rng(SEED)
    means = data[rng.integers(0, data.size, size=(resamples, data.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return Estimate(mean_over(values), float(lo), float(hi), int(data.size))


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
    point = mean_over(mean_over(column) for g in groups for column in g.T.tolist())
    cells = []
    for g in groups:
        idx = rng.integers(0, g.shape[0], size=(resamples, g.shape[0]))
        cells.append(g[idx].mean(axis=1))  # (resamples, metrics)
    means = np.concatenate(cells, axis=1).mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return Estimate(point, float(lo), float(hi), sum(g.shape[0] for g in groups))


def seed_entries(row: Mapping[str, Any]) -> list[object]:
    """One entry per seed of a trial: its metrics, or None where a listed seed has none."""
    entries: list[object] = list(row.get("metrics") or [])
    listed = len(row.get("seeds") or [])
    return entries + [None] * (listed - len(entries))


def metric_share(row: Mapping[str, Any], metric: str) -> float:
    if not row.get("valid"):
        return 0.0
    return seed_share(seed_entries(row), [metric])


def success(row: Mapping[str, Any]) -> float:
    if not row.get("valid"):
        return 0.0
    return seed_share(seed_entries(row), list(row.get("task_metrics") or []))


def score(row: Mapping[str, Any]) -> float:
    if not row.get("valid"):
        return 0.0
    scores = list(row.get("scores") or [])
    entries = seed_entries(row)
    per_seed = [
        None if failed(e) or i >= len(scores) or scores[i] is None else float(scores[i])
        for i, e in enumerate(entries)
    ]
    return mean_over(per_seed)


def _seed_flags(row: Mapping[str, Any], key: str) -> float:
    """The share of the trial's seeds whose ``row[key]`` flag is set; an invalid tree, a failed
    or a missing seed counts 0."""
    if not row.get("valid"):
        return 0.0
    flags = list(row.get(key) or [])
    n = max(len(flags), len(row.get("seeds") or []))
    return mean_over([*map(bool, flags), *([None] * (n - len(flags)))]) if n else 0.0


def exact(row: Mapping[str, Any]) -> float:
    """The share of the trial's seeds where the task succeeded under the exact rule (goals
    met, no side effect)."""
    return _seed_flags(row, "exact")


def paper_success(row: Mapping[str, Any]) -> float:
    """The share of the trial's seeds passing the paper's rule (as recorded per seed)."""
    return _seed_flags(row, "paper_success")
