"""Training configs: frozen dataclasses composed like trl's, each a command line and a TOML file.

Like trl's ``SFTConfig`` and ``GRPOConfig``, which both extend ``TrainingArguments``, the three
trainers' configs extend one base and share three groups, one dataclass each::

    TrainerConfig               model, output_dir, prompt_format, shots, seed, max_steps,
    │                           save_steps, save_total_limit, logging_steps, threads, device,
    │   lora:  LoraSettings     lora_r, lora_alpha, lora_dropout, target_modules, qlora
    │   optim: OptimSettings    learning_rate, warmup_ratio, weight_decay
    │   dev:   EvalSettings     dev_trees, dev_steps, dev_seeds
    ├── SFTConfig               + data, init_adapter, dev_data, dev_fraction, epochs, batch_size,
    │                             grad_accum, max_length
    ├── RFTConfig               + the rejection-sampling loop, and its SFT's epochs, batch_size, ...
    └── GRPOConfig              + the GRPO objective and its sampling

Every setting has one flat name (above; a group's field ``lora.r`` is ``lora_r``): it is the
``--flag`` of ``minions train sft`` / ``rft`` / ``grpo`` (underscores become dashes) and the key of
the ``--config`` TOML file, so the flat files written before the groups existed load unchanged.
The file is read first, the flags given on the command line override it; unknown keys, wrong
types and bad values are :class:`~minions.core.errors.ConfigError` naming the key and the allowed
ones. :func:`dump_toml` writes the flat keys back, each group under a comment.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import itertools
import json
import re
import tomllib
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from minions.core.errors import ConfigError

DEVICES = ("auto", "cpu", "cuda")
TARGET_MODULES = ("q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj")


def _key(name: str) -> dict[str, str]:
    """Field metadata: the flat key of a group's field (default: the field's own name)."""
    return {"key": name}


# ----- the shared groups ----------------------------------------------------------------------


@dataclass(frozen=True)
class LoraSettings:
    """The LoRA adapter (a trained start model brings its own rank, alpha and modules)."""

    r: int = field(default=8, metadata=_key("lora_r"))
    alpha: int = field(default=16, metadata=_key("lora_alpha"))
    dropout: float = field(default=0.0, metadata=_key("lora_dropout"))
    target_modules: tuple[str, ...] = TARGET_MODULES
    qlora: bool = False
    """GPU only: the base in 4-bit through bitsandbytes (QLoRA, as the paper did)."""

    def __post_init__(self) -> None:
        for name, value in (("lora_r", self.r), ("lora_alpha", self.alpha)):
            if value < 1:
                raise ConfigError(f"{name} must be >= 1, got {value}")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"lora_dropout must be in [0, 1), got {self.dropout}")
        if not self.target_modules:
            raise ConfigError("target_modules must name at least one module")


@dataclass(frozen=True)
class OptimSettings:
    """The optimiser (AdamW, as trl's trainers default to)."""

    learning_rate: float = 1e-3
    warmup_ratio: float = 0.05
    """Below 1: a share of the steps (trl's ``warmup_steps``)."""
    weight_decay: float = 0.0

    def __post_init__(self) -> None:
        if self.learning_rate <= 0:
            raise ConfigError(f"learning_rate must be positive, got {self.learning_rate}")


@dataclass(frozen=True)
class EvalSettings:
    """The dev evaluation: greedy trees for dev prompts, simulated (validity, score, success)."""

    trees: int = field(default=12, metadata=_key("dev_trees"))
    """Dev prompts whose trees are simulated (0: no dev evaluation)."""
    steps: int = field(default=500, metadata=_key("dev_steps"))
    seeds: tuple[int, ...] = field(default=(0,), metadata=_key("dev_seeds"))

    def __post_init__(self) -> None:
        from .datasets import tasks as T

        if self.trees < 0:
            raise ConfigError(f"dev_trees must be >= 0, got {self.trees}")
        if self.steps < 1:
            raise ConfigError(f"dev_steps must be >= 1, got {self.steps}")
        T.check_seeds(self.seeds, what="dev_seeds")


GROUPS = (LoraSettings, OptimSettings, EvalSettings)


# ----- the trainers' configs ------------------------------------------------------------------


@dataclass(frozen=True)
class TrainerConfig:
    """What every trainer has: its model and output, prompts, seed, checkpoints, hardware."""

    output_dir: str = ""
    model: str = "smollm2-135m"
    """SFT: the base model (an embedded name, its GGUF dequantised into transformers; a
    transformers directory; or hf:owner/name). RFT and GRPO: the model they start from, a base
    or a trained model (``default``, a trained directory), whose base is trained."""
    prompt_format: str = "compact"
    """Used for a base model; a trained model GRPO starts from is prompted in its own format."""
    shots: tuple[int, ...] = (0, 1, 2)
    """Row ``i`` is trained with ``shots[i % len(shots)]`` examples in its prompt (RFT, GRPO: a
    sample's shot count is drawn from them)."""
    seed: int = 0
    env: str = "Foraging-v1"
    """The environment (a registered id): its robot's grammar constrains sampling, its tasks
    and words give the prompts written for ``tasks``, its simulator scores trees."""
    max_steps: int = -1
    """Optimizer steps (-1: as many as ``epochs`` make)."""
    save_steps: int = 25
    save_total_limit: int = 2
    logging_steps: int = 5
    threads: int = 1
    """CPU threads for torch (one thread was faster than two on 2 busy cores)."""
    device: str = "auto"
    """auto: cuda when present (bf16), else cpu (fp32)."""
    lora: LoraSettings = field(default_factory=LoraSettings)
    optim: OptimSettings = field(default_factory=OptimSettings)
    dev: EvalSettings = field(default_factory=EvalSettings)

    def __post_init__(self) -> None:
        from minions.generation.prompts import FORMATS, MAX_SHOTS

        if self.prompt_format not in FORMATS:
            raise ConfigError(
                f"prompt_format must be one of {', '.join(FORMATS)}, got {self.prompt_format!r}"
            )
        if not self.shots or any(not 0 <= s <= MAX_SHOTS for s in self.shots):
            raise ConfigError(f"shots must be a non-empty list of 0..{MAX_SHOTS}, got {self.shots}")
        if self.device not in DEVICES:
            raise ConfigError(f"device must be one of {', '.join(DEVICES)}, got {self.device!r}")
        _at_least_one(self, "threads", "save_steps", "save_total_limit", "logging_steps")


LOSS_ON = ("tree", "choices")


def _check_loss_on(value: str) -> None:
    if value not in LOSS_ON:
        raise ConfigError(f"loss_on must be one of {', '.join(LOSS_ON)}, got {value!r}")


@dataclass(frozen=True)
class SFTConfig(TrainerConfig):
    """Supervised LoRA fine-tuning on a dataset of (task, tree) rows."""

    data: str = ""
    """JSONL dataset (issue 9 rows: at least ``prompt``, ``tree``; ``style`` optional)."""
    init_adapter: str = ""
    """A trained model (``default`` or a trained directory) of the same base whose LoRA weights
    start this run (its rank, alpha and target modules are used); empty: a fresh adapter."""
    dev_data: str = ""
    """Dev rows (default: ``dev_fraction`` of ``data``, split by task text)."""
    dev_fraction: float = 0.1
    epochs: float = 2.0
    batch_size: int = 4
    grad_accum: int = 1
    max_length: int = 1024
    loss_on: str = "tree"
    """Which tree tokens the loss is on: ``tree``, all of them (and the end of the turn);
    ``choices``, only those where the robot's grammar leaves a choice (a token the constrained
    decoder forces, a closing tag or the rest of a name, is input but not target), so the loss
    and the optimiser's step sizes are the decisions' (:meth:`trainers.data.RowEncoder.encode`)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _at_least_one(self, "batch_size", "grad_accum", "max_length")
        _check_loss_on(self.loss_on)
        if not 0.0 <= self.dev_fraction < 1.0:
            raise ConfigError(f"dev_fraction must be in [0, 1), got {self.dev_fraction}")
        if self.epochs <= 0 and self.max_steps <= 0:
            raise ConfigError("epochs or max_steps must be positive")


@dataclass(frozen=True)
class RFTConfig(TrainerConfig):
    """Rejection-sampling fine-tuning: sample under the grammar, simulate, keep the best, SFT.

    ``epochs`` .. ``max_length`` (and the base's training fields, the groups) are each
    iteration's SFT (:func:`trainers.rft.sft_config`)."""

    prompts: str = ""
    """JSONL of training prompts (``prompt``, ``task``, optional ``style``); default: the
    prompts of ``data``, else prompts written from the tasks' descriptions."""
    data: str = ""
    """Seed rows trained on before the first iteration's sampling (optional)."""
    tasks: tuple[str, ...] = ()
    """Task names to train on (default: every registered task; the paper's nine evaluation
    prompts are never among the prompts)."""
    prompts_per_style: int = 2
    """Prompts written per task and style when neither ``prompts`` nor ``data`` gives them."""
    row_prompts_per_style: int = 0
    """With ``trees_per_task``: the prompts per task and style that each task's best trees are
    paired with in the training rows, written like the sampled prompts and including them, so
    more wordings of a task teach its tree than are sampled for it (sampling costs ``k`` trees a
    prompt, a training row one pass); 0: the sampled prompts."""
    iterations: int = 2
    k: int = 8
    temperature: float = 1.0
    top_p: float = 0.95
    max_tokens: int = 320
    sample_batch: int = 8
    steps: int = 500
    seeds: tuple[int, ...] = (0, 1)
    threshold: float = 0.3
    min_success: float = 0.0
    """A kept tree must also succeed (the task's rule) on at least this share of ``seeds``;
    0: the reward threshold alone (a tree that does one of a composition's two deliveries
    scores above 0.3 and is kept)."""
    keep_per_prompt: int = 2
    best_margin: float = 1.0
    """Per task, the kept rows (earlier iterations' too) that succeed as often as its best row
    and score within this of it; 1: every kept row (:func:`trainers.rft.merge`)."""
    trees_per_task: int = 0
    """Train on each task's this many best kept trees, paired with every prompt of the task
    (:func:`trainers.rft.task_rows`); 0: on the kept rows as they are (per prompt)."""
    restart_from_base: bool = True
    """True: each iteration trains a fresh adapter from the base on the kept rows (ReST-EM);
    False: it goes on training the current model's adapter on them (cheaper per iteration)."""
    max_rows: int = 1000
    replay: str = ""
    """Rows (a dataset JSONL, e.g. the start model's training set) of which ``replay_rows``,
    drawn afresh each iteration, are trained on beside the kept rows, so the tasks the loop does
    not sample keep their trees (each iteration's ``train.jsonl`` marks them ``replay``)."""
    replay_rows: int = 200
    search_generations: int = 0
    """The teacher for tasks the samples do not solve: a task with no kept row that succeeds on
    every seed (this iteration's or earlier) gets a simulator-guided search
    (:mod:`trainers.datasets.search`) started from its sampled trees, this many generations, on
    ``seeds``; a tree it finds is kept when it also succeeds on ``min_success`` of four fresh
    training seeds; 0: no search."""
    simplify: bool = False
    """Before the kept trees are merged, each is cut down to the smallest tree that succeeds on
    as many of ``seeds`` and scores within ``simplify_tolerance`` of it
    (:mod:`trainers.datasets.simplify`): the rows then teach the behaviour without the children
    that change nothing, and tasks that share a goal share its part of the tree."""
    simplify_tolerance: float = 0.02
    """How far below a kept tree's reward its simplification may score."""
    regularize: bool = False
    """Before an iteration trains, its rows (the kept trees' and the replay's) get trees shared
    across sibling tasks where the simulator says they do as well on ``seeds``
    (:mod:`trainers.datasets.regularize`, with ``simplify_tolerance``): tasks that differ only
    in an argument get one renamed tree, a task with one goal more gets the other's tree behind
    that goal's branch."""
    search_children: int = 16
    """mutants per searched task per generation"""
    search_initial: int = 64
    """grammar-sampled trees added to the samples as the search's first population"""
    epochs: float = 2.0
    batch_size: int = 4
    grad_accum: int = 1
    max_length: int = 1024
    loss_on: str = "tree"
    """Each iteration's SFT loss: ``tree`` (every tree token) or ``choices`` (the tokens where
    the grammar leaves a choice; :attr:`SFTConfig.loss_on`)."""

    specs_only: ClassVar[bool] = False
    """Whether ``tasks`` may name a benchmark's test tasks (as specs: never their prompts,
    never evaluation seeds); only :class:`AdaptConfig`."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_sampling(self)
        _at_least_one(self, "batch_size", "grad_accum", "max_length")
        _at_least_one(self, "iterations", "k", "sample_batch", "keep_per_prompt", "max_rows")
        counts = ("replay_rows", "search_generations", "trees_per_task", "row_prompts_per_style")
        for name in counts:
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        _at_least_one(self, "search_children", "search_initial", "prompts_per_style")
        _check_loss_on(self.loss_on)
        for name in ("threshold", "min_success", "best_margin", "simplify_tolerance"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")


@dataclass(frozen=True)
class AdaptConfig(RFTConfig):
    """Task-adaptive RFT (``minions train adapt``): the user gives task specs only (goal strings
    such as ``good:waste,scrap:storage``; no trees, no prompts). The loop writes its own prompts
    for them, samples ``k`` trees per prompt under the grammar, keeps the best distinct trees
    that succeed (the exact rule) on ``min_success`` of the training ``seeds``, trains the
    current model's adapter on them beside a replay of ``replay``'s rows, and repeats.

    The specs may be a benchmark suite's test tasks (that is what adapting to a new task means);
    their hand-written prompts and the evaluation seeds stay out of reach, so the suite's test
    prompts still measure the adapted model on instructions it never read."""

    model: str = "default"
    iterations: int = 3
    min_success: float = 0.75
    keep_per_prompt: int = 2
    restart_from_base: bool = False
    epochs: float = 1.0
    shots: tuple[int, ...] = (0,)
    seeds: tuple[int, ...] = (0, 1, 2, 3)
    best_margin: float = 0.1
    trees_per_task: int = 2
    search_generations: int = 20
    simplify: bool = True

    specs_only: ClassVar[bool] = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.tasks:
            raise ConfigError("adapt needs task specs (--tasks 'good:waste,scrap:storage;...')")
        if self.prompts or self.data:
            raise ConfigError(
                "adapt takes task specs only: it writes its own prompts (no --prompts, no --data; "
                "--replay gives rows to keep training on)"
            )


GRPO_LOSSES = ("dapo", "grpo", "dr_grpo", "bnpo")
GRPO_SCALES = ("group", "batch", "none")


@dataclass(frozen=True)
class GRPOConfig(TrainerConfig):
    """GRPO (trl's ``GRPOTrainer``) with the simulator as the reward, sampling under the grammar."""

    prompts: str = ""
    """JSONL of training prompts (``prompt``, ``task``, optional ``style``); default: as
    ``minions train rft`` writes them (the same split into training and dev prompts)."""
    data: str = ""
    """A dataset whose prompts are the training prompts (used when ``prompts`` is empty)."""
    tasks: tuple[str, ...] = ()
    prompts_per_style: int = 2
    """Prompts written per task and style when neither ``prompts`` nor ``data`` gives them (as
    ``minions train rft`` writes them)."""
    num_generations: int = 8
    """G: completions per prompt (the group whose rewards are normalised)."""
    prompts_per_step: int = 1
    """Prompts per optimizer step (each its G completions, one generation batch)."""
    max_steps: int = 40
    time_budget: float = 0.0
    """Seconds of training after which it stops at the next step (0: no limit), so it can be
    compared with ``rft`` at equal wall-clock."""
    constrained: bool = True
    """Generate under the grammar (forced tokens carry no loss); false: free decoding, an
    invalid tree's reward is 0."""
    temperature: float = 1.0
    top_p: float = 0.95
    max_tokens: int = 320
    steps: int = 1000
    """Simulation steps per reward."""
    seeds: tuple[int, ...] = (0, 1)
    beta: float = 0.0
    """KL coefficient against the start policy (0: no reference model, trl's default)."""
    epsilon: float = 0.2
    loss_type: str = "dapo"
    scale_rewards: str = "group"
    save_steps: int = 5
    logging_steps: int = 1
    optim: OptimSettings = field(
        default_factory=lambda: OptimSettings(learning_rate=1e-4, warmup_ratio=0.0)
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_sampling(self)
        _at_least_one(self, "num_generations", "prompts_per_step", "max_steps", "max_tokens")
        _at_least_one(self, "prompts_per_style")
        if self.num_generations < 2:
            raise ConfigError("num_generations must be >= 2 (GRPO compares a prompt's samples)")
        if self.time_budget < 0:
            raise ConfigError(f"time_budget must be >= 0 seconds, got {self.time_budget}")
        if self.loss_type not in GRPO_LOSSES:
            raise ConfigError(
                f"loss_type must be one of {', '.join(GRPO_LOSSES)}, got {self.loss_type!r}"
            )
        if self.scale_rewards not in GRPO_SCALES:
            raise ConfigError(
                f"scale_rewards must be one of {', '.join(GRPO_SCALES)}, got {self.scale_rewards!r}"
            )


def _at_least_one(cfg: TrainerConfig, *names: str) -> None:
    for name in names:
        if getattr(cfg, name) < 1:
            raise ConfigError(f"{name} must be >= 1, got {getattr(cfg, name)}")


def _check_sampling(cfg: RFTConfig | GRPOConfig) -> None:
    """The simulation seeds and training tasks of a loop that samples (RFT, GRPO)."""
    from .datasets import tasks as T

    if not cfg.seeds:
        raise ConfigError("seeds must name at least one simulation seed")
    T.check_seeds(cfg.seeds, what="seeds")
    if cfg.tasks and not getattr(cfg, "specs_only", False):
        T.refuse_test(list(cfg.tasks), cfg.env)
    for name in cfg.tasks:
        T.get_task(name, cfg.env)  # a spec that does not parse is an error now, not after sampling


# ----- flat keys: TOML and the command line ---------------------------------------------------

C = TypeVar("C", bound=TrainerConfig)


@dataclass(frozen=True)
class Key:
    """One flat setting of a config: ``group`` (None: a field of the config itself) ``.attr``."""

    name: str
    group: str | None
    attr: str
    hint: Any
    default: Any


def _default(f: dataclasses.Field[Any]) -> Any:
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default


def keys(cls: type[TrainerConfig]) -> dict[str, Key]:
    """``cls``'s flat keys in field order, a group's fields where the group stands."""
    out: dict[str, Key] = {}
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        hint = hints[f.name]
        if hint in GROUPS:
            group_default, group_hints = _default(f), typing.get_type_hints(hint)
            for g in fields(hint):
                name = g.metadata.get("key", g.name)
                out[name] = Key(
                    name, f.name, g.name, group_hints[g.name], getattr(group_default, g.name)
                )
        else:
            out[f.name] = Key(f.name, None, f.name, hint, _default(f))
    return out


def _coerce(key: Key, value: Any) -> Any:
    hint = key.hint
    try:
        if typing.get_origin(hint) is tuple:
            (item,) = {a for a in typing.get_args(hint) if a is not Ellipsis}
            if isinstance(value, str):  # "a,b"; "a;b" where an item has commas (a composition)
                sep = ";" if ";" in value else ","
                value = [v.strip() for v in value.split(sep) if v.strip()]
            if not isinstance(value, Sequence):
                raise TypeError
            return tuple(item(v) if not isinstance(v, item) else v for v in value)
        if hint is bool:
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
                return value.lower() in ("true", "1")
            raise TypeError
        if hint is float and isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, hint) and not (hint is int and isinstance(value, bool)):
            return value
        if isinstance(value, str) and hint in (int, float):
            return hint(value)
        raise TypeError
    except (TypeError, ValueError):
        raise ConfigError(
            f"config key {key.name!r}: expected {getattr(hint, '__name__', hint)}, got {value!r}"
        ) from None


def make_config(cls: type[C], values: Mapping[str, Any], *, source: str = "config") -> C:
    """``cls`` from flat keys (types coerced; a group's keys fill that group over ``cls``'s
    default for it); unknown keys are a :class:`ConfigError`."""
    table = keys(cls)
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise ConfigError(f"{source}: unknown keys {unknown}; allowed: {', '.join(table)}")
    own: dict[str, Any] = {}
    grouped: dict[str, dict[str, Any]] = {}
    for name, value in values.items():
        key = table[name]
        target = own if key.group is None else grouped.setdefault(key.group, {})
        target[key.attr] = _coerce(key, value)
    by_name = {f.name: f for f in fields(cls)}
    for group, given in grouped.items():
        own[group] = replace(_default(by_name[group]), **given)
    return cls(**own)


def flat(cfg: TrainerConfig) -> dict[str, Any]:
    """Every flat key of ``cfg`` with its value."""
    return {
        name: getattr(cfg if k.group is None else getattr(cfg, k.group), k.attr)
        for name, k in keys(type(cfg)).items()
    }


def load_toml(path: str | Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(f"cannot read config file {str(path)!r}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path}: {exc}") from None


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstrings written under ``cls``'s fields (and its bases', the nearest class winning),
    whitespace folded: what ``--help`` says of each flag."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        try:
            tree = ast.parse(inspect.getsource(klass).strip())
        except (OSError, TypeError, SyntaxError):  # a builtin, or source not shipped
            continue
        node = tree.body[0] if tree.body else None
        body = node.body if isinstance(node, ast.ClassDef) else []
        for field_node, doc in itertools.pairwise(body):
            if (
                isinstance(field_node, ast.AnnAssign)
                and isinstance(field_node.target, ast.Name)
                and isinstance(doc, ast.Expr)
                and isinstance(doc.value, ast.Constant)
                and isinstance(doc.value.value, str)
            ):
                out[field_node.target.id] = " ".join(doc.value.value.split())
    return out


def _help(doc: str, shown: Any) -> str:
    plain = re.sub(r":\w+:`~?([^`]+)`", r"\1", doc).replace("``", "")  # reST roles, literals
    first = re.split(r"(?<=[a-z0-9)])\.\s+(?=[A-Z])", plain)[0].rstrip(".")  # first sentence
    return f"{first} (default: {shown})" if first else f"(default: {shown})"


def add_config_args(
    parser: argparse.ArgumentParser, cls: type[TrainerConfig], *, skip: Sequence[str] = ()
) -> None:
    """One ``--flag`` per flat key (default: not given, so the TOML file or the field wins),
    its help the field's docstring's first sentence."""
    hints = typing.get_type_hints(cls)
    for key in keys(cls).values():
        if key.name in skip:
            continue
        flag = "--" + key.name.replace("_", "-")
        default = key.default
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        if key.hint is bool:
            metavar = "BOOL"
        elif typing.get_origin(key.hint) is tuple:
            metavar = "A,B"
        elif key.hint is int:
            metavar = "N"
        elif key.hint is float:
            metavar = "X"
        else:
            metavar = key.name.split("_")[-1].upper()
        owner: type = cls if key.group is None else hints[key.group]
        doc = field_docs(owner).get(key.attr, "").replace("%", "%%")
        parser.add_argument(
            flag, dest=key.name, default=None, metavar=metavar, help=_help(doc, shown)
        )


def config_from_args(cls: type[C], args: argparse.Namespace, **fixed: Any) -> C:
    """The TOML file of ``args.config`` (if any), then every flag given, then ``fixed``."""
    values: dict[str, Any] = load_toml(args.config) if getattr(args, "config", None) else {}
    for name in keys(cls):
        given = getattr(args, name, None)
        if given is not None:
            values[name] = given
    values.update({k: v for k, v in fixed.items() if v is not None})
    return make_config(cls, values, source=getattr(args, "config", None) or "command line")


def to_dict(cfg: TrainerConfig) -> dict[str, Any]:
    """The config's flat keys as TOML-able data (tuples become lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in flat(cfg).items()}


def dump_toml(cfg: TrainerConfig) -> str:
    """A flat TOML file (each group's keys under a comment) that :func:`load_toml` +
    :func:`make_config` read back to ``cfg``."""
    table = keys(type(cfg))
    values = to_dict(cfg)
    lines = [f"{n} = {json.dumps(v)}" for n, v in values.items() if table[n].group is None]
    for f in fields(cfg):
        if table_group := [n for n, k in table.items() if k.group == f.name]:
            lines += ["", f"# {f.name}: {type(getattr(cfg, f.name)).__name__}"]
            lines += [f"{n} = {json.dumps(values[n])}" for n in table_group]
    return "\n".join(lines) + "\n"
