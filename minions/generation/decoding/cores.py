"""How many CPU cores are free for llama.cpp's decoding threads, measured, not guessed.

llama.cpp's threads meet at a spinning barrier after every layer. On two idle cores two threads
decode a token about 1.5x faster than one; when another process keeps one of the two cores busy,
two threads are about 2x *slower* than one (measured on the 2-core CI machine, SmolLM2-135M
Q4_1). So the right count depends on what else runs, and it changes while a process lives (an
experiment starts its simulation workers after the model is loaded).

:class:`FreeCores` reads the machine's busy time from ``/proc/stat`` and this process's own CPU
time, and counts the cores other processes kept busy since its last reading: the cores left are
the threads to decode with. Where ``/proc/stat`` is missing (not Linux), it answers half the
cores, the old fixed default.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

STAT = Path("/proc/stat")
HZ = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
MIN_WINDOW = 0.1
"""Seconds between two readings below which the last answer stands (``/proc/stat`` counts in
ticks of 1/HZ s, too coarse to judge a shorter window)."""


CPU_MAX = Path("/sys/fs/cgroup/cpu.max")


def _affinity() -> set[int] | None:
    try:
        return set(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def cpu_count() -> int:
    """Cores this process may run on: its affinity mask where the OS has one, capped by a cgroup
    CPU quota (``cpu.max``, a container's ``--cpus``)."""
    mask = _affinity()
    cores = len(mask) if mask else (os.cpu_count() or 1)
    try:
        quota, period = CPU_MAX.read_text().split()[:2]
        if quota != "max":
            cores = min(cores, max(1, int(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return max(1, cores)


def _busy_seconds() -> float | None:
    """Seconds the cores this process may run on spent busy since boot (the ``cpuN`` lines of its
    affinity mask; the ``cpu`` total without one), or None without ``/proc/stat``."""
    try:
        lines = STAT.read_text().splitlines()
    except OSError:
        return None
    mask = _affinity()
    busy = 0
    seen = False
    for line in lines:
        fields = line.split()
        if len(fields) < 6 or not fields[0].startswith("cpu"):
            continue
        name = fields[0][3:]
        if (mask is None and name) or (
            mask is not None and (not name.isdigit() or int(name) not in mask)
        ):
            continue
        ticks = [int(x) for x in fields[1:9]]
        # user nice system idle iowait irq softirq steal: all but idle and iowait are busy
        busy += sum(ticks) - ticks[3] - ticks[4]
        seen = True
    return busy / HZ if seen else None


def _own_seconds() -> float:
    t = os.times()
    return t.user + t.system


def _reading() -> tuple[float, float, float] | None:
    busy = _busy_seconds()
    if busy is None:
        return None
    return time.monotonic(), busy, _own_seconds()


_IMPORTED = _reading()
"""The reading when this module was imported: a backend made soon after (the model loads in
between) judges its first tree over that window instead of a too-short one."""
FRESH = 30.0
"""Seconds for which the import-time reading stands in for a new backend's first."""


class FreeCores:
    """``free()``: the cores that processes other than this one left idle since the last call
    (at least 1, at most :func:`cpu_count`)."""

    def __init__(self, cores: int | None = None) -> None:
        self.cores = cores or cpu_count()
        self._fallback = max(1, self.cores // 2)
        self._last = self._fallback
        fresh = _IMPORTED is not None and time.monotonic() - _IMPORTED[0] < FRESH
        self._mark = _IMPORTED if fresh else _reading()

    def free(self) -> int:
        now = _reading()
        if now is None or self._mark is None:
            return self._fallback
        wall = now[0] - self._mark[0]
        if wall < MIN_WINDOW:
            return self._last
        others = (now[1] - self._mark[1]) - (now[2] - self._mark[2])
        busy_cores = max(0.0, others / wall)
        self._mark = now
        # a core counts as taken when others used more than a third of it: a thread sharing a
        # core with a busy process stalls every barrier
        self._last = max(1, min(self.cores, self.cores - int(busy_cores + 2 / 3)))
        return self._last


class ThreadShare:
    """The cores of one process split among the decoders decoding in it right now.

    Several llama.cpp contexts in one process (``minions serve --decoders N``) see each other's
    work as this process's own, which :class:`FreeCores` does not count. Each decoder holds the
    share while it decodes a tree (:meth:`decoding`) and asks :meth:`threads` before every
    forward pass: alone it decodes on every free core, beside another on half of them, so the
    spinning barriers of two contexts never share a core.
    """

    def __init__(self, cores: int | None = None) -> None:
        self.cores = cores or cpu_count()
        self._active = 0
        self._lock = threading.Lock()

    @property
    def active(self) -> int:
        return self._active

    @contextmanager
    def decoding(self) -> Iterator[None]:
        with self._lock:
            self._active += 1
        try:
            yield
        finally:
            with self._lock:
                self._active -= 1

    def threads(self, free: int | None = None) -> int:
        """Threads for one decoder now: ``free`` (default: all of :attr:`cores`) over the
        decoders active, at least 1."""
        cores = min(self.cores, free) if free else self.cores
        return max(1, cores // max(1, self._active))
