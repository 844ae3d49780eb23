"""The backend protocol and the value objects that cross it.

A backend turns a prompt (a raw string, or chat messages that the backend renders with the
model's own chat template) into a :class:`Completion`, optionally under a grammar
:class:`Constraint`. ``generate_batch`` runs several prompts; a backend that cannot batch loops.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

from ...core.errors import ConfigError

if TYPE_CHECKING:
    from ...core.compile import CompiledGrammar

Message = Mapping[str, str]
"""A chat message: ``{"role": "system"|"user"|"assistant", "content": "..."}``."""

Prompt = str | Sequence[Message]
"""A raw completion prompt, or chat messages rendered with the model's chat template."""

FinishReason = Literal["stop", "length"]
"""``stop``: the grammar (or the model) ended the text; ``length``: ``max_tokens`` was hit."""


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


@dataclass(frozen=True)
class Constraint:
    """A grammar for constrained decoding, in the forms the backends read.

    ``lark`` feeds llguidance (llama.cpp and transformers backends); ``gbnf`` feeds llama.cpp's
    own grammar sampler and the llama.cpp server. Build one with :meth:`from_compiled`.
    """

    lark: str | None = None
    gbnf: str | None = None
    nesting_tags: tuple[str, ...] = ()
    """XML tags that open nested structure (``Selector``, ``Sequence``). When a generation nears
    ``max_tokens``, backends that run their own loop stop opening these and prefer closing tags,
    so the tree closes within the budget instead of being cut off."""
    leaf_tags: tuple[str, ...] = ()
    """The other tags (leaves), so that a shared prefix (``S`` of ``StateAction``) stays open."""
    closing_leaf_tags: tuple[str, ...] = ()
    """Leaf tags that can be the last child of a composite (actions, not conditions): when
    closing is not yet allowed, these are preferred so that it soon is."""

    def __post_init__(self) -> None:
        if not (self.lark or self.gbnf):
            raise ConfigError("a Constraint needs a Lark or a GBNF grammar text")
        bad = [
            t
            for t in (*self.nesting_tags, *self.leaf_tags, *self.closing_leaf_tags)
            if not t.isidentifier()
        ]
        if bad:
            raise ConfigError(f"nesting tags must be XML tag names, got {bad}")

    @classmethod
    def from_compiled(
        cls,
        *compiled: CompiledGrammar,
        nesting_tags: tuple[str, ...] = (),
        leaf_tags: tuple[str, ...] = (),
        closing_leaf_tags: tuple[str, ...] = (),
    ) -> Constraint:
        """Collect compiled grammars (``format`` ``"lark"`` / ``"gbnf"``) into one constraint."""
        texts: dict[str, str] = {}
        for item in compiled:
            if item.format not in ("lark", "gbnf"):
                raise ConfigError(f"grammar format {item.format!r} is not lark or gbnf")
            texts[item.format] = item.text
        return cls(
            lark=texts.get("lark"),
            gbnf=texts.get("gbnf"),
            nesting_tags=nesting_tags,
            leaf_tags=leaf_tags,
            closing_leaf_tags=closing_leaf_tags,
        )


@dataclass(frozen=True)
class Completion:
    """One generated text and what it cost.

    ``tokens_generated`` counts every token appended to the text, ``tokens_forced`` those of them
    that the grammar forced (appended without sampling). ``constrained`` is True only when the
    grammar was enforced during decoding, i.e. when validity is guaranteed by construction.

    Where the backend runs its own loop it also says where the time went: ``tokens_sampled`` is
    the number of sampling steps (one forward pass, one mask, one pick each; the end token
    included), ``prefill_seconds`` the prompt's evaluation and ``mask_seconds`` the grammar's
    masks, all within ``seconds``.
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

    def __post_init__(self) -> None:
        if self.tokens_generated < 0 or not 0 <= self.tokens_forced <= self.tokens_generated:
            raise ConfigError("token counts must satisfy 0 <= tokens_forced <= tokens_generated")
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
