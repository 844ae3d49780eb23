"""What one app owns: settings, the generator and its model worker, the simulation pool.

:class:`ServerState` loads the model (in a background thread when the app got settings only),
warms it up, starts the :class:`~minions.server.worker.ModelWorker`, and turns a request's
sampling options into :class:`DecodingParams` and a queued :class:`Job` into trees or an
:class:`HTTPException` (503 busy or loading, 504 timeout, 422 bad options).
"""

from __future__ import annotations

import asyncio
import copy
import logging
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

from fastapi import HTTPException

from ..core.errors import MinionsError
from ..core.primitives import load_agent
from ..core.validate import Validator
from ..generation.backends.base import DecodingParams
from ..generation.generate import Generation, TreeGenerator
from .settings import ServerSettings
from .worker import Job, ModelWorker, QueueFull, WorkerStopped

log = logging.getLogger("minions.server")


class ServerState:
    """What one app owns: settings, the generator and its worker, the simulation pool."""

    def __init__(
        self, settings: ServerSettings, generator: TreeGenerator | None, model_id: str | None
    ) -> None:
        self.settings = settings
        self.generator = generator
        self.worker: ModelWorker | None = None
        self.status: Literal["ok", "loading", "error"] = "loading"
        self.detail: str | None = None
        self.model_id = model_id or _model_id(settings, generator)
        self.created = int(time.time())
        self.agent = load_agent(settings.agent)
        self.validator = (
            generator.validator
            if generator is not None
            else Validator(_grammar(settings.grammar), self.agent)
        )
        self.sim_pool: ThreadPoolExecutor | None = None
        self.sim_running = 0
        self._loader: threading.Thread | None = None
        self._batched: Any = None
        self._threads: Any = None  # the decoders' ThreadShare

    # ----- lifecycle -----------------------------------------------------------------------

    def open(self) -> None:
        self.sim_pool = ThreadPoolExecutor(
            self.settings.simulate_workers, thread_name_prefix="minions-sim"
        )
        if self.generator is not None and not self.settings.warmup:
            self._start_worker(self.generator)
            return
        self._loader = threading.Thread(target=self._load, name="minions-model-loader", daemon=True)
        self._loader.start()

    def _load(self) -> None:
        s = self.settings
        extra: list[TreeGenerator] = []
        try:
            generator = self.generator
            if generator is None:
                generator, *extra = [self._load_one() for _ in range(s.decoders)]
            elif s.decoders > 1:
                raise MinionsError(
                    "decoders > 1 needs the app to load the model itself (settings only)"
                )
            if s.warmup:
                for each in (generator, *extra):
                    each.generate("warm up", params=replace(each.params, max_tokens=8))
        except Exception as exc:  # reported by /health, never raised into the loop
            log.exception("loading the model failed")
            self.status, self.detail = "error", f"loading the model failed: {exc}"
            return
        self.generator = generator
        self.validator = generator.validator
        self._start_worker(generator, extra)

    def _load_one(self) -> TreeGenerator:
        """One decoder: its own backend (its own model context) and generator."""
        from ..generation.backends import load_backend
        from ..generation.decoding.cores import ThreadShare, cpu_count

        s = self.settings
        options = dict(s.backend_options)
        if s.decoders > 1 and s.backend == "llama":
            # the decoders split the free cores (at most n_threads, the server's budget) among
            # those decoding at each forward pass
            budget = options.pop("n_threads", None)
            if self._threads is None:
                self._threads = ThreadShare(budget or cpu_count())
            options["thread_share"] = self._threads
        backend = load_backend(s.backend, s.model, **options)
        return TreeGenerator(backend, agent=s.agent, grammar=s.grammar, env=s.env)

    def _start_worker(self, generator: TreeGenerator, extra: Sequence[TreeGenerator] = ()) -> None:
        s = self.settings
        backend = generator.backend
        if s.max_batch > 1 and s.batch_llama and _is_llama(backend):
            llama: Any = backend  # a LlamaCppBackend (checked above)
            self._batched = llama.batching(max_batch=s.max_batch)
            generator = copy.copy(generator)  # the caller's generator keeps its backend
            generator.backend = self._batched
        worker = ModelWorker(
            generator,
            max_batch=s.max_batch,
            max_queue=s.max_queue,
            batch_wait_s=s.batch_wait_s,
            extra=extra,
        )
        worker.start()
        self.worker = worker
        self.status = "ok"

    def close(self) -> None:
        if self._loader is not None:
            self._loader.join(timeout=60)
        if self.worker is not None:
            self.worker.stop()
        if self._batched is not None:
            self._batched.close()
        if self.sim_pool is not None:
            self.sim_pool.shutdown(wait=False, cancel_futures=True)

    # ----- generation ----------------------------------------------------------------------

    def ready_worker(self) -> ModelWorker:
        if self.worker is None or self.status != "ok":
            message = self.detail or "the model is still loading; retry shortly"
            raise HTTPException(503, message, headers={"Retry-After": "5"})
        return self.worker

    def params(
        self,
        *,
        temperature: float | None,
        top_p: float | None,
        seed: int | None,
        max_tokens: int | None,
        repeat_penalty: float | None = None,
        repeat_last_n: int | None = None,
    ) -> DecodingParams:
        assert self.generator is not None
        limit = self.settings.max_tokens_limit
        if max_tokens is not None and max_tokens > limit:
            raise HTTPException(
                422, f"max_tokens: must be at most {limit} (the server's limit), got {max_tokens}"
            )
        changes: dict[str, Any] = {}
        if temperature is not None:
            changes["temperature"] = temperature
        if top_p is not None:
            changes["top_p"] = top_p
        if max_tokens is not None:
            changes["max_tokens"] = max_tokens
        if seed is not None:
            changes["seed"] = seed
        if repeat_penalty is not None:
            changes["repetition_penalty"] = repeat_penalty
        if repeat_last_n is not None:
            changes["repetition_last_n"] = repeat_last_n
        return replace(self.generator.params, **changes)

    async def generate(self, job: Job) -> list[Generation]:
        worker = self.ready_worker()
        try:
            future = worker.submit(job)
        except QueueFull as exc:
            raise HTTPException(503, str(exc), headers={"Retry-After": "1"}) from None
        except WorkerStopped as exc:
            raise HTTPException(503, str(exc)) from None
        timeout = self.settings.request_timeout_s
        try:
            return await asyncio.wait_for(asyncio.wrap_future(future), timeout)
        except TimeoutError:
            raise HTTPException(
                504,
                f"no tree after {timeout:g} s (the server is busy or "
                "the tree is long); retry or lower max_tokens",
            ) from None
        except WorkerStopped as exc:
            raise HTTPException(503, str(exc)) from None
        except MinionsError as exc:
            status = 422 if isinstance(exc, ValueError) else 500
            raise HTTPException(status, str(exc)) from None


def _is_llama(backend: Any) -> bool:
    """A llama.cpp backend that decodes one prompt at a time (the server can batch it)."""
    return (
        getattr(backend, "name", "") == "llama"
        and hasattr(backend, "llm")
        and not getattr(backend, "batched", False)
    )


def _grammar(spec: str | None) -> Any:
    from ..core.grammar import load_grammar

    return load_grammar(spec)


def _model_id(settings: ServerSettings, generator: TreeGenerator | None) -> str:
    if generator is None:
        return settings.model
    return Path(str(generator.backend.model)).stem or str(generator.backend.model)
