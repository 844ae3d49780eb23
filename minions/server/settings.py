"""Server settings: one frozen value object that ``minions serve`` builds from its flags."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..core.errors import ConfigError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
LOOPBACK = ("127.0.0.1", "::1", "localhost")


@dataclass(frozen=True)
class ServerSettings:
    """Everything the app factory needs besides (optionally) an already loaded generator.

    ``model`` / ``backend`` / ``backend_options`` are used only when :func:`create_app` is given
    settings alone: the model is then loaded in a background thread at startup and ``/health``
    answers 503 until it is ready.
    """

    model: str = "default"
    backend: str = "llama"
    agent: str = "sim.robot:RobotAgent"
    grammar: str | None = None
    env: str = "Foraging-v1"
    api_key: str | None = None
    max_batch: int = 8
    """Most requests one ``generate_batch`` call serves (backends that batch)."""
    max_queue: int = 64
    """Most requests waiting for the model; one more gets 503."""
    batch_llama: bool = False
    """With the llama backend and ``max_batch > 1``, decode waiting requests together in a
    multi-sequence context (``LlamaCppBackend.batching()``) instead of queueing them. Off by
    default: on two CPU cores it gained at most 1.4x in throughput at 16 clients and lost latency
    at 4 (see that module)."""
    decoders: int = 1
    """Model contexts decoding at once, each on its own thread taking requests from the one
    queue (the app loads them itself). With the llama backend they share the free cores, at
    most ``n_threads`` of ``backend_options`` where given (``decoding.cores.ThreadShare``): a
    decoder alone uses all of them, two decoding together half each, counted before every
    forward pass. On a CPU, llama.cpp's threads spin at a barrier after every layer, so two
    one-thread decoders on two cores serve more trees per second than one two-thread decoder
    (``scripts/bench_server.py``)."""
    batch_wait_s: float = 0.02
    """How long the worker waits for more requests before it starts a batch."""
    request_timeout_s: float = 120.0
    """A request that has no tree after this long (queueing included) gets 504."""
    max_body_bytes: int = 1_000_000
    max_tokens_limit: int = 2048
    """Largest ``max_tokens`` a request may ask for (more is a 422)."""
    max_n: int = 8
    """Largest ``n`` (trees per chat request)."""
    max_steps: int = 5000
    max_agents: int = 100
    max_parts: int = 200
    simulate_timeout_s: float = 60.0
    simulate_workers: int = 2
    warmup: bool = True
    """Generate one short tree before ``/health`` says ok: the first request then finds the
    system prompt evaluated and the grammar compiled."""
    backend_options: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        positive = {
            "max_batch": self.max_batch,
            "max_queue": self.max_queue,
            "request_timeout_s": self.request_timeout_s,
            "max_body_bytes": self.max_body_bytes,
            "max_tokens_limit": self.max_tokens_limit,
            "max_n": self.max_n,
            "max_steps": self.max_steps,
            "max_agents": self.max_agents,
            "simulate_timeout_s": self.simulate_timeout_s,
            "simulate_workers": self.simulate_workers,
            "decoders": self.decoders,
        }
        for name, value in positive.items():
            if not value > 0:
                raise ConfigError(f"{name} must be > 0, got {value}")
        if self.decoders > 1 and self.batch_llama:
            raise ConfigError(
                "decoders > 1 and batch_llama are two ways to serve concurrent requests; choose one"
            )
        if self.batch_wait_s < 0:
            raise ConfigError(f"batch_wait_s must be >= 0, got {self.batch_wait_s}")
        if self.max_parts < 0:
            raise ConfigError(f"max_parts must be >= 0, got {self.max_parts}")
        if self.api_key is not None and not self.api_key.strip():
            raise ConfigError("api_key must not be empty (leave it out to disable auth)")
