"""The model worker: one thread owns the model; requests wait in a bounded queue.

A request becomes a :class:`Job` (one or more tasks with one set of sampling parameters) that
the event loop puts on the queue without blocking; a full queue is :class:`QueueFull` (the app
answers 503). The worker thread takes the next job and, when the backend batches (transformers;
llama.cpp through ``LlamaCppBackend.batching()``, which the app builds),
also every job that arrives within ``batch_wait_s`` up to ``max_batch`` tasks, and serves jobs
that can share one ``generate_batch`` call together. A backend that does not batch serves the
jobs one after another in arrival order. A job runs to its end once started: a new
request never interrupts it. A job whose caller gave up (timeout, disconnect) before it started
is dropped.

Several decoders (``minions serve --decoders N``): the worker then has one thread per generator,
each with its own model context, all taking jobs from the one queue. On a CPU, llama.cpp's
threads meet at a spinning barrier after every layer, so two one-thread decoders on two cores
serve more trees per second than one decoder on two threads (``scripts/bench_server.py``).

Which jobs share a batch: ``generate_batch`` takes one :class:`DecodingParams` for all prompts
and gives prompt ``i`` the seed ``seed + i``. Greedy jobs (temperature 0, where the seed does not
matter) with the same style, shots, ``top_p``, ``top_k`` and ``max_tokens`` are merged; a
sampled job keeps its own call, so its seeds, and hence its trees, are the same whether or not
other requests are waiting.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
from collections.abc import Hashable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field, replace

from ..core.errors import ConfigError, MinionsError
from ..generation.backends.base import DecodingParams
from ..generation.generate import Generation, TreeGenerator

log = logging.getLogger("minions.server")


class QueueFull(MinionsError, RuntimeError):
    """The worker's queue is full; try again later (HTTP 503)."""


class WorkerStopped(MinionsError, RuntimeError):
    """The worker is shutting down (HTTP 503)."""


_ids = itertools.count()


@dataclass
class Job:
    """Tasks that one request wants trees for, and where their trees go."""

    tasks: Sequence[str]
    params: DecodingParams
    style: str | None = None
    shots: int | None = None
    future: Future[list[Generation]] = field(default_factory=Future)
    enqueued: float = field(default_factory=time.perf_counter)
    id: int = field(default_factory=lambda: next(_ids))

    def __post_init__(self) -> None:
        if not self.tasks:
            raise ConfigError("a job needs at least one task")

    def batch_key(self) -> Hashable:
        """Jobs with equal keys may share one ``generate_batch`` call."""
        if self.params.temperature == 0:
            return (self.style, self.shots, replace(self.params, seed=0))
        return ("own", self.id)


def backend_batches(generator: TreeGenerator) -> bool:
    """True when the generator's backend decodes several prompts at once.

    Backends say so with their ``batched`` attribute (part of the protocol); a third-party
    backend without one is taken not to batch.
    """
    return bool(getattr(generator.backend, "batched", False))


@dataclass
class WorkerStats:
    jobs: int = 0
    trees: int = 0
    calls: int = 0
    dropped: int = 0
    failed: int = 0
    largest_batch: int = 0
    per_decoder: list[int] = field(default_factory=list)
    """Trees each decoder made (index 0: ``generator``, then ``extra``)."""


class ModelWorker:
    """Serves :class:`Job` s: one thread per :class:`TreeGenerator` (``generator`` and
    ``extra``), all taking jobs from one queue."""

    def __init__(
        self,
        generator: TreeGenerator,
        *,
        max_batch: int = 8,
        max_queue: int = 64,
        batch_wait_s: float = 0.02,
        batching: bool | None = None,
        extra: Sequence[TreeGenerator] = (),
    ) -> None:
        if max_batch < 1 or max_queue < 1 or batch_wait_s < 0:
            raise ConfigError("max_batch and max_queue must be >= 1, batch_wait_s >= 0")
        self.generator = generator
        self.generators = [generator, *extra]
        self.max_batch = max_batch
        self.batch_wait_s = batch_wait_s
        self.batching = max_batch > 1 and (
            backend_batches(generator) if batching is None else batching
        )
        self._queue: queue.Queue[Job] = queue.Queue(maxsize=max_queue)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        self._running: dict[int, int] = {}
        self.stats = WorkerStats(per_decoder=[0] * len(self.generators))

    # ----- lifecycle -----------------------------------------------------------------------

    def start(self) -> None:
        if not self._threads:
            for i, generator in enumerate(self.generators):
                name = "minions-model-worker" + (f"-{i}" if i else "")
                thread = threading.Thread(
                    target=self._loop, args=(i, generator), name=name, daemon=True
                )
                self._threads.append(thread)
                thread.start()

    def stop(self, timeout: float = 30.0) -> None:
        """Stop taking jobs, fail the waiting ones, and wait for the running ones to end."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout)
        self._threads = []
        while True:
            try:
                job = self._queue.get_nowait()
            except queue.Empty:
                break
            if job.future.set_running_or_notify_cancel():
                job.future.set_exception(WorkerStopped("the server is shutting down"))

    @property
    def queued(self) -> int:
        return self._queue.qsize()

    @property
    def running(self) -> int:
        """Tasks being decoded now, over all decoders."""
        return sum(self._running.values())

    @property
    def decoders(self) -> int:
        return len(self.generators)

    # ----- the caller's side ---------------------------------------------------------------

    def submit(self, job: Job) -> Future[list[Generation]]:
        """Queue ``job`` without blocking; raises :class:`QueueFull` when the queue is full."""
        if self._stop.is_set():
            raise WorkerStopped("the server is shutting down")
        try:
            self._queue.put_nowait(job)
        except queue.Full:
            raise QueueFull(
                f"the server is busy: {self._queue.maxsize} requests are already "
                "waiting; retry later"
            ) from None
        return job.future

    # ----- the worker's side ---------------------------------------------------------------

    def _loop(self, index: int, generator: TreeGenerator) -> None:
        while not self._stop.is_set():
            try:
                first = self._queue.get(timeout=0.1)
            except queue.Empty:
                continue
            jobs = [first]
            if self.batching:
                jobs.extend(self._more(len(first.tasks)))
            for group in self._groups(jobs):
                self._serve(group, index, generator)

    def _more(self, have: int) -> list[Job]:
        """Jobs that arrive within ``batch_wait_s`` (or are already waiting), up to the batch."""
        more: list[Job] = []
        deadline = time.perf_counter() + self.batch_wait_s
        while have < self.max_batch:
            remaining = deadline - time.perf_counter()
            try:
                job = (
                    self._queue.get_nowait()
                    if remaining <= 0
                    else self._queue.get(timeout=remaining)
                )
            except queue.Empty:
                break
            more.append(job)
            have += len(job.tasks)
        return more

    def _groups(self, jobs: list[Job]) -> list[list[Job]]:
        """Jobs split into calls: equal batch keys together, at most ``max_batch`` tasks each
        (a single job larger than that keeps its own call), in order of the first arrival."""
        by_key: dict[Hashable, list[list[Job]]] = {}
        for job in jobs:
            calls = by_key.setdefault(job.batch_key(), [[]])
            size = sum(len(j.tasks) for j in calls[-1])
            if calls[-1] and size + len(job.tasks) > self.max_batch:
                calls.append([])
            calls[-1].append(job)
        groups = [call for calls in by_key.values() for call in calls]
        groups.sort(key=lambda call: call[0].enqueued)
        return groups

    def _serve(self, group: list[Job], index: int, generator: TreeGenerator) -> None:
        live = [job for job in group if job.future.set_running_or_notify_cancel()]
        with self._lock:
            self.stats.dropped += len(group) - len(live)
        if not live:
            return
        head = live[0]
        tasks = [task for job in live for task in job.tasks]
        self._running[index] = len(tasks)
        try:
            if len(tasks) == 1:
                gens = [
                    generator.generate(
                        tasks[0], style=head.style, shots=head.shots, params=head.params
                    )
                ]
            else:
                gens = generator.generate_many(
                    tasks, style=head.style, shots=head.shots, params=head.params
                )
        except Exception as exc:  # a failed call fails its requests, never the worker
            log.exception("generation failed")
            with self._lock:
                self.stats.failed += len(live)
            for job in live:
                job.future.set_exception(exc)
            return
        finally:
            self._running[index] = 0
        with self._lock:
            self.stats.calls += 1
            self.stats.jobs += len(live)
            self.stats.trees += len(tasks)
            self.stats.per_decoder[index] += len(tasks)
            self.stats.largest_batch = max(self.stats.largest_batch, len(tasks))
        start = 0
        for job in live:
            job.future.set_result(gens[start : start + len(job.tasks)])
            start += len(job.tasks)
