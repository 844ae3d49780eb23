"""``DIR/trials.jsonl``: one JSON object per trial, appended one whole line at a time.

A run that is killed mid-write leaves at most one truncated last line; :func:`load_trials` drops
it and :class:`TrialLog` cuts it off before appending, so the file stays one object per line.
When a cell was run twice (a changed model file), the later row wins.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from minions import ConfigError

TRIALS = "trials.jsonl"
RUN = "run.json"

KEY_FIELDS = ("model", "condition", "task", "style", "shots", "trial", "prompt")
"""The fields that name one trial of the grid."""


def trial_key(row: Mapping[str, Any]) -> tuple[Any, ...]:
    return tuple(row.get(k) for k in KEY_FIELDS)


def _read_lines(path: Path) -> tuple[list[dict[str, Any]], int]:
    """Complete rows and the byte length of the file's complete lines."""
    data = path.read_bytes() if path.exists() else b""
    end = data.rfind(b"\n") + 1  # a last line without its newline is a torn write
    rows: list[dict[str, Any]] = []
    for number, line in enumerate(data[:end].splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{path}: line {number} is not JSON ({exc.msg})") from None
        if not isinstance(row, dict):
            raise ConfigError(f"{path}: line {number} is not a JSON object")
        rows.append(row)
    return rows, end


def load_trials(directory: str | Path) -> list[dict[str, Any]]:
    """The trials of a run directory, one per cell (the latest), in file order."""
    path = Path(directory) / TRIALS
    if not path.exists():
        raise ConfigError(f"{path} does not exist (run `minions experiment run -o DIR` first)")
    rows, _ = _read_lines(path)
    latest: dict[tuple[Any, ...], int] = {}
    for index, row in enumerate(rows):
        latest[trial_key(row)] = index
    return [rows[i] for i in sorted(latest.values())]


class TrialLog:
    """Appends trial rows to ``DIR/trials.jsonl``; each row is one ``write`` of one line."""

    def __init__(self, directory: str | Path) -> None:
        self.path = Path(directory) / TRIALS
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rows, end = _read_lines(self.path)
        if self.path.exists() and self.path.stat().st_size != end:
            with self.path.open("r+b") as f:  # drop the torn last line before appending
                f.truncate(end)
        self.rows = rows

    @staticmethod
    def peek(directory: str | Path) -> dict[tuple[Any, ...], dict[str, Any]]:
        """The latest row of each cell of ``directory`` (empty when it has none), read-only."""
        path = Path(directory) / TRIALS
        rows, _ = _read_lines(path) if path.exists() else ([], 0)
        return {trial_key(row): row for row in rows}

    def done(self) -> dict[tuple[Any, ...], dict[str, Any]]:
        """The latest row of each cell."""
        return {trial_key(row): row for row in self.rows}

    def append(self, rows: Iterable[Mapping[str, Any]]) -> None:
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            for row in rows:
                data = (json.dumps(row, sort_keys=True, default=_jsonable) + "\n").encode()
                while data:  # one write per line; a short write (disk full) continues it
                    data = data[os.write(fd, data) :]
                self.rows.append(dict(row))
            os.fsync(fd)
        finally:
            os.close(fd)


def _jsonable(value: Any) -> Any:
    if hasattr(value, "item"):  # numpy scalars
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def read_run(directory: str | Path) -> dict[str, Any]:
    path = Path(directory) / RUN
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path} is not JSON: {exc.msg}") from None
    return data if isinstance(data, dict) else {}


def write_run(directory: str | Path, data: Mapping[str, Any]) -> None:
    path = Path(directory) / RUN
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n", encoding="utf-8")
    os.replace(tmp, path)
