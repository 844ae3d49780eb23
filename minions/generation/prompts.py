"""Prompts: the paper's modular format, zero- to N-shot, three styles, the agent's primitives.

A prompt has a system prompt (the environment, the node kinds, and exactly the agent's
primitives, read from its :class:`~minions.core.primitives.PrimitiveSet`), then ``shots`` example
requests with their trees, then the request for the task. :meth:`PromptBuilder.messages`
gives chat messages (rendered by the backend with the model's own chat template);
:meth:`PromptBuilder.text` gives the paper's listing "Modular Prompt Format" verbatim, for base
models and completion endpoints::

    {SYSTEM_PROMPT}

    USER REQUEST: Generate behavior tree to "{TASK_1}". Output only the XML behavior tree
    without extra text or explanations of the tree.

    RESPONSE: {BT_1}
    ...
    USER REQUEST: Generate behavior tree to "{TASK}". Output only ...

    RESPONSE:

``format="compact"`` is the short form for trained models (the shipped adapter was trained on
it, byte for byte): chat messages whose system prompt names only the node kinds (a 0-shot
prompt of 68 SmolLM2 tokens instead of 719), each shot a user turn holding only the task and
an assistant turn holding the compact tree::

    Write one XML behavior tree for a robot swarm. Root: BehaviorTree (one child).
    Composites: Selector, Sequence. Leaves: Condition, ActuatorAction, StateAction.

The style (``layman``, ``technical``, ``spoonfed``) is how the examples' tasks are phrased:
layman is the example's own text; technical and spoon-fed are written from the example's tree
by :func:`minions.core.describe.describe` unless the examples file gives them. Examples that name a
primitive the agent lacks are skipped, so the prompt never mentions one.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core import nodes
from ..core.errors import ConfigError
from ..core.primitives import PrimitiveSet, primitives_of
from ..core.tree import Node, parse_xml, to_xml

STYLES = ("layman", "technical", "spoonfed")
FORMATS = ("chat", "modular", "compact")
"""Prompt formats: chat messages, the paper's modular text, the compact chat form."""
MAX_SHOTS = 5
REQUEST = (
    'Generate behavior tree to "{task}". Output only the XML behavior tree without extra '
    "text or explanations of the tree."
)
EXAMPLES_PATH = Path(__file__).parents[1] / "data" / "examples.json"
"""The shipped shot examples."""
DEFAULT_ENVIRONMENT = "The agents are robots in a simulated environment."
DEFAULT_ENV = "Foraging-v1"
"""The environment whose description the system prompt gives unless told otherwise."""


def environment_description(env: str) -> str:
    """What the system prompt says of ``env``: its :attr:`sim.Env.prompt_description`."""
    import sim

    return sim.registry[env].prompt_description


@dataclass(frozen=True)
class Example:
    """A shot: a task (by style) and its tree."""

    tree: str
    task: Mapping[str, str]

    def __post_init__(self) -> None:
        if "layman" not in self.task:
            raise ConfigError(f"example {self.tree[:60]!r} has no layman task")
        parse_xml(self.tree)  # raises TreeParseError with its line

    @property
    def node(self) -> Node:
        return parse_xml(self.tree)

    def primitives(self) -> set[str]:
        return {leaf.text or "" for leaf in self.node.leaves()}


@dataclass(frozen=True)
class ExampleSet:
    """Examples, and the environment description a user's examples file may give (the shipped
    file gives none: the environment describes itself, see :func:`environment_description`)."""

    examples: tuple[Example, ...]
    environment: str | None = None
    source: str = field(default="", compare=False)

    @classmethod
    def load(cls, path: str | Path | None = None) -> ExampleSet:
        """Examples from a JSON file (default: ``minions/data/examples.json``).

        Format: ``{"examples": [{"task": "..." | {"layman": "...", "technical": "...",
        "spoonfed": "..."}, "tree": "<BehaviorTree>..."}]}``, optionally with ``"environment":
        "..."`` to describe the environment the examples were written for.
        """
        if path is None:
            text = EXAMPLES_PATH.read_text(encoding="utf-8")
            source = "minions/data/examples.json"
        else:
            try:
                text = Path(path).read_text(encoding="utf-8")
            except OSError as exc:
                raise ConfigError(f"cannot read examples file {str(path)!r}: {exc}") from None
            source = str(path)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"examples file {source}: line {exc.lineno}: {exc.msg}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "") -> ExampleSet:
        unknown = set(data) - {"description", "environment", "examples"}
        if unknown:
            raise ConfigError(f"examples {source}: unknown keys {sorted(unknown)}")
        items = data.get("examples")
        if not isinstance(items, list):
            raise ConfigError(f"examples {source}: 'examples' must be a list")
        examples = []
        for i, item in enumerate(items):
            if not isinstance(item, Mapping) or "tree" not in item or "task" not in item:
                raise ConfigError(f"examples {source}: example {i} needs 'task' and 'tree'")
            task = item["task"]
            tasks = {"layman": task} if isinstance(task, str) else dict(task)
            bad = set(tasks) - set(STYLES)
            if bad:
                raise ConfigError(
                    f"examples {source}: example {i}: unknown styles {sorted(bad)};"
                    f" allowed: {', '.join(STYLES)}"
                )
            examples.append(Example(tree=str(item["tree"]), task=tasks))
        env = data.get("environment")
        return cls(tuple(examples), str(env) if env else None, source)


def _check_style(style: str) -> None:
    if style not in STYLES:
        raise ConfigError(f"unknown prompt style {style!r}; choose one of: {', '.join(STYLES)}")


def system_prompt(
    primitives: PrimitiveSet | type | object,
    *,
    environment: str,
    registry: nodes.NodeRegistry | None = None,
) -> str:
    """The system prompt: the environment, the node kinds, and exactly the agent's primitives."""
    prims = primitives_of(primitives)
    reg = registry or nodes.registry
    kinds = [k for k in reg if not k.is_leaf] + [
        k for k in reg if k.is_leaf and prims.by_type(k.name)
    ]
    lines = [
        "You write behavior trees in XML that control the robots of a swarm.",
        "",
        f"ENVIRONMENT: {environment}",
        "",
        "Every robot ticks its tree from the root at every step. Node kinds:",
    ]
    for kind in kinds:
        desc = kind.description or ("a composite node" if not kind.is_leaf else "a leaf node")
        lines.append(
            f"- <{kind.name}>: {desc}"
            + ("; its text is one of the primitives below" if kind.is_leaf else ".")
        )
    lines += ["", "PRIMITIVES (the only texts a leaf may have, by node kind):"]
    for node_type in [k.name for k in kinds if k.is_leaf]:
        lines.append(f"{node_type}:")
        for prim in prims.by_type(node_type):
            desc = prim.description or prim.phrase
            lines.append(f"- {prim.name}: {desc}")
    lines += ["", "Answer with one XML behavior tree and nothing else."]
    return "\n".join(lines)


def compact_system_prompt(registry: nodes.NodeRegistry | None = None) -> str:
    """The compact system prompt: the node kinds in two lines, no primitives, no prose.

    The primitives are left out on purpose: listing the robot's 18 takes 160 of its 190 tokens,
    a model trained on the format learned them from its trees, and the grammar allows exactly
    the agent's primitives anyway. At CPU training speed (16-60 tokens/s) that is most of a row.
    """
    reg = registry or nodes.registry
    composites = [k.name for k in reg if not k.is_leaf]
    leaves = [k.name for k in reg if k.is_leaf]
    root = composites[0] if composites else "BehaviorTree"
    return (
        f"Write one XML behavior tree for a robot swarm. Root: {root} (one child).\n"
        f"Composites: {', '.join(composites[1:])}. Leaves: {', '.join(leaves)}."
    )


class PromptBuilder:
    """Builds the prompts for one agent, style, shot count and examples file."""

    def __init__(
        self,
        primitives: PrimitiveSet | type | object,
        *,
        style: str = "layman",
        shots: int = 0,
        examples: ExampleSet | str | Path | None = None,
        environment: str | None = None,
        env: str | None = DEFAULT_ENV,
        registry: nodes.NodeRegistry | None = None,
    ) -> None:
        """The environment the system prompt describes: ``environment`` when given, else the
        examples file's, else the registered environment ``env``'s own description."""
        _check_style(style)
        if not 0 <= shots <= MAX_SHOTS:
            raise ConfigError(f"shots must be between 0 and {MAX_SHOTS}, got {shots}")
        self.primitives = primitives_of(primitives)
        self.style = style
        self.shots = shots
        self.examples = examples if isinstance(examples, ExampleSet) else ExampleSet.load(examples)
        self.environment = (
            environment
            or self.examples.environment
            or (environment_description(env) if env else "")
            or DEFAULT_ENVIRONMENT
        )
        self.system = system_prompt(
            self.primitives, environment=self.environment, registry=registry
        )
        self.compact_system = compact_system_prompt(registry)
        self.shot_examples = self._pick(shots)

    def _pick(self, shots: int) -> list[tuple[str, str]]:
        names = set(self.primitives.names())
        usable = [e for e in self.examples.examples if e.primitives() <= names]
        if len(usable) < shots:
            raise ConfigError(
                f"{shots}-shot prompts need {shots} examples that use only the agent's "
                f"primitives; {self.examples.source or 'the examples'} has {len(usable)}"
            )
        return [(self._phrase(e), to_xml(e.node, pretty=False)) for e in usable[:shots]]

    def _phrase(self, example: Example) -> str:
        if self.style in example.task:
            return example.task[self.style]
        from ..core.describe import describe

        return describe(example.node, self.primitives, self.style)

    def messages(self, task: str) -> list[dict[str, str]]:
        """Chat messages: system, then a user/assistant pair per shot, then the task."""
        task = _check_task(task)
        out = [{"role": "system", "content": self.system}]
        for shot_task, tree in self.shot_examples:
            out.append({"role": "user", "content": REQUEST.format(task=shot_task)})
            out.append({"role": "assistant", "content": tree})
        out.append({"role": "user", "content": REQUEST.format(task=task)})
        return out

    def compact(self, task: str) -> list[dict[str, str]]:
        """The compact chat form: short system prompt, each turn only the task or the tree."""
        task = _check_task(task)
        out = [{"role": "system", "content": self.compact_system}]
        for shot_task, tree in self.shot_examples:
            out.append({"role": "user", "content": shot_task})
            out.append({"role": "assistant", "content": tree})
        out.append({"role": "user", "content": task})
        return out

    def text(self, task: str) -> str:
        """The paper's modular prompt as one text, ending with ``RESPONSE: ``."""
        task = _check_task(task)
        parts = [self.system]
        for shot_task, tree in self.shot_examples:
            parts.append(f"USER REQUEST: {REQUEST.format(task=shot_task)}\n\nRESPONSE: {tree}")
        parts.append(f"USER REQUEST: {REQUEST.format(task=task)}\n\nRESPONSE: ")
        return "\n\n".join(parts)

    def build(self, task: str, *, format: str = "chat") -> str | list[dict[str, str]]:
        """``messages(task)`` for ``format="chat"``, ``text(task)`` for ``"modular"``,
        ``compact(task)`` for ``"compact"``."""
        if format == "chat":
            return self.messages(task)
        if format == "modular":
            return self.text(task)
        if format == "compact":
            return self.compact(task)
        raise ConfigError(f"unknown prompt format {format!r}; choose one of: {', '.join(FORMATS)}")


def _check_task(task: str) -> str:
    text = " ".join(str(task).split())
    if not text:
        raise ConfigError("the task text is empty")
    return text.replace('"', "'")


def styles() -> Sequence[str]:
    return STYLES
