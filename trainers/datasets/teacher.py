"""A teacher model for datasets: rephrasing (Method A's layman prompt) and filling structures
(Method B), through any backend ``minions.load_backend`` loads.

``Teacher("smollm2-135m")`` is the embedded model on llama.cpp (offline, the default);
``Teacher("gemma3-270m")``, a ``.gguf`` path, a transformers directory (``backend="hf"``) or an
OpenAI-compatible server (``Teacher("http://127.0.0.1:8080/v1#served-name")``) work the same.
Every answer is decoded under a grammar: a rephrasing is one line of plain text of bounded
length; a Method B answer is a task line and then exactly the placeholder tree with only its
leaf names free (:func:`structure_grammar`). A call that fails gives None for that item; the
other items go on.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from minions import ConfigError, Node, PrimitiveSet, load_backend, to_xml
from minions.generation.backends.base import Constraint, DecodingParams

from . import leakage

TEXT_MIN, TEXT_MAX = 12, 220
_TEXT = rf"/[A-Za-z][A-Za-z0-9 ,.;:'()!?-]{{{TEXT_MIN - 1},{TEXT_MAX - 1}}}/"

REPHRASE_SYSTEM = (
    "You rewrite instructions for a robot swarm in plain everyday words, the way a person who "
    "is not an engineer would ask for it. Answer with one or two short sentences."
)


def text_grammar() -> str:
    """Lark: one line of plain text, ``TEXT_MIN`` to ``TEXT_MAX`` characters."""
    return f"start: TEXT\nTEXT: {_TEXT}\n"


def _lit(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def structure_grammar(structure: Node, primitives: PrimitiveSet) -> str:
    """Lark for ``TASK: <text>\\nTREE: <the structure, compact>`` where only the leaf names are
    free: each placeholder leaf is one of the agent's primitives of that node kind."""
    rules: dict[str, str] = {}

    def emit(node: Node) -> list[str]:
        if not node.children:
            names = primitives.names(node.kind)
            if not names:
                raise ConfigError(f"{primitives.owner} has no {node.kind} primitive")
            rule = f"leaf_{node.kind.lower()}"
            rules[rule] = " | ".join(_lit(n) for n in names)
            return [_lit(f"<{node.kind}>"), rule, _lit(f"</{node.kind}>")]
        parts = [_lit(f"<{node.kind}>")]
        for child in node.children:
            parts += emit(child)
        parts.append(_lit(f"</{node.kind}>"))
        return parts

    body = " ".join(emit(structure))
    lines = [f'start: "TASK: " TEXT "\\nTREE: " {body}', f"TEXT: {_TEXT}"]
    lines += [f"{name}: {alts}" for name, alts in sorted(rules.items())]
    return "\n".join(lines) + "\n"


def _backend(model: str, backend: str | None, **kw: Any) -> Any:
    if model.startswith(("http://", "https://")):
        url, _, served = model.partition("#")
        return load_backend("openai", served or "default", base_url=url, **kw)
    return load_backend(backend or "llama", model, **kw)


class Teacher:
    """A model that writes task texts (see the module docstring)."""

    def __init__(
        self,
        model: str = "smollm2-135m",
        *,
        backend: str | None = None,
        temperature: float = 0.7,
        seed: int = 0,
        **kw: Any,
    ) -> None:
        self.model = model
        self.backend = _backend(model, backend, **kw)
        self.temperature = temperature
        self.seed = seed
        self.failures: list[str] = []

    def _generate(self, messages: list[dict[str, str]], lark: str, max_tokens: int) -> str | None:
        params = DecodingParams(temperature=self.temperature, seed=self.seed, max_tokens=max_tokens)
        try:
            completion = self.backend.generate(
                messages, grammar=Constraint(lark=lark), params=params
            )
        except Exception as exc:  # one failing call never loses the rest
            self.failures.append(f"{type(exc).__name__}: {exc}")
            return None
        return str(completion.text)

    def rephrase(self, technical: Sequence[str]) -> list[str | None]:
        """A layman rephrasing per technical prompt (None where it failed or leaked)."""
        out: list[str | None] = []
        for text in technical:
            messages = [
                {"role": "system", "content": REPHRASE_SYSTEM},
                {"role": "user", "content": f"Rewrite in plain words: {text}"},
            ]
            answer = self._generate(messages, text_grammar(), 80)
            out.append(clean_text(answer))
        return out

    def fill(
        self, structure: Node, primitives: PrimitiveSet, system: str, max_tokens: int = 0
    ) -> tuple[str, str] | None:
        """``(task text, tree XML)`` for a placeholder structure, or None."""
        user = (
            "Here is a behavior tree whose leaves are placeholders (...):\n"
            f"{to_xml(structure, pretty=True)}\n"
            "Think of a task the robots could solve with exactly this structure. Write the task "
            "in one plain sentence after 'TASK: ', then the tree after 'TREE: ' with every "
            "placeholder replaced by a primitive of that node's type."
        )
        messages = [{"role": "system", "content": system}, {"role": "user", "content": user}]
        budget = max_tokens or 80 + 12 * structure.size
        answer = self._generate(messages, structure_grammar(structure, primitives), budget)
        if answer is None or "\nTREE: " not in answer:
            return None
        task, _, xml = answer.partition("\nTREE: ")
        text = clean_text(task.removeprefix("TASK: "))
        return None if text is None else (text, xml.strip())


def clean_text(text: str | None) -> str | None:
    """A task text tidied (spaces, final stop), or None when empty or a paper-prompt copy."""
    if text is None:
        return None
    text = re.sub(r"\s+", " ", text).strip()
    if len(text) < TEXT_MIN:
        return None
    if text[-1] not in ".!?":
        text += "."
    text = text[0].upper() + text[1:]
    return None if leakage.leaks(text) is not None else text
