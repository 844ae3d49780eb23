"""JSONL files that survive a kill: append-only, flushed and fsynced per batch, resumable.

:class:`JsonlWriter` appends one JSON object a line. :meth:`JsonlWriter.write_batch` writes a
batch, flushes and fsyncs, so a kill loses at most the batch being written. A last line that is
not valid JSON is the torn end of such a batch: reading ignores it (with a warning) and a
resumed writer cuts it off (the file is truncated to the last complete line) and reports it. A
last line without its newline that *is* a complete JSON object (a file written by
``json.dump``, or a kill between a line's ``}`` and its newline) is a row like any other; a
resumed writer writes the missing newline before its first row, so rows are never glued
together. :func:`read_rows` reads a file the same way. Each row written by a generator carries a
``key`` (what made it: a structure, an attempt, a seed); a resumed run skips the keys already in
the file and, being seeded, writes the same rows an uninterrupted run would.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

from minions import ConfigError


def _line(data: bytes, pos: int) -> int:
    return data.count(b"\n", 0, pos) + 1


class _Scan(NamedTuple):
    rows: list[dict[str, Any]]
    good: int
    """The byte length the complete rows span (what a resumed writer keeps)."""
    torn: int
    """How many trailing bytes are a torn last line."""
    open_end: bool
    """The last kept row has no final newline (a writer must add it before appending)."""


def _scan(path: Path) -> _Scan:
    """Complete rows, the bytes they span, the torn trailing bytes, and a missing final newline."""
    data = path.read_bytes()
    rows: list[dict[str, Any]] = []
    good = 0
    pos = 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        last = end < 0  # no newline: the last line, a row if it parses, else torn
        if last:
            end = len(data)
        line = data[pos:end]
        if line.strip():
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                if last or (data.find(b"\n", end + 1) < 0 and not data[end + 1 :].strip()):
                    break  # a bad last line: torn
                raise ConfigError(f"{path}: line {_line(data, pos)} is not JSON") from None
            if not isinstance(row, dict):
                if last:
                    break  # a value that is not an object and has no newline: torn
                raise ConfigError(f"{path}: line {_line(data, pos)} is not a JSON object")
            rows.append(row)
        elif last:
            break  # trailing blanks without a newline: cut like a torn line
        pos = end + 1
        good = min(pos, len(data))
    open_end = good == len(data) and good > 0 and not data.endswith(b"\n")
    return _Scan(rows, good, len(data) - good, open_end)


def write_rows(path: str | Path, rows: Iterable[Mapping[str, Any]]) -> None:
    """Write ``rows`` as a whole JSONL file, atomically: a partial file beside ``path`` replaces
    it, so a kill leaves the old file or the new one, never half of either."""
    path = Path(path)
    partial = path.with_name(path.name + ".part")
    partial.write_text("".join(json.dumps(dict(r)) + "\n" for r in rows), encoding="utf-8")
    partial.replace(path)


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Every row of a JSONL file, a last line without its newline included when it parses.

    A torn last line (one that does not parse) is ignored, with a warning.
    """
    p = Path(path)
    try:
        rows, _, torn, _ = _scan(p)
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
    ``resume=True`` keeps its complete rows (``self.existing``) and cuts a torn last line; when
    the last row lacks its newline, the first batch written starts with one.
    """

    def __init__(self, path: str | Path, *, resume: bool = False) -> None:
        self.path = Path(path)
        self.existing: list[dict[str, Any]] = []
        self.dropped_bytes = 0
        self._newline_first = False
        if self.path.exists() and self.path.stat().st_size > 0:
            if not resume:
                raise ConfigError(
                    f"{self.path} exists; pass --resume to continue it or choose another file"
                )
            scan = _scan(self.path)
            self.existing, self.dropped_bytes = scan.rows, scan.torn
            good, self._newline_first = scan.good, scan.open_end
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
        head = "\n" if self._newline_first else ""  # end the newline-less last row first
        data = (head + "\n".join(lines) + "\n").encode("utf-8")
        view = memoryview(data)
        while view:  # one write() in practice: a kill leaves the whole batch or none of it
            view = view[os.write(self._fd, view) :]
        os.fsync(self._fd)
        self._newline_first = False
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
