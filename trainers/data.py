"""Training rows: dataset JSONL → the exact prompt ``minions generate`` builds → token ids.

A row (issue 9) has at least ``prompt`` (the task text) and ``tree`` (XML); ``style`` and
``task`` are used when present. The prompt is
:class:`minions.generation.prompts.PromptBuilder`'s, in the
configured format, rendered with the tokenizer's chat template exactly as the backends render it
(``add_generation_prompt=True``); the completion is the tree in compact XML followed by the
end-of-turn token, and only the completion carries loss. The paper's nine evaluation prompts
are refused as training rows.
"""

from __future__ import annotations

import json
import random
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from minions.core.errors import ConfigError
from minions.core.tree import parse_xml, to_xml
from minions.generation.backends.base import render_plain
from minions.generation.prompts import STYLES, ExampleSet, PromptBuilder

DEFAULT_AGENT = "sim.robot:RobotAgent"


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", " ", text.lower()).strip()


def evaluation_prompts() -> set[str]:
    """Every evaluation prompt, normalised (lowercase words): the paper's nine and the test
    prompts of every benchmark suite."""
    from .datasets import leakage

    return {_norm(h.text) for h in leakage.held_out()}


@dataclass(frozen=True)
class Row:
    """One training example: task text, style, the tree (compact XML) and the task name."""

    prompt: str
    tree: str
    style: str = "layman"
    task: str = ""

    def __post_init__(self) -> None:
        if self.style not in STYLES:
            raise ConfigError(f"row style {self.style!r}; allowed: {', '.join(STYLES)}")


def read_rows(path: str | Path) -> list[Row]:
    """Rows of a JSONL dataset; a bad line is a :class:`ConfigError` with its number."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ConfigError(f"cannot read dataset {str(path)!r}: {exc}") from None
    rows = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            item = json.loads(line)
            if not isinstance(item, Mapping):
                raise ValueError("not a JSON object")
            rows.append(row_from_dict(item))
        except (ValueError, KeyError) as exc:
            raise ConfigError(f"dataset {path}: line {n}: {exc}") from None
    if not rows:
        raise ConfigError(f"dataset {path} has no rows")
    return rows


def row_from_dict(item: Mapping[str, Any]) -> Row:
    for key in ("prompt", "tree"):
        if not isinstance(item.get(key), str) or not item[key].strip():
            raise ConfigError(f"a row needs a non-empty {key!r}")
    tree = to_xml(parse_xml(item["tree"]), pretty=False)
    return Row(
        prompt=" ".join(item["prompt"].split()),
        tree=tree,
        style=str(item.get("style") or "layman"),
        task=str(item.get("task") or ""),
    )


def check_not_evaluation(
    rows: Iterable[Row], *, specs: Iterable[str] = (), env: str = "Foraging-v1"
) -> None:
    """Refuse evaluation data as training data: the paper's nine prompts, a benchmark suite's
    test prompts, and rows of a suite's test tasks (except the tasks named in ``specs``: the
    task-adaptive loop's, whose rows it wrote itself from the task's goals)."""
    from .datasets import tasks as T

    rows = list(rows)
    allowed = {T.get_task(s, env).name for s in specs}
    held = evaluation_prompts()
    bad = [r.prompt for r in rows if _norm(r.prompt) in held]
    if bad:
        raise ConfigError(
            f"{len(bad)} rows are evaluation prompts (never train on them), e.g. {bad[0]!r}"
        )
    T.refuse_test(sorted({r.task for r in rows if r.task and r.task not in allowed}), env)


def split_dev(rows: Sequence[Row], fraction: float, seed: int) -> tuple[list[Row], list[Row]]:
    """A dev split by task text: no dev prompt is also a training prompt."""
    prompts = sorted({r.prompt for r in rows})
    random.Random(seed).shuffle(prompts)
    n_dev = round(len(prompts) * fraction) if fraction > 0 else 0
    if fraction > 0 and len(prompts) > 1:
        n_dev = max(1, n_dev)
    dev = set(prompts[:n_dev])
    return [r for r in rows if r.prompt not in dev], [r for r in rows if r.prompt in dev]


def turn_end_id(tokenizer: Any) -> int:
    """The token that ends the assistant's turn in the model's chat template (SmolLM2's
    ``<|im_end|>``, Gemma's ``<end_of_turn>``), else the end-of-sequence token."""
    for text in ("<|im_end|>", "<end_of_turn>"):
        tid = tokenizer.convert_tokens_to_ids(text)
        if isinstance(tid, int) and tid >= 0 and tid != tokenizer.unk_token_id:
            return tid
    return int(tokenizer.eos_token_id)


class RowEncoder:
    """Encodes rows as ``input_ids`` + ``completion_mask`` with one tokenizer and prompt format."""

    def __init__(
        self,
        tokenizer: Any,
        *,
        prompt_format: str = "compact",
        agent: str | type = DEFAULT_AGENT,
        examples: ExampleSet | None = None,
        loss_on: str = "tree",
    ) -> None:
        from minions.core.primitives import load_agent

        if loss_on not in ("tree", "choices"):
            raise ConfigError(f"loss_on must be tree or choices, got {loss_on!r}")
        self.tokenizer = tokenizer
        self.prompt_format = prompt_format
        self.agent = load_agent(agent) if isinstance(agent, str) else agent
        self.examples = examples or ExampleSet.load()
        self._builders: dict[tuple[str, int], PromptBuilder] = {}
        self.end_id = turn_end_id(tokenizer)
        self.loss_on = loss_on
        self._choices: ChoiceMask | None = None

    def builder(self, style: str, shots: int) -> PromptBuilder:
        key = (style, shots)
        if key not in self._builders:
            self._builders[key] = PromptBuilder(
                self.agent, style=style, shots=shots, examples=self.examples
            )
        return self._builders[key]

    def prompt(self, task: str, style: str, shots: int) -> Any:
        return self.builder(style, shots).build(task, format=self.prompt_format)

    def prompt_ids(self, task: str, style: str, shots: int) -> list[int]:
        """Token ids of the prompt, as the backends tokenize it."""
        prompt = self.prompt(task, style, shots)
        if isinstance(prompt, str):
            return [int(i) for i in self.tokenizer(prompt)["input_ids"]]
        if not getattr(self.tokenizer, "chat_template", None):  # a base model (Gemma 3 270M)
            return [int(i) for i in self.tokenizer(render_plain(prompt))["input_ids"]]
        text = self.tokenizer.apply_chat_template(
            prompt, tokenize=False, add_generation_prompt=True
        )
        return [int(i) for i in self.tokenizer(text, add_special_tokens=False)["input_ids"]]

    def encode(self, row: Row, shots: int) -> dict[str, list[int]]:
        """``input_ids`` and ``completion_mask``: the loss is on the tree and the end of the
        turn, or with ``loss_on="choices"`` on the tree tokens the grammar does not force."""
        prompt = self.prompt_ids(row.prompt, row.style, shots)
        tree = [int(i) for i in self.tokenizer(row.tree, add_special_tokens=False)["input_ids"]]
        completion = [*tree, self.end_id]
        mask = [1] * len(completion)
        if self.loss_on == "choices":
            if self._choices is None:
                self._choices = ChoiceMask(self.tokenizer, self.agent)
            mask = [*self._choices(tree), 0]  # the grammar ends the turn once the tree closes
        return {
            "input_ids": prompt + completion,
            "completion_mask": [0] * len(prompt) + mask,
        }

    def encode_all(
        self, rows: Sequence[Row], shots: Sequence[int], seed: int
    ) -> list[dict[str, list[int]]]:
        """Every row with a shot count drawn (seeded) from ``shots``."""
        rng = random.Random(seed)
        return [self.encode(row, rng.choice(list(shots))) for row in rows]


class ChoiceMask:
    """Which tokens of a tree carry a choice under the robot's grammar.

    The constrained decoder evaluates, without sampling them, the bytes the grammar forces after
    a sampled token (closing tags, the rest of a primitive's name; llguidance's forced bytes). A
    tree token that lies wholly inside the bytes forced at its position is such a token (0); any
    other token is one the model chooses (1). A tree the grammar does not accept token by token
    (another robot's, or a tokenization llguidance refuses) gets 1 everywhere: its loss stays on
    every token."""

    def __init__(self, tokenizer: Any, agent: type) -> None:
        import llguidance
        import llguidance.hf

        from minions import default_grammar
        from minions.core.compile import compile_grammar
        from minions.core.primitives import primitives_of
        from minions.generation.backends.base import Constraint
        from minions.generation.decoding.guidance import guidance_grammar

        self._llg = llguidance
        n_vocab = len(tokenizer)
        self.lltok = llguidance.hf.from_tokenizer(tokenizer, n_vocab=n_vocab)
        prims = primitives_of(agent)
        gram = default_grammar()
        constraint = Constraint.from_compiled(
            compile_grammar(gram, prims, format="lark"), compile_grammar(gram, prims, format="gbnf")
        )
        self.grammar = guidance_grammar(constraint, self.lltok)
        self.pieces = [
            tokenizer.convert_tokens_to_string([t]).encode("utf-8")
            for t in tokenizer.convert_ids_to_tokens(list(range(n_vocab)))
        ]
        self.refused = 0

    def __call__(self, tree: Sequence[int]) -> list[int]:
        matcher = self._llg.LLMatcher(self.lltok, self.grammar, log_level=0)
        out = []
        for token in tree:
            forced = bytes(matcher.compute_ff_bytes())
            piece = self.pieces[token] if 0 <= token < len(self.pieces) else b""
            out.append(0 if piece and forced.startswith(piece) else 1)
            if not matcher.consume_token(token):
                self.refused += 1
                return [1] * len(tree)
        return out
