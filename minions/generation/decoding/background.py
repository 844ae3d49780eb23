"""One function on a short-lived thread, for work that overlaps a forward pass.

A :class:`Job` starts its thread at once and :meth:`Job.result` joins it. The thread ends with
its function, so no worker outlives the work: a process that forks simulation workers after
decoding (``sim.evaluate`` forks only while no other thread runs) still forks. The work done this
way drops the GIL (llguidance computing a mask; llama.cpp's calls through ctypes), so it runs on a
second core while the caller evaluates the model.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class Job(Generic[T]):
    """``fn()`` running on its own thread; :meth:`result` waits for it and returns its value
    (or raises what it raised)."""

    def __init__(self, fn: Callable[[], T], *, name: str = "minions-job") -> None:
        self._fn = fn
        self._value: T | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self._value = self._fn()
        except BaseException as exc:  # handed to the caller by result()
            self._error = exc

    def result(self) -> T:
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value  # type: ignore[return-value]
