"""JSONL files that survive a kill: append-only, flushed and fsynced per batch, resumable.

:class:`JsonlWriter` appends one JSON object a line. :meth:`JsonlWriter.write_batch` writes a
batch, flushes and fsyncs, so a kill loses at most the batch being written; when a file is
reopened, a last line without its newline (or one that is not valid JSON) is the torn end of
such a batch: it is cut off (the file is truncated to the last complete line) and reported.
:func:`read_rows` reads a file the same way. Each row written by a generator carries a ``key``
(what made it: a structure, an attempt, a seed); a resumed run skips the keys already in the
file and, being seeded, writes the same rows an uninterrupted run would.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

from minions import ConfigError


def _line(data: bytes, pos: int) -> int:
    return data.count(b"\n", 0, pos) + 1


def _scan(path: Path) -> tuple[list[dict[str, Any]], int, int]:
    """Complete rows, the byte length they span, and how many trailing bytes are torn."""
    data = path.read_bytes()
    rows: list[dict[str, Any]] = []
    good = 0
    pos = 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        if end < 0:
            break  # no newline: a torn last line
        line = data[pos:end]
        if line.strip():
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                if data.find(b"\n", end + 1) < 0 and not data[end + 1 :].strip():
                    break  # a bad last line: torn
                raise ConfigError(f"{path}: line {_line(data, pos)} is not JSON") from None
            if not isinstance(row, dict):
                raise ConfigError(f"{path}: line {_line(data, pos)} is not a JSON object")
            rows.append(row)
        pos = end + 1
        good = pos
    return rows, good, len(data) - good


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Every complete row of a JSONL file (a torn last line is ignored, with a warning)."""
    p = Path(path)
    try:
        rows, _, torn = _scan(p)
    except OSError as exc:
        raise ConfigError(f"cannot read {p}: {exc.strerror or exc}") from None
    if torn:
        warnings.warn(f"{p}: ignoring a torn last line ({torn} bytes)", stacklevel=2)
    return rows


def iter_rows(paths: Iterable[str | Path]) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """``(file, line number, row)`` over several files."""
    for path in paths:
        for i, row in enumerate(read_rows(path), start=1):
            yield str(path), i, row


class JsonlWriter:
    """Appends rows to a JSONL file; see the module docstring.

    ``resume=False`` refuses an existing non-empty file (so nothing is overwritten by accident);
    ``resume=True`` keeps its complete rows (``self.existing``) and cuts a torn last line.
    """

    def __init__(self, path: str | Path, *, resume: bool = False) -> None:
        self.path = Path(path)
        self.existing: list[dict[str, Any]] = []
        self.dropped_bytes = 0
        if self.path.exists() and self.path.stat().st_size > 0:
            if not resume:
                raise ConfigError(
                    f"{self.path} exists; pass --resume to continue it or choose another file"
                )
            self.existing, good, self.dropped_bytes = _scan(self.path)
            if self.dropped_bytes:
                with open(self.path, "r+b") as handle:
                    handle.truncate(good)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self.written = 0

    @property
    def done_keys(self) -> set[str]:
        return {str(r["key"]) for r in self.existing if "key" in r}

    def write_batch(self, rows: Iterable[Mapping[str, Any]]) -> int:
        """Append ``rows``, flush and fsync; returns how many were written."""
        lines = [json.dumps(dict(r), sort_keys=True, ensure_ascii=False) for r in rows]
        if not lines:
            return 0
        data = ("\n".join(lines) + "\n").encode("utf-8")
        view = memoryview(data)
        while view:  # one write() in practice: a kill leaves the whole batch or none of it
            view = view[os.write(self._fd, view) :]
        os.fsync(self._fd)
        self.written += len(lines)
        return len(lines)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> JsonlWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
