"""Rows as a Hugging Face ``datasets.Dataset`` and as trl's chat-format records.

:func:`chat_records` turns rows into what trl's ``SFTTrainer`` takes: ``{"messages": [system, user,
assistant]}`` (or ``{"prompt": [...], "completion": [...]}``), with the system and user messages
from a :class:`minions.generation.prompts.PromptBuilder` — the same prompt ``minions generate``
builds, so training and inference prompts are identical — and the row's tree as the assistant's
answer. The row's ``task`` rides along for a reward (``make_reward`` reads it).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from minions import MissingDependency

from .io import read_rows


class MessageBuilder(Protocol):
    def messages(self, task: str) -> list[dict[str, str]]: ...


def load_rows(paths: str | Path | Sequence[str | Path]) -> list[dict[str, Any]]:
    items = [paths] if isinstance(paths, (str, Path)) else list(paths)
    return [row for p in items for row in read_rows(p)]


def to_dataset(rows: str | Path | Sequence[str | Path] | Iterable[Mapping[str, Any]]) -> Any:
    """A ``datasets.Dataset`` of rows (from files or row dicts); ``metrics`` stays as dicts."""
    try:
        import datasets
    except ImportError:
        raise MissingDependency("datasets", "train") from None
    if isinstance(rows, (str, Path)) or (
        isinstance(rows, Sequence) and rows and isinstance(rows[0], (str, Path))
    ):
        items = load_rows(rows)  # type: ignore[arg-type]
    else:
        items = [dict(r) for r in rows]  # type: ignore[union-attr,arg-type]
    return datasets.Dataset.from_list(items)


def default_builder(agent: Any = None) -> MessageBuilder:
    """The zero-shot prompt builder ``minions generate`` uses for ``agent`` (default robot)."""
    from minions import load_agent
    from minions.generation.prompts import PromptBuilder

    if agent is None or isinstance(agent, str):
        agent = load_agent(agent or "sim.robot:RobotAgent")
    return PromptBuilder(agent)


def chat_records(
    rows: Iterable[Mapping[str, Any]],
    builder: MessageBuilder | None = None,
    *,
    format: str = "messages",
) -> list[dict[str, Any]]:
    """trl chat records, one per row (see the module docstring)."""
    if format not in ("messages", "prompt-completion"):
        raise ValueError(f"format must be messages or prompt-completion, got {format!r}")
    builders: dict[str, MessageBuilder] = {}
    out = []
    for row in rows:
        if builder is None:
            agent = str(row.get("agent") or "sim.robot:RobotAgent")
            if agent not in builders:
                builders[agent] = default_builder(agent)
            b = builders[agent]
        else:
            b = builder
        prompt = b.messages(str(row["prompt"]))
        answer = [{"role": "assistant", "content": str(row["tree"])}]
        record: dict[str, Any] = (
            {"messages": [*prompt, *answer]}
            if format == "messages"
            else {"prompt": prompt, "completion": answer}
        )
        record["task"] = row.get("task")
        record["style"] = row.get("style")
        out.append(record)
    return out


def write_chat(
    rows: Iterable[Mapping[str, Any]],
    out: str | Path,
    builder: MessageBuilder | None = None,
    *,
    format: str = "messages",
) -> int:
    """Write :func:`chat_records` as JSONL; returns the number of records."""
    records = chat_records(rows, builder, format=format)
    Path(out).write_text(
        "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in records), encoding="utf-8"
    )
    return len(records)
