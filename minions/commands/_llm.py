"""Arguments shared by the subcommands that run a model (``generate``, ``run``, ``bench``)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..generation.backends import BACKENDS
from ..generation.prompts import DEFAULT_ENV, FORMATS, MAX_SHOTS, STYLES
from ._common import add_agent_arg, add_grammar_arg


def add_model_args(parser: argparse.ArgumentParser) -> None:
    """--model, --backend and the backend's options."""
    parser.add_argument(
        "--model",
        default="default",
        metavar="M",
        help="default (the shipped trained model: SmolLM2-135M + the --env world's adapter, "
        "foraging's or Zones-v0's; the untrained smollm2-135m for a world with none), "
        "smollm2-135m (untrained), gemma3-270m, a .gguf file, a transformers or trained "
        "adapter directory, hf:owner/name (downloads), or the served model name for "
        "--backend openai (default: default)",
    )
    parser.add_argument(
        "--backend",
        default="llama",
        metavar="B",
        help=f"LLM backend: {', '.join(BACKENDS)} (default: llama)",
    )
    parser.add_argument(
        "--engine",
        default="llguidance",
        choices=("llguidance", "gbnf"),
        help="llama backend's grammar engine (default: llguidance)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        metavar="N",
        help="llama backend's decoding threads (default: the cores other processes leave "
        "free, counted before each tree: all of them on an idle machine, fewer beside other "
        "jobs, where llama.cpp's spinning threads would slow each other)",
    )
    parser.add_argument(
        "--base-url",
        default=None,
        metavar="URL",
        help="server for --backend openai (default: http://127.0.0.1:8080/v1)",
    )
    parser.add_argument(
        "--device",
        default=None,
        metavar="D",
        help="device for --backend hf: cpu, cuda, auto (default: cuda if available)",
    )


def add_generation_args(parser: argparse.ArgumentParser, *, shots: int = 0) -> None:
    """Prompt and sampling options."""
    add_agent_arg(parser)
    add_grammar_arg(parser)
    parser.add_argument(
        "--style",
        default="layman",
        choices=STYLES,
        help="phrasing of the shot examples (default: layman)",
    )
    parser.add_argument(
        "--shots",
        type=int,
        default=shots,
        choices=range(MAX_SHOTS + 1),
        metavar="K",
        help=f"examples in the prompt, 0-{MAX_SHOTS} (default: {shots})",
    )
    parser.add_argument(
        "--examples",
        default=None,
        metavar="FILE",
        help="shot examples JSON (default: the shipped examples)",
    )
    parser.add_argument(
        "--prompt-format",
        default=None,
        choices=FORMATS,
        help="chat messages through the model's template, the paper's modular text, or the "
        "compact chat form of trained models (default: the model's own: compact for a "
        "trained model such as default, else chat)",
    )
    parser.add_argument("--seed", type=int, default=0, help="sampling seed (default: 0)")
    parser.add_argument("--temperature", type=float, default=0.0, help="0 is greedy (default: 0)")
    parser.add_argument("--top-p", type=float, default=1.0, help="nucleus (default: 1)")
    parser.add_argument("--top-k", type=int, default=0, help="0 keeps all tokens (default: 0)")
    parser.add_argument(
        "--max-tokens", type=int, default=384, help="token budget per tree (default: 384)"
    )
    parser.add_argument(
        "--repetition-penalty",
        type=float,
        default=None,
        help="penalty on choices already sampled, 1 = off (default: the model's own: 1.0 for "
        "a trained model such as default, else 1.3)",
    )
    parser.add_argument(
        "--no-constrain",
        dest="constrain",
        action="store_false",
        help="the paper's baseline: free generation, then extraction and validation",
    )


def backend_from_args(args: argparse.Namespace) -> Any:
    from ..generation.backends import backend_name, load_backend

    env = getattr(args, "env", None) or DEFAULT_ENV
    if args.model == "default":
        from ..generation.models import env_default_name

        # each world's own shipped model: its goals-first model where one ships, by its name
        own = env_default_name(env)
        if own is not None:
            args.model = own
        elif env != DEFAULT_ENV:
            print(f"note: {env} has no trained model yet; using smollm2-135m", file=sys.stderr)
            args.model = "smollm2-135m"

    name = backend_name(args.backend)
    kw: dict[str, Any] = {}
    if name == "llama":
        kw["engine"] = args.engine
        if getattr(args, "threads", None) is not None:
            if args.threads < 1:
                from ..core.errors import ConfigError

                raise ConfigError(f"--threads must be >= 1, got {args.threads}")
            kw["n_threads"] = args.threads
    elif name == "hf" and args.device:
        kw["device"] = args.device
    elif name == "openai" and args.base_url:
        kw["base_url"] = args.base_url
    return load_backend(name, args.model, **kw)


def generator_from_args(args: argparse.Namespace, backend: Any) -> Any:
    from ..generation.backends import DecodingParams
    from ..generation.generate import GENERATION_PARAMS, TreeGenerator

    params = DecodingParams(
        temperature=args.temperature,
        top_p=args.top_p,
        top_k=args.top_k,
        seed=args.seed,
        max_tokens=args.max_tokens,
        repetition_penalty=args.repetition_penalty
        if args.repetition_penalty is not None
        else dict(getattr(backend, "sampling_defaults", None) or {}).get(
            "repetition_penalty", GENERATION_PARAMS.repetition_penalty
        ),
    )
    env = getattr(args, "env", None) or DEFAULT_ENV
    agent, shots = env_agent_and_shots(env, args.agent, args.shots, args.examples)
    return TreeGenerator(
        backend,
        agent=agent,
        grammar=args.grammar,
        style=args.style,
        shots=shots,
        constrain=args.constrain,
        examples=args.examples,
        env=env,  # `minions run --env`
        prompt_format=args.prompt_format,
        params=params,
    )


def env_agent_and_shots(
    env: str, agent: str, shots: int, examples: str | None
) -> tuple[str | type, int]:
    """The agent and shot count for ``--env``: the environment's own agent where ``--agent`` was
    left at the foraging robot (``minions run "TASK" --env Zones-v0`` needs no ``--agent``), and
    no shots where the shipped examples (foraging trees) have none for that agent and no
    ``--examples`` file was given (the new world has no hand-written trees)."""
    from sim.env import registry

    from ..core.primitives import primitives_of
    from ..generation.prompts import ExampleSet
    from ._common import DEFAULT_AGENT

    if env not in registry:
        from ..core.errors import ConfigError

        raise ConfigError(f"unknown environment {env!r}; see `minions env list`")
    own = registry[env].env_class().agent_class
    if agent != DEFAULT_AGENT or own is load_default_agent():
        return agent, shots
    if shots and examples is None:
        names = {p.name for p in primitives_of(own)}
        usable = [e for e in ExampleSet.load(None).examples if e.primitives() <= names]
        shots = min(shots, len(usable))
    return own, shots


def load_default_agent() -> type:
    from ..core.primitives import load_agent
    from ._common import DEFAULT_AGENT

    return load_agent(DEFAULT_AGENT)
