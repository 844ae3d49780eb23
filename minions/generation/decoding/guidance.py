"""llguidance glue: grammar texts → checked llguidance grammars → one matcher per sequence."""

from __future__ import annotations

import re
from typing import Any

from ...core.errors import GrammarError, MissingDependency
from .constraint import Constraint

_GBNF_RULE = re.compile(r"^\s*([^\s:]+)\s*::=", re.MULTILINE)
_GBNF_NAME = re.compile(r"^[a-zA-Z][a-zA-Z0-9-]*$")


def import_llguidance() -> Any:
    try:
        import llguidance
    except ImportError as exc:
        raise MissingDependency("llguidance", "llama") from exc
    return llguidance


def check_gbnf(text: str) -> None:
    """Reject a GBNF text that could crash llama.cpp's grammar parser, before it gets there.

    Checks rule names, a ``root`` rule, and then parses the whole grammar with llguidance's
    GBNF front end (undefined rules, unbalanced quotes and brackets are reported there).
    """
    names = _GBNF_RULE.findall(text)
    if not names:
        raise GrammarError("GBNF grammar has no rules (expected lines like 'root ::= ...')")
    bad = [n for n in names if not _GBNF_NAME.match(n)]
    if bad:
        raise GrammarError(f"GBNF rule names must match [a-zA-Z][a-zA-Z0-9-]*; found {bad[:5]}")
    if "root" not in names:
        raise GrammarError(f"GBNF grammar has no 'root' rule; rules: {', '.join(names[:10])}")
    llg = import_llguidance()
    from llguidance.gbnf_to_lark import gbnf_to_lark

    try:
        lark = gbnf_to_lark(text)
    except Exception as exc:  # the converter raises plain exceptions on syntax errors
        raise GrammarError(f"GBNF grammar does not parse: {exc}") from exc
    error = llg.LLMatcher.validate_grammar(llg.LLMatcher.grammar_from_lark(lark))
    if error:
        raise GrammarError(f"GBNF grammar is invalid: {error}")


def guidance_grammar(constraint: Constraint, tokenizer: Any = None) -> str:
    """The llguidance grammar for ``constraint``, checked against ``tokenizer``.

    Raises :class:`GrammarError` with llguidance's message when the grammar is unusable.
    """
    llg = import_llguidance()
    if constraint.lark:
        try:
            grammar = str(llg.LLMatcher.grammar_from_lark(constraint.lark))
        except Exception as exc:
            raise GrammarError(f"Lark grammar does not parse: {exc}") from exc
    else:
        assert constraint.gbnf is not None
        check_gbnf(constraint.gbnf)
        from llguidance.gbnf_to_lark import gbnf_to_lark

        grammar = str(llg.LLMatcher.grammar_from_lark(gbnf_to_lark(constraint.gbnf)))
    is_error, messages = llg.LLMatcher.validate_grammar_with_warnings(grammar, tokenizer)
    if is_error:
        raise GrammarError(f"grammar is invalid: {'; '.join(messages)}")
    return grammar


class GuidanceCache:
    """Checked llguidance grammars by constraint, for one tokenizer (a backend owns one)."""

    def __init__(self, tokenizer: Any) -> None:
        self.tokenizer = tokenizer
        self._grammars: dict[Constraint, str] = {}

    def grammar(self, constraint: Constraint) -> str:
        if constraint not in self._grammars:
            if len(self._grammars) > 32:
                self._grammars.clear()
            self._grammars[constraint] = guidance_grammar(constraint, self.tokenizer)
        return self._grammars[constraint]

    def matcher(self, constraint: Constraint) -> Any:
        llg = import_llguidance()
        m = llg.LLMatcher(self.tokenizer, self.grammar(constraint), log_level=0)
        if m.is_error():
            raise GrammarError(f"grammar is invalid: {m.get_error()}")
        return m


class WrapUp:
    """Closes a tree within the token budget.

    While the tokens left are more than the tree needs to close (a few per open element), this
    does nothing. Past that point, among the tokens the grammar allows it drops those that would
    open a nesting tag, and keeps only those that continue a closing tag when there are any, else
    those that open a leaf that can end its parent (an action rather than a condition). If
    that leaves nothing, the grammar's mask is used unchanged (the grammar always wins).
    Whitespace-only tokens are dropped too while anything else is allowed.
    """

    PER_OPEN = 6
    SLACK = 22

    def __init__(self, tokenizer: Any, constraint: Constraint, max_tokens: int) -> None:
        self._tok = tokenizer
        self._nesting = constraint.nesting_tags
        self._leaves = constraint.leaf_tags
        self._ending = constraint.closing_leaf_tags
        self._max = max_tokens
        self._text = ""
        self._depth = 0
        self._pieces: dict[int, str] = {}
        self._scan = 0

    def _piece(self, token: int) -> str:
        if token not in self._pieces:
            self._pieces[token] = bytes(self._tok.decode_bytes([token])).decode("utf-8", "replace")
        return self._pieces[token]

    def feed(self, tokens: list[int]) -> None:
        self._text += "".join(self._piece(t) for t in tokens)
        text = self._text
        while True:
            start = text.find("<", self._scan)
            end = text.find(">", start) if start >= 0 else -1
            if start < 0 or end < 0:
                break
            tag = text[start + 1 : end]
            if tag.startswith("/"):
                self._depth -= 1 if tag[1:] in self._nesting or tag[1:] == "BehaviorTree" else 0
            elif tag in self._nesting or tag == "BehaviorTree":
                self._depth += 1
            self._scan = end + 1

    def active(self, produced: int) -> bool:
        return self._max - produced <= self.PER_OPEN * (self._depth + 1) + self.SLACK

    def filter(self, allowed: Any) -> Any:
        """The narrowed mask (a numpy bool array), or ``allowed`` itself."""
        import numpy as np

        pending = self._text[self._scan :]
        cut = pending.rfind("<")
        pending = pending[cut:] if cut >= 0 else ""
        candidates = np.flatnonzero(allowed)
        closing: list[int] = []
        ending: list[int] = []
        neutral: list[int] = []
        blank: list[int] = []
        for token in candidates.tolist():
            piece = self._piece(int(token))
            frag = pending + piece
            at = frag.rfind("<")
            if at < 0:
                (neutral if piece.strip() else blank).append(token)
                continue
            name = frag[at + 1 :].split(">", 1)[0]
            if name.startswith("/"):
                closing.append(token)
            elif name and any(t.startswith(name) or name.startswith(t) for t in self._ending):
                ending.append(token)
            elif (
                not name
                or any(t.startswith(name) for t in self._leaves)
                or not any(t.startswith(name) or name.startswith(t) for t in self._nesting)
            ):
                neutral.append(token)
        keep = closing or ending or neutral or blank
        if not keep:
            return allowed
        narrowed = np.zeros_like(allowed)
        narrowed[keep] = True
        return narrowed
