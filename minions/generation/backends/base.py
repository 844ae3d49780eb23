"""The backend protocol and the value objects that cross it.

A backend turns a prompt (a raw string, or chat messages that the backend renders with the
model's own chat template) into a :class:`Completion`, optionally under a grammar
:class:`Constraint`. ``generate_batch`` runs several prompts; a backend that cannot batch loops.
The decoding value objects (:class:`Constraint`, :class:`DecodingParams`) belong to
:mod:`minions.generation.decoding` and are re-exported here, where backends take them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

from ...core.errors import ConfigError
from ..decoding.constraint import Constraint as Constraint
from ..decoding.params import DEFAULT_PARAMS as DEFAULT_PARAMS
from ..decoding.params import DecodingParams as DecodingParams

Message = Mapping[str, str]
"""A chat message: ``{"role": "system"|"user"|"assistant", "content": "..."}``."""

Prompt = str | Sequence[Message]
"""A raw completion prompt, or chat messages rendered with the model's chat template."""

FinishReason = Literal["stop", "length"]
"""``stop``: the grammar (or the model) ended the text; ``length``: ``max_tokens`` was hit."""


@dataclass(frozen=True)
class Completion:
    """One generated text and what it cost.

    ``tokens_generated`` counts every token appended to the text, ``tokens_forced`` those of them
    that the grammar forced (appended without sampling). ``constrained`` is True only when the
    grammar was enforced during decoding, i.e. when validity is guaranteed by construction.

    Where the backend runs its own loop it also says where the time went: ``tokens_sampled`` is
    the number of sampling steps (one forward pass, one mask, one pick each; the end token
    included), ``prefill_seconds`` the prompt's evaluation, ``forward_seconds`` the forward passes
    after it (the model's own work, where the backend times them), ``mask_seconds`` what the
    grammar's masks cost the decoding path (waiting for a mask computed beside the forward pass,
    narrowing it near the budget) and ``forced_lookup_seconds`` asking which tokens the grammar
    forces, all within ``seconds``; ``mask_compute_seconds`` is the masks' computing time
    wherever it ran (a worker thread overlaps it with the forward pass).

    ``token_ids`` are the text's tokens and ``sampled`` says for each whether it was sampled
    (True) or forced by the grammar (False), where the backend runs its own loop (the
    transformers backend: what a trainer needs to keep forced tokens out of a loss); both are
    empty where it does not.
    """

    text: str
    tokens_generated: int
    tokens_forced: int
    seconds: float
    finish_reason: FinishReason
    constrained: bool
    prompt_tokens: int = 0
    tokens_sampled: int = 0
    prefill_seconds: float = 0.0
    mask_seconds: float = 0.0
    forward_seconds: float = 0.0
    mask_compute_seconds: float = 0.0
    forced_lookup_seconds: float = 0.0
    token_ids: tuple[int, ...] = ()
    sampled: tuple[bool, ...] = ()

    def __post_init__(self) -> None:
        if self.tokens_generated < 0 or not 0 <= self.tokens_forced <= self.tokens_generated:
            raise ConfigError("token counts must satisfy 0 <= tokens_forced <= tokens_generated")
        if len(self.sampled) != len(self.token_ids):
            raise ConfigError("sampled must give one flag per token of token_ids")
        if self.finish_reason not in ("stop", "length"):
            raise ConfigError(
                f"finish_reason must be 'stop' or 'length', got {self.finish_reason!r}"
            )

    @property
    def tokens_per_second(self) -> float:
        return self.tokens_generated / self.seconds if self.seconds > 0 else 0.0


@runtime_checkable
class Backend(Protocol):
    """What every LLM backend provides."""

    name: str
    """The registry name (``llama``, ``hf``, ``openai``)."""

    model: str
    """What was loaded: a file path, a directory, a served model name."""

    batched: bool
    """True when ``generate_batch`` decodes its prompts together (not one after another)."""

    def generate(
        self,
        prompt: Prompt,
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> Completion:
        """Generate one completion; with ``grammar`` the text is constrained to it."""
        ...

    def generate_batch(
        self,
        prompts: Sequence[Prompt],
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> list[Completion]:
        """Generate one completion per prompt, in order (one seed stream per prompt)."""
        ...


def render_plain(messages: Sequence[Mapping[str, str]]) -> str:
    """Chat messages for a base model without a chat template: plain turns, the assistant's
    turn left open (every backend and the trainer's rows render them so)."""
    return "\n".join(f"{m['content']}\n" for m in messages) + "\n"


def is_messages(prompt: Prompt) -> bool:
    """True when ``prompt`` is a list of chat messages rather than a raw string."""
    return not isinstance(prompt, str)


def check_messages(messages: Sequence[Message]) -> list[dict[str, str]]:
    """Chat messages as plain dicts, checked for the keys every template needs."""
    out: list[dict[str, str]] = []
    for i, msg in enumerate(messages):
        role, content = msg.get("role"), msg.get("content")
        if role not in ("system", "user", "assistant") or not isinstance(content, str):
            raise ConfigError(
                f"message {i} needs role system|user|assistant and a string "
                f"content, got {dict(msg)!r}"
            )
        out.append({"role": role, "content": content})
    if not out:
        raise ConfigError("no messages to generate from")
    return out
