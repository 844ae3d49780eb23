"""The HTTP app: ``create_app(generator_or_settings)`` builds a FastAPI app with no globals.

=============================  ==============================================================
``GET  /health``               200 once the model is loaded, 503 while it loads (or failed)
``GET  /v1/models``            the served model (OpenAI shape)
``POST /v1/trees``             a task → a behavior tree valid for the agent, and its costs
``POST /v1/chat/completions``  OpenAI-compatible; the last user message is the task and each
                               choice's content is a tree (``n``, ``stream`` with SSE)
``POST /v1/simulate``          a tree → the simulator's metrics (bounded steps and agents)
``POST /v1/validate``          a tree → the validation report
=============================  ==============================================================

Given a :class:`TreeGenerator` the app serves it (after a short warm-up unless
``settings.warmup`` is off); given :class:`ServerSettings` alone it loads the model in a
background thread at startup (:mod:`.state`). Generation goes through the
:class:`ModelWorker` (a bounded queue, batching where the backend batches); simulation through a
small thread pool with a timeout; validation in FastAPI's thread pool. Each app holds its state
on ``app.state.minions``.
"""

from __future__ import annotations

import asyncio
import logging
import time
import uuid
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, StreamingResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from ..core.errors import MinionsError, TreeParseError
from ..generation.generate import TreeGenerator
from .openai_compat import chat_response, chat_stream, chat_task, issues
from .schemas import (
    ChatRequest,
    ChatResponse,
    ErrorResponse,
    Health,
    ModelCard,
    ModelList,
    SimulateRequest,
    SimulateResponse,
    TreeRequest,
    TreeResponse,
    ValidateRequest,
    ValidateResponse,
)
from .security import ApiKeyMiddleware, BodyLimitMiddleware, error_body
from .settings import ServerSettings
from .state import ServerState
from .worker import Job, QueueFull, WorkerStopped

log = logging.getLogger("minions.server")

ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse} for code in (400, 401, 413, 422, 503, 504)
}


def _state(request: Request) -> ServerState:
    state: ServerState = request.app.state.minions
    return state


def _validation_message(exc: RequestValidationError) -> tuple[int, str]:
    errors: Sequence[Any] = exc.errors()
    if any(e.get("type") == "json_invalid" for e in errors):
        e = next(e for e in errors if e.get("type") == "json_invalid")
        pos = e.get("loc", ("body", "?"))[-1]
        reason = (e.get("ctx") or {}).get("error", "invalid JSON")
        return 400, f"malformed JSON body at character {pos}: {reason}"
    parts = []
    for e in errors:
        loc = [str(x) for x in e.get("loc", ()) if x != "body"]
        where = ".".join(loc) or "body"
        parts.append(f"{where}: {e.get('msg', 'invalid')}")
    return 422, "; ".join(parts)


def create_app(
    source: TreeGenerator | ServerSettings | None = None,
    *,
    settings: ServerSettings | None = None,
    model_id: str | None = None,
) -> FastAPI:
    """The minions HTTP app for a loaded generator, or for settings (loads at startup)."""
    if isinstance(source, ServerSettings):
        if settings is not None:
            raise TypeError("pass ServerSettings once: as source or as settings=")
        settings, generator = source, None
    else:
        generator = source
        settings = settings or ServerSettings()
    state = ServerState(settings, generator, model_id)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        state.open()
        try:
            yield
        finally:
            state.close()

    app = FastAPI(
        title="minions",
        version="0.1.0",
        summary="Behavior trees for robot swarms from plain language, valid by construction.",
        description="Grammar-constrained tree generation (own API and OpenAI-compatible), "
        'validation and simulation. Errors are `{"error": {"message", ...}}`.',
        lifespan=lifespan,
    )
    app.state.minions = state
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    if settings.api_key:
        app.add_middleware(ApiKeyMiddleware, api_key=settings.api_key)  # outermost: first

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        status, message = _validation_message(exc)
        return JSONResponse(error_body(status, message), status_code=status)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return JSONResponse(
            error_body(exc.status_code, str(exc.detail)),
            status_code=exc.status_code,
            headers=exc.headers,
        )

    @app.exception_handler(Exception)
    async def _crash(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error")
        return JSONResponse(
            error_body(500, f"internal error: {type(exc).__name__}"), status_code=500
        )

    # ----- health and models ---------------------------------------------------------------

    @app.get("/health", response_model=Health, responses={503: {"model": Health}}, tags=["server"])
    async def health(request: Request) -> JSONResponse:
        st = _state(request)
        worker = st.worker
        body = Health(
            status=st.status,
            model=st.model_id,
            backend=st.generator.backend.name if st.generator is not None else None,
            agent=st.settings.agent,
            env=st.settings.env,
            batching=worker.batching if worker is not None else None,
            queued=worker.queued if worker is not None else 0,
            running=worker.running if worker is not None else 0,
            decoders=worker.decoders if worker is not None else st.settings.decoders,
            detail=st.detail,
        )
        return JSONResponse(body.model_dump(), status_code=200 if st.status == "ok" else 503)

    @app.get("/v1/models", response_model=ModelList, tags=["openai"], responses=ERRORS)
    async def models(request: Request) -> ModelList:
        st = _state(request)
        return ModelList(data=[ModelCard(id=st.model_id, created=st.created)])

    # ----- trees ---------------------------------------------------------------------------

    @app.post("/v1/trees", response_model=TreeResponse, tags=["trees"], responses=ERRORS)
    async def trees(body: TreeRequest, request: Request) -> TreeResponse:
        st = _state(request)
        started = time.perf_counter()
        st.ready_worker()
        params = st.params(
            temperature=body.temperature,
            top_p=body.top_p,
            seed=body.seed,
            max_tokens=body.max_tokens,
            repeat_penalty=body.repeat_penalty,
            repeat_last_n=body.repeat_last_n,
        )
        (gen,) = await st.generate(Job([body.task], params, body.style, body.shots))
        return TreeResponse(
            tree=gen.xml,
            valid=gen.valid,
            issues=issues(gen.report),
            reason=gen.reason,
            constrained=gen.constrained,
            finish_reason=gen.finish_reason,
            tokens=gen.tokens_generated,
            tokens_forced=gen.tokens_forced,
            prompt_tokens=gen.prompt_tokens,
            seconds=round(gen.seconds, 4),
            wall_seconds=round(time.perf_counter() - started, 4),
            model=st.model_id,
            goals=gen.extra.get("goals"),
        )

    @app.post(
        "/v1/chat/completions",
        response_model=ChatResponse,
        tags=["openai"],
        responses={**ERRORS, 200: {"content": {"text/event-stream": {}}}},
    )
    async def chat(body: ChatRequest, request: Request) -> Any:
        st = _state(request)
        st.ready_worker()
        task = chat_task(body)
        if body.n > st.settings.max_n:
            raise HTTPException(422, f"n: must be at most {st.settings.max_n}, got {body.n}")
        params = st.params(
            temperature=body.temperature,
            top_p=body.top_p,
            seed=body.seed,
            max_tokens=body.max_completion_tokens or body.max_tokens,
            repeat_penalty=body.repeat_penalty,
            repeat_last_n=body.repeat_last_n,
        )
        job = Job([task] * body.n, params)
        ident = f"chatcmpl-{uuid.uuid4().hex[:24]}"
        created = int(time.time())
        if not body.stream:
            gens = await st.generate(job)
            return chat_response(ident, created, st.model_id, gens)
        # submit before answering, so a full queue is a real 503 and not a broken stream
        worker = st.ready_worker()
        try:
            future = worker.submit(job)
        except (QueueFull, WorkerStopped) as exc:
            raise HTTPException(503, str(exc), headers={"Retry-After": "1"}) from None
        return StreamingResponse(
            chat_stream(ident, created, st, body.n, asyncio.wrap_future(future)),
            media_type="text/event-stream",
            headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
        )

    # ----- validation and simulation -------------------------------------------------------

    @app.post("/v1/validate", response_model=ValidateResponse, tags=["trees"], responses=ERRORS)
    def validate(body: ValidateRequest, request: Request) -> ValidateResponse:
        report = _state(request).validator.validate(body.tree)
        return ValidateResponse(valid=report.valid, issues=issues(report))

    @app.post(
        "/v1/simulate", response_model=SimulateResponse, tags=["simulation"], responses=ERRORS
    )
    async def simulate(body: SimulateRequest, request: Request) -> SimulateResponse:
        st = _state(request)
        s = st.settings
        for name, value, limit in (
            ("steps", body.steps, s.max_steps),
            ("agents", body.agents, s.max_agents),
            ("parts", body.parts, s.max_parts),
        ):
            if value is not None and value > limit:
                raise HTTPException(
                    422, f"{name}: must be at most {limit} (the server's limit), got {value}"
                )
        report = await asyncio.to_thread(st.validator.validate, body.tree)
        if report.tree is None or not report.valid:
            raise HTTPException(422, "tree: " + "; ".join(str(i) for i in report.issues))
        options: dict[str, Any] = {
            k: v
            for k, v in (("steps", body.steps), ("agents", body.agents), ("parts", body.parts))
            if v is not None
        }
        if st.sim_pool is None or st.sim_running >= 4 * s.simulate_workers:
            raise HTTPException(
                503, "too many simulations are running; retry later", headers={"Retry-After": "1"}
            )
        tree = report.tree
        loop = asyncio.get_running_loop()
        started = time.perf_counter()
        st.sim_running += 1
        try:
            metrics = await asyncio.wait_for(
                loop.run_in_executor(
                    st.sim_pool, lambda: _run_simulation(st, tree, body.seed, options)
                ),
                s.simulate_timeout_s,
            )
        except TimeoutError:
            raise HTTPException(
                504,
                f"the simulation took longer than "
                f"{s.simulate_timeout_s:g} s; use fewer steps or "
                "agents",
            ) from None
        except (MinionsError, TreeParseError) as exc:
            status = 422 if isinstance(exc, ValueError) else 500
            raise HTTPException(status, str(exc)) from None
        finally:
            st.sim_running -= 1
        return SimulateResponse(
            env=s.env,
            seed=body.seed,
            metrics=metrics,
            seconds=round(time.perf_counter() - started, 4),
        )

    return app


def _run_simulation(
    state: ServerState, tree: Any, seed: int, options: dict[str, Any]
) -> dict[str, Any]:
    import sim

    result: dict[str, Any] = sim.simulate(
        tree, env=state.settings.env, seed=seed, agent=state.agent, **options
    )
    return result
