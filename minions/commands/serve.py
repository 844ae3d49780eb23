"""``minions serve``: the HTTP service (FastAPI + uvicorn), loopback by default."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from ..core.errors import MissingDependency
from ._common import add_agent_arg, add_grammar_arg, env_agent


def register(sub: Any) -> None:
    from ..server.settings import DEFAULT_HOST, DEFAULT_PORT, ServerSettings

    defaults = ServerSettings()
    parser = sub.add_parser(
        "serve",
        help="serve tree generation, validation and simulation over HTTP",
        description="An HTTP service: POST /v1/trees, OpenAI-compatible /v1/chat/completions, "
        "/v1/simulate, /v1/validate, GET /health, /v1/models; OpenAPI docs at /docs. "
        "Listens on loopback unless --host says otherwise.",
    )
    parser.add_argument("--host", default=DEFAULT_HOST, help=f"(default: {DEFAULT_HOST})")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"(default: {DEFAULT_PORT})")
    parser.add_argument(
        "--model",
        default="default",
        metavar="M",
        help="model name or path (default: the embedded SmolLM2-135M)",
    )
    parser.add_argument(
        "--backend", default="llama", metavar="B", help="llama, hf or openai (default: llama)"
    )
    add_agent_arg(parser)
    add_grammar_arg(parser)
    parser.add_argument(
        "--env",
        default=defaults.env,
        metavar="E",
        help=f"simulator environment for /v1/simulate (default: {defaults.env})",
    )
    parser.add_argument(
        "--api-key",
        default=None,
        metavar="KEY",
        help="require 'Authorization: Bearer KEY' on /v1/... "
        "(default: $MINIONS_API_KEY, else no auth)",
    )
    parser.add_argument(
        "--max-batch",
        type=int,
        default=defaults.max_batch,
        metavar="N",
        help="most requests decoded together by a batching backend "
        f"(default: {defaults.max_batch})",
    )
    parser.add_argument(
        "--batch-llama",
        action="store_true",
        help="llama backend: decode concurrent requests together in a multi-sequence context "
        "instead of queueing them (see minions.generation.backends.llamacpp_batch)",
    )
    parser.add_argument(
        "--decoders",
        type=int,
        default=defaults.decoders,
        metavar="N",
        help="model contexts decoding concurrent requests at once, each on its own thread; "
        "llama: they share the free cores, at most --threads (alone all, two together half "
        "each); on a CPU two one-thread decoders serve more trees/s than one two-thread one "
        f"(default: {defaults.decoders})",
    )
    parser.add_argument(
        "--max-queue",
        type=int,
        default=defaults.max_queue,
        metavar="N",
        help=f"waiting requests before 503 (default: {defaults.max_queue})",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=defaults.request_timeout_s,
        metavar="S",
        help=f"seconds a request may wait for its tree (default: {defaults.request_timeout_s:g})",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        metavar="N",
        help="CPU threads for the llama backend, shared by all --decoders (default: the cores "
        "other processes leave free)",
    )
    parser.add_argument(
        "--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"]
    )
    parser.set_defaults(func=run)


def settings_from_args(args: argparse.Namespace) -> Any:
    from ..server.settings import ServerSettings

    options: dict[str, Any] = {}
    if args.threads is not None:
        options["n_threads"] = args.threads
    model = args.model
    if model == "default":  # the world's own shipped model under --env, by its name
        from ..generation.models import env_default_name

        model = env_default_name(args.env) or model
    return ServerSettings(
        model=model,
        backend=args.backend,
        agent=env_agent(args.env, args.agent),
        grammar=args.grammar,
        env=args.env,
        api_key=args.api_key or os.environ.get("MINIONS_API_KEY") or None,
        max_batch=args.max_batch,
        batch_llama=args.batch_llama,
        decoders=args.decoders,
        max_queue=args.max_queue,
        request_timeout_s=args.timeout,
        backend_options=options,
    )


def run(args: argparse.Namespace) -> int:
    from ..generation.backends import backend_name
    from ..server.settings import LOOPBACK

    backend_name(args.backend)  # an unknown backend is a usage error before anything loads
    try:
        import fastapi  # noqa: F401
    except ImportError as exc:
        raise MissingDependency("fastapi", "server") from exc
    try:
        import uvicorn
    except ImportError as exc:
        raise MissingDependency("uvicorn", "server") from exc
    from ..server import create_app

    settings = settings_from_args(args)
    if args.host not in LOOPBACK and settings.api_key is None:
        print(
            f"minions serve: warning: listening on {args.host} without --api-key; anyone "
            "who can reach this port can use the model",
            file=sys.stderr,
        )
    app = create_app(settings)
    print(
        f"minions serve: http://{args.host}:{args.port} (docs at /docs; the model loads in "
        "the background, /health says when it is ready)",
        file=sys.stderr,
    )
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level)
    return 0
