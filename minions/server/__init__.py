"""``minions serve``: the HTTP service (FastAPI), built by :func:`create_app`.

Modules: :mod:`.settings` (``ServerSettings``), :mod:`.schemas` (request and response bodies),
:mod:`.security` (API key, body limit, error shape), :mod:`.worker` (the model worker: bounded
queue, batching; multi-sequence decoding on llama.cpp, opt-in, is the backend's own
``LlamaCppBackend.batching()``),
:mod:`.state` (what one app owns: loading, warm-up, the worker), :mod:`.openai_compat` (chat
answers and server-sent events), :mod:`.app` (the endpoints). fastapi is imported only when an
app is built.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..core.errors import MissingDependency
from .settings import ServerSettings as ServerSettings

if TYPE_CHECKING:
    from fastapi import FastAPI


def create_app(*args: Any, **kwargs: Any) -> FastAPI:
    """Build the app (see :func:`minions.server.app.create_app`)."""
    try:
        import fastapi  # noqa: F401
    except ImportError as exc:
        raise MissingDependency("fastapi", "server") from exc
    from .app import create_app as build

    return build(*args, **kwargs)


__all__ = ["ServerSettings", "create_app"]
