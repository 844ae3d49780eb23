"""Constrained generation: task → prompt → grammar-constrained decoding → parse → validate.

:class:`TreeGenerator` ties a backend to an agent, a grammar, a prompt style and a shot count.
With ``constrain=True`` (the default) the grammar compiled from the agent's primitives is
enforced while decoding, so every finished tree is valid and names only the agent's primitives;
a run that hits the token limit returns an incomplete, invalid :class:`Generation` whose
``reason`` says so. With ``constrain=False`` the model writes freely and the tree is extracted
from its text and validated afterwards (the paper's baseline). A backend that cannot enforce a
grammar (an OpenAI-compatible server without grammar support) is retried with the validator's
issues in the prompt, and its generations report ``constrained=False``.

A goals-first model (its backend carries a :class:`~minions.generation.goals.GoalLibrary`)
decodes the task's goal string under a grammar of the library's goal strings instead, and its
tree is the library's searched tree for those goals (:mod:`minions.generation.goals`); the
generation's ``extra`` says which goals were written (``goals``).
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from ..core.analysis import analyze
from ..core.errors import ConfigError, TreeParseError
from ..core.grammar import Grammar, load_grammar
from ..core.primitives import PrimitiveSet, load_agent, primitives_of
from ..core.tree import Node, parse_xml, to_xml
from ..core.validate import Issue, ValidationReport, Validator
from .backends.base import Backend, Completion, Constraint, DecodingParams, FinishReason
from .goals import GOAL_TOKENS, GoalLibrary, goal_messages
from .prompts import DEFAULT_ENV, ExampleSet, PromptBuilder

DEFAULT_AGENT = "sim.robot:RobotAgent"
GENERATION_PARAMS = DecodingParams(temperature=0.0, max_tokens=384, repetition_penalty=1.3)
"""Defaults for trees: greedy, enough tokens for a tree of a dozen leaves, and a mild penalty
on choices already made (without it a greedy 135M model repeats one Sequence to the budget)."""

_TREE = re.compile(r"<BehaviorTree\b.*?</BehaviorTree\s*>", re.DOTALL)
_OPEN = re.compile(r"<BehaviorTree\b")


@dataclass(frozen=True)
class Generation:
    """One generated tree and everything about how it was made."""

    task: str
    xml: str
    tree: Node | None
    report: ValidationReport
    tokens_generated: int
    tokens_forced: int
    seconds: float
    finish_reason: FinishReason
    constrained: bool
    text: str = ""
    reason: str | None = None
    attempts: int = 1
    prompt_tokens: int = 0
    style: str = "layman"
    shots: int = 0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def valid(self) -> bool:
        return self.report.valid

    @property
    def tokens_per_second(self) -> float:
        return self.tokens_generated / self.seconds if self.seconds > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The JSON form that ``minions generate --json`` prints (with ``goals`` where a
        goals-first model wrote them)."""
        goals = {"goals": self.extra["goals"]} if "goals" in self.extra else {}
        return {
            **goals,
            "task": self.task,
            "tree": self.xml,
            "valid": self.valid,
            "issues": [issue.to_dict() for issue in self.report.issues],
            "reason": self.reason,
            "constrained": self.constrained,
            "finish_reason": self.finish_reason,
            "tokens_generated": self.tokens_generated,
            "tokens_forced": self.tokens_forced,
            "prompt_tokens": self.prompt_tokens,
            "seconds": round(self.seconds, 4),
            "tokens_per_s": round(self.tokens_per_second, 2),
            "attempts": self.attempts,
            "style": self.style,
            "shots": self.shots,
        }


def extract_tree(text: str) -> str | None:
    """The first ``<BehaviorTree>...</BehaviorTree>`` in free text, or None."""
    match = _TREE.search(text)
    return match.group(0) if match else None


def _resolve_agent(agent: str | type | PrimitiveSet | object) -> PrimitiveSet:
    if isinstance(agent, str):
        return primitives_of(load_agent(agent))
    return primitives_of(agent)


class TreeGenerator:
    """Generates behavior trees for tasks with one backend, agent and grammar."""

    def __init__(
        self,
        backend: Backend,
        *,
        agent: str | type | PrimitiveSet | object = DEFAULT_AGENT,
        grammar: Grammar | str | None = None,
        style: str = "layman",
        shots: int = 0,
        constrain: bool = True,
        examples: ExampleSet | str | None = None,
        env: str | None = DEFAULT_ENV,
        prompt_format: str | None = None,
        params: DecodingParams | None = None,
        retries: int = 2,
    ) -> None:
        from ..core.compile import compile_grammar
        from .prompts import FORMATS

        if prompt_format is None:  # the format the model was trained on, else chat
            prompt_format = getattr(backend, "prompt_format", None) or "chat"
        if prompt_format not in FORMATS:
            raise ConfigError(
                f"unknown prompt format {prompt_format!r}; choose one of: {', '.join(FORMATS)}"
            )
        if retries < 0:
            raise ConfigError(f"retries must be >= 0, got {retries}")
        self.backend = backend
        self.primitives = _resolve_agent(agent)
        self.grammar = load_grammar(grammar)
        self.style = style
        self.shots = shots
        self.constrain = constrain
        self.prompt_format = prompt_format
        # default: GENERATION_PARAMS with a trained model's own decoding defaults over it
        self.params = params or replace(
            GENERATION_PARAMS, **getattr(backend, "sampling_defaults", None) or {}
        )
        self.retries = retries
        self._examples = examples if isinstance(examples, ExampleSet) else ExampleSet.load(examples)
        self.env = env
        self._builders: dict[tuple[str, int], PromptBuilder] = {}
        self.builder = self._builder(style, shots)
        analysis = analyze(self.grammar, self.primitives)  # what this agent's trees contain
        self.constraint = Constraint.from_compiled(
            compile_grammar(self.grammar, self.primitives, format="lark"),
            compile_grammar(self.grammar, self.primitives, format="gbnf"),
            nesting_tags=analysis.nesting_tags(),
            leaf_tags=analysis.leaf_tags(),
            closing_leaf_tags=analysis.closing_leaf_tags(),
        )
        self.validator = Validator(self.grammar, self.primitives)
        self.goals: GoalLibrary | None = getattr(backend, "goal_library", None)
        """A goals-first model's library (None: the model writes the tree)."""
        if self.goals is not None and env is not None and self.goals.env != env:
            raise ConfigError(
                f"this goals-first model's trees are for {self.goals.env}, not {env} "
                f"(use --env {self.goals.env})"
            )

    def set_examples(self, examples: ExampleSet | str | None) -> None:
        """Use other shot examples from now on (an :class:`ExampleSet`, a file, or None for the
        shipped ones): the prompts of later calls take their shots from them, in order."""
        self._examples = examples if isinstance(examples, ExampleSet) else ExampleSet.load(examples)
        self._builders.clear()
        self.builder = self._builder(self.style, self.shots)

    def _builder(self, style: str, shots: int) -> PromptBuilder:
        key = (style, shots)
        if key not in self._builders:
            self._builders[key] = PromptBuilder(
                self.primitives, style=style, shots=shots, examples=self._examples, env=self.env
            )
        return self._builders[key]

    def prompt(
        self, task: str, *, style: str | None = None, shots: int | None = None
    ) -> str | list[dict[str, str]]:
        """The prompt the backend receives for ``task``."""
        builder = self._builder(style or self.style, self.shots if shots is None else shots)
        return builder.build(task, format=self.prompt_format)

    def _params(self, params: DecodingParams | None, overrides: dict[str, Any]) -> DecodingParams:
        base = params or self.params
        unknown = set(overrides) - set(DecodingParams.__dataclass_fields__)
        if unknown:
            raise ConfigError(
                f"unknown generation options {sorted(unknown)}; allowed: style, "
                f"shots, params, {', '.join(DecodingParams.__dataclass_fields__)}"
            )
        return replace(base, **overrides) if overrides else base

    def generate(
        self,
        task: str,
        *,
        style: str | None = None,
        shots: int | None = None,
        params: DecodingParams | None = None,
        **overrides: Any,
    ) -> Generation:
        """One tree for ``task``; ``overrides`` are :class:`DecodingParams` fields."""
        p = self._params(params, overrides)
        if self.goals is not None:
            messages = goal_messages(task)
            completion = self.backend.generate(
                messages, grammar=self._goal_grammar(), params=self._goal_params(p)
            )
            return self._from_goals(task, completion, p, style, shots)
        prompt = self.prompt(task, style=style, shots=shots)
        grammar = self.constraint if self.constrain else None
        started = time.perf_counter()
        completion = self.backend.generate(prompt, grammar=grammar, params=p)
        gen = self.finish(task, completion, p, style, shots)
        if self.constrain and not completion.constrained:
            gen = self._retry(task, prompt, gen, p, style, shots, started)
        return gen

    def generate_many(
        self,
        tasks: Sequence[str],
        *,
        style: str | None = None,
        shots: int | None = None,
        params: DecodingParams | None = None,
        **overrides: Any,
    ) -> list[Generation]:
        """Trees for several tasks, batched where the backend batches (one seed per task)."""
        p = self._params(params, overrides)
        if self.goals is not None:
            done = self.backend.generate_batch(
                [goal_messages(t) for t in tasks],
                grammar=self._goal_grammar(),
                params=self._goal_params(p),
            )
            return [
                self._from_goals(task, comp, p, style, shots)
                for task, comp in zip(tasks, done, strict=True)
            ]
        prompts = [self.prompt(t, style=style, shots=shots) for t in tasks]
        grammar = self.constraint if self.constrain else None
        completions = self.backend.generate_batch(prompts, grammar=grammar, params=p)
        out = []
        for i, (task, prompt, comp) in enumerate(zip(tasks, prompts, completions, strict=True)):
            seeded = p if p.seed is None else replace(p, seed=p.seed + i)
            gen = self.finish(task, comp, seeded, style, shots)
            if self.constrain and not comp.constrained:
                gen = self._retry(task, prompt, gen, seeded, style, shots, time.perf_counter())
            out.append(gen)
        return out

    # ----- goals first ----------------------------------------------------------------------

    def _goal_grammar(self) -> Constraint | None:
        assert self.goals is not None
        return self.goals.constraint if self.constrain else None

    def _goal_params(self, params: DecodingParams) -> DecodingParams:
        """The tree's policy (temperature, seed) with a goal string's budget and no penalty."""
        return replace(params, max_tokens=GOAL_TOKENS, repetition_penalty=1.0)

    def _from_goals(
        self,
        task: str,
        completion: Completion,
        params: DecodingParams,
        style: str | None,
        shots: int | None,
    ) -> Generation:
        """The library's tree for the goals the model wrote, checked like any tree."""
        assert self.goals is not None
        written = completion.text.strip()
        tree = self.goals.tree(written)
        if tree is None:  # only where the backend could not enforce the goals' grammar
            reason = f"the goals {written!r} are not in this model's library"
            gen = self.finish(task, replace(completion, text=""), params, style, shots)
            gen = replace(gen, xml="", tree=None, report=ValidationReport((Issue("xml", reason),)))
            return replace(gen, reason=reason, extra={"goals": written})
        # the tree's text is the library's; the counts and times are the goal string's
        gen = self.finish(
            task, replace(completion, text=tree, finish_reason="stop"), params, style, shots
        )
        return replace(gen, text=written, extra={"goals": written, "tree_from": "library"})

    # ----- turning text into a checked tree ------------------------------------------------

    def finish(
        self,
        task: str,
        completion: Completion,
        params: DecodingParams,
        style: str | None,
        shots: int | None,
        attempts: int = 1,
    ) -> Generation:
        """The checked tree of one of the backend's completions for ``task`` (what
        :meth:`generate` returns; a trainer decoding with the backend itself calls it)."""
        text = completion.text
        reason: str | None = None
        found = extract_tree(text) if not completion.constrained else text.strip()
        if found is None:
            found = text.strip()
            if completion.finish_reason == "length" and _OPEN.search(text):
                reason = f"the token limit ({params.max_tokens}) was reached before </BehaviorTree>"
            else:
                reason = "the output contains no <BehaviorTree>...</BehaviorTree> element"
        elif completion.finish_reason == "length" and completion.constrained:
            reason = (
                f"the token limit ({params.max_tokens}) was reached before the tree was complete"
            )
        tree: Node | None = None
        if reason is not None and found == "":
            report = ValidationReport((Issue("xml", reason),))
        else:
            report = self.validator.validate(found)
            tree = report.tree
            if reason is None and not report.valid:
                reason = report.summary()
            elif reason is not None and report.valid:
                reason = None  # an untruncated tree inside a long free-text answer
        xml = found
        if tree is not None and report.valid:
            xml = to_xml(tree, pretty=True)
        elif tree is None:
            try:
                tree = parse_xml(found) if found else None
            except TreeParseError:
                tree = None
        return Generation(
            task=task,
            xml=xml,
            tree=tree,
            report=report,
            tokens_generated=completion.tokens_generated,
            tokens_forced=completion.tokens_forced,
            seconds=completion.seconds,
            finish_reason=completion.finish_reason,
            constrained=completion.constrained,
            text=text,
            reason=reason,
            attempts=attempts,
            prompt_tokens=completion.prompt_tokens,
            style=style or self.style,
            shots=self.shots if shots is None else shots,
        )

    def _retry(
        self,
        task: str,
        prompt: str | list[dict[str, str]],
        gen: Generation,
        params: DecodingParams,
        style: str | None,
        shots: int | None,
        started: float,
    ) -> Generation:
        """Validate-and-retry for a backend that cannot enforce the grammar."""
        tokens, forced, seconds = gen.tokens_generated, gen.tokens_forced, gen.seconds
        attempt = 1
        while not gen.valid and attempt <= self.retries:
            attempt += 1
            feedback = (
                "That tree is not valid: "
                + "; ".join(str(i) for i in gen.report.issues)
                + ". Answer again with only a corrected XML behavior tree."
            )
            if isinstance(prompt, str):
                prompt = f"{prompt}{gen.text}\n\n{feedback}\n\nRESPONSE: "
            else:
                prompt = [
                    *prompt,
                    {"role": "assistant", "content": gen.text},
                    {"role": "user", "content": feedback},
                ]
            completion = self.backend.generate(prompt, grammar=self.constraint, params=params)
            gen = self.finish(task, completion, params, style, shots, attempts=attempt)
            tokens += gen.tokens_generated
            forced += gen.tokens_forced
            seconds += gen.seconds
        return replace(
            gen,
            tokens_generated=tokens,
            tokens_forced=forced,
            seconds=seconds,
            attempts=attempt,
            extra={
                **gen.extra,
                "validity_guaranteed": False,
                "wall_seconds": time.perf_counter() - started,
            },
        )
