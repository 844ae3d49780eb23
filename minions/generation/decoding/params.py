"""How a decoder picks tokens: :class:`DecodingParams` (every backend reads the same ones)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...core.errors import ConfigError


@dataclass(frozen=True)
class DecodingParams:
    """How to pick tokens. ``temperature == 0`` is greedy; ``top_k == 0`` keeps every token.

    ``repetition_penalty`` (CTRL's, 1 = off) divides the logits of tokens already *sampled* in
    this completion; tokens the grammar forced are not counted, so it acts on the choices
    (which primitive, which node next) and not on the tags. ``repetition_last_n > 0`` switches to
    llama.cpp's rule (``repeat_last_n``): the penalty counts the last N tokens of the completion,
    forced ones included, so that an engine without forced tokens (llama.cpp's GBNF sampler, its
    server, transformers' ``generate``) runs the very same policy; the benchmarks use it.
    """

    temperature: float = 0.0
    top_p: float = 1.0
    top_k: int = 0
    seed: int | None = 0
    max_tokens: int = 512
    repetition_penalty: float = 1.0
    repetition_last_n: int = 0

    def __post_init__(self) -> None:
        if not (self.temperature >= 0 and math.isfinite(self.temperature)):
            raise ConfigError(f"temperature must be a finite number >= 0, got {self.temperature}")
        if not 0 < self.top_p <= 1:
            raise ConfigError(f"top_p must be in (0, 1], got {self.top_p}")
        if self.top_k < 0:
            raise ConfigError(f"top_k must be >= 0, got {self.top_k}")
        if self.max_tokens < 1:
            raise ConfigError(f"max_tokens must be >= 1, got {self.max_tokens}")
        if not (self.repetition_penalty >= 1.0 and math.isfinite(self.repetition_penalty)):
            raise ConfigError(f"repetition_penalty must be >= 1, got {self.repetition_penalty}")
        if self.repetition_last_n < 0:
            raise ConfigError(f"repetition_last_n must be >= 0, got {self.repetition_last_n}")
        if self.seed is not None and self.seed < 0:
            raise ConfigError(f"seed must be >= 0 or None, got {self.seed}")


DEFAULT_PARAMS = DecodingParams()
