"""The simulator filter: rules over a tree's metrics, parsed without ``eval``.

A rule is ``METRIC OP NUMBER``: ``good_parts_in_storage > 0``, ``parts_dropped_in_waste[1] >= 2``
(an element of a list metric), ``task_score.maintain >= 0.5`` (a key of a dict metric),
``score(clean) > 0.4`` / ``success(find) == 1`` (a task's score or success, any composition).
OP is one of ``> >= < <= == !=``. A rule holds for a tree when it holds for the mean of the
metric over the tree's seeds; a tree passes when every rule holds (the paper's metric filter
is ``good_parts_picked_up > 0`` and friends). A bad rule is a ``ConfigError`` that says what was
wrong and, for an unknown metric, which metrics there are.
"""

from __future__ import annotations

import operator
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from minions import ConfigError

from . import tasks as T

_OPS: dict[str, Callable[[float, float], bool]] = {
    ">=": operator.ge,
    "<=": operator.le,
    "==": operator.eq,
    "!=": operator.ne,
    ">": operator.gt,
    "<": operator.lt,
}
_RULE = re.compile(
    r"""^\s*
    (?:(?P<fn>score|success)\(\s*(?P<task>[A-Za-z0-9_:,\s]+?)\s*\)
      |(?P<name>[A-Za-z_][A-Za-z0-9_]*)(?:\.(?P<key>[A-Za-z0-9_:,]+))?(?:\[(?P<index>\d+)\])?)
    \s*(?P<op>>=|<=|==|!=|>|<)\s*
    (?P<value>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*$""",
    re.VERBOSE,
)


@dataclass(frozen=True)
class Rule:
    """One parsed rule (see the module docstring)."""

    text: str
    op: str
    value: float
    name: str = ""
    key: str | None = None
    index: int | None = None
    fn: str | None = None
    task: Any = None

    @classmethod
    def parse(cls, text: str) -> Rule:
        m = _RULE.match(text)
        if m is None:
            raise ConfigError(
                f"cannot parse filter rule {text!r}: write METRIC OP NUMBER, e.g. "
                "'good_parts_in_storage>0', 'parts_dropped_in_waste[1]>=2', "
                "'task_score.maintain>=0.5', 'score(clean)>0.4'; OP is one of " + " ".join(_OPS)
            )
        fn = m.group("fn")
        task = T.get_task(" ".join(m.group("task").split())) if fn else None
        index = m.group("index")
        return cls(
            text=text.strip(),
            op=m.group("op"),
            value=float(m.group("value")),
            name=m.group("name") or "",
            key=m.group("key"),
            index=None if index is None else int(index),
            fn=fn,
            task=task,
        )

    def value_of(self, metrics: Mapping[str, Any]) -> float:
        """The rule's quantity in one run's metrics (``ConfigError`` when it has none)."""
        if self.fn == "score":
            return T.score(self.task, metrics)
        if self.fn == "success":
            return float(T.success(self.task, metrics))
        if self.name not in metrics:
            numeric = sorted(
                k for k, v in metrics.items() if isinstance(v, (int, float, list, dict))
            )
            raise ConfigError(
                f"filter rule {self.text!r}: no metric {self.name!r}; metrics: {', '.join(numeric)}"
            )
        value: Any = metrics[self.name]
        if self.key is not None:
            if not isinstance(value, Mapping) or self.key not in value:
                raise ConfigError(f"filter rule {self.text!r}: {self.name} has no key {self.key!r}")
            value = value[self.key]
        if self.index is not None:
            if not isinstance(value, Sequence) or self.index >= len(value):
                raise ConfigError(
                    f"filter rule {self.text!r}: {self.name} has no element {self.index}"
                )
            value = value[self.index]
        if isinstance(value, bool):
            return float(value)
        if not isinstance(value, (int, float)):
            raise ConfigError(
                f"filter rule {self.text!r}: {self.name} is not a number"
                + (" (index it, e.g. [0])" if isinstance(value, list) else "")
            )
        return float(value)

    def holds(self, runs: Sequence[Mapping[str, Any]]) -> bool:
        """Whether the rule holds for the mean over ``runs`` (one metrics dict per seed)."""
        if not runs:
            return False
        mean = sum(self.value_of(m) for m in runs) / len(runs)
        return _OPS[self.op](mean, self.value)


@dataclass(frozen=True)
class Filter:
    """Every rule must hold; no rules keeps everything."""

    rules: tuple[Rule, ...] = ()

    @classmethod
    def parse(cls, rules: Sequence[str]) -> Filter:
        return cls(tuple(Rule.parse(r) for r in rules))

    def check(self, metrics: Sequence[Mapping[str, Any]]) -> None:
        """Raise ``ConfigError`` when a rule names something ``metrics`` lacks."""
        for rule in self.rules:
            rule.value_of(metrics[0])

    def accepts(self, runs: Sequence[Mapping[str, Any]]) -> bool:
        return all(rule.holds(runs) for rule in self.rules)

    def __str__(self) -> str:
        return " and ".join(r.text for r in self.rules) or "(no rule)"
