"""The grammar a decoder is held to: :class:`Constraint`, in the forms the engines read."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ...core.errors import ConfigError

if TYPE_CHECKING:
    from ...core.compile import CompiledGrammar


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
