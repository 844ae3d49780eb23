"""Training configs: one frozen dataclass per command that is also its command line and a TOML file.

Every field of :class:`SFTConfig` / :class:`RFTConfig` / :class:`GRPOConfig` is a ``--flag`` of
``minions train sft`` / ``rft`` / ``grpo`` (underscores become dashes) and a key of the
``--config`` TOML file. The file is read first, the flags given on the command line override
it; unknown keys, wrong types and bad values are :class:`~minions.core.errors.ConfigError`
naming the key and the allowed ones.
"""

from __future__ import annotations

import argparse
import dataclasses
import tomllib
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, TypeVar

from minions.core.errors import ConfigError

C = TypeVar("C")

DEVICES = ("auto", "cpu", "cuda")


@dataclass(frozen=True)
class SFTConfig:
    """Supervised LoRA fine-tuning on a dataset of (task, tree) rows."""

    data: str = ""
    """JSONL dataset (issue 9 rows: at least ``prompt``, ``tree``; ``style`` optional)."""
    output_dir: str = ""
    model: str = "smollm2-135m"
    """Base model: an embedded name (its GGUF dequantised into transformers), a transformers
    directory, or hf:owner/name."""
    init_adapter: str = ""
    """A trained model (``default`` or a trained directory) of the same base whose LoRA weights
    start this run (its rank, alpha and target modules are used); empty: a fresh adapter."""
    prompt_format: str = "compact"
    shots: tuple[int, ...] = (0, 1, 2)
    """Row ``i`` is trained with ``shots[i % len(shots)]`` examples in its prompt."""
    dev_data: str = ""
    """Dev rows (default: ``dev_fraction`` of ``data``, split by task text)."""
    dev_fraction: float = 0.1
    dev_trees: int = 12
    """Dev prompts whose generated trees are simulated at the end (validity, score)."""
    dev_steps: int = 500
    dev_seeds: tuple[int, ...] = (0,)
    epochs: float = 2.0
    max_steps: int = -1
    batch_size: int = 4
    grad_accum: int = 1
    learning_rate: float = 1e-3
    warmup_ratio: float = 0.05
    weight_decay: float = 0.0
    lora_r: int = 8
    lora_alpha: int = 16
    lora_dropout: float = 0.0
    target_modules: tuple[str, ...] = (
        "q_proj",
        "k_proj",
        "v_proj",
        "o_proj",
        "gate_proj",
        "up_proj",
        "down_proj",
    )
    max_length: int = 1024
    seed: int = 0
    save_steps: int = 25
    save_total_limit: int = 2
    logging_steps: int = 5
    threads: int = 1
    """CPU threads for torch (one thread was faster than two on 2 busy cores)."""
    device: str = "auto"
    """auto: cuda when present (bf16), else cpu (fp32)."""
    qlora: bool = False
    """GPU only: the base in 4-bit through bitsandbytes (QLoRA, as the paper did)."""

    def __post_init__(self) -> None:
        _check_common(self)
        if not 0.0 <= self.dev_fraction < 1.0:
            raise ConfigError(f"dev_fraction must be in [0, 1), got {self.dev_fraction}")
        if self.epochs <= 0 and self.max_steps <= 0:
            raise ConfigError("epochs or max_steps must be positive")


@dataclass(frozen=True)
class RFTConfig:
    """Rejection-sampling fine-tuning: sample under the grammar, simulate, keep the best, SFT."""

    output_dir: str = ""
    model: str = "smollm2-135m"
    """The model sampled from first: a base model (trained from each iteration), or a trained
    model (``default``, a trained directory: the loop goes on from its SFT; its base is
    trained)."""
    prompts: str = ""
    """JSONL of training prompts (``prompt``, ``task``, optional ``style``); default: the
    prompts of ``data``, else prompts written from the tasks' descriptions."""
    data: str = ""
    """Seed rows trained on before the first iteration's sampling (optional)."""
    tasks: tuple[str, ...] = ()
    """Task names to train on (default: every registered task; the paper's nine evaluation
    prompts are never among the prompts)."""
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
    restart_from_base: bool = True
    """True: each iteration trains a fresh adapter from the base on the kept rows (ReST-EM);
    False: it goes on training the current model's adapter on them (cheaper per iteration)."""
    prompt_format: str = "compact"
    shots: tuple[int, ...] = (0, 1, 2)
    epochs: float = 2.0
    max_steps: int = -1
    batch_size: int = 4
    grad_accum: int = 1
    learning_rate: float = 1e-3
    warmup_ratio: float = 0.05
    weight_decay: float = 0.0
    lora_r: int = 8
    lora_alpha: int = 16
    lora_dropout: float = 0.0
    target_modules: tuple[str, ...] = SFTConfig.target_modules
    max_length: int = 1024
    max_rows: int = 1000
    seed: int = 0
    save_steps: int = 25
    save_total_limit: int = 2
    logging_steps: int = 5
    threads: int = 1
    device: str = "auto"
    qlora: bool = False
    dev_trees: int = 12
    dev_steps: int = 500
    dev_seeds: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        _check_common(self)
        for name in ("iterations", "k", "sample_batch", "keep_per_prompt", "max_rows"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("threshold", "min_success"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")


GRPO_LOSSES = ("dapo", "grpo", "dr_grpo", "bnpo")
GRPO_SCALES = ("group", "batch", "none")


@dataclass(frozen=True)
class GRPOConfig:
    """GRPO (trl's ``GRPOTrainer``) with the simulator as the reward, sampling under the grammar."""

    output_dir: str = ""
    model: str = "smollm2-135m"
    """The policy it starts from: a base model (a fresh LoRA adapter) or a trained model
    (``default``, a trained directory: its adapter is trained on)."""
    prompts: str = ""
    """JSONL of training prompts (``prompt``, ``task``, optional ``style``); default: as
    ``minions train rft`` writes them (the same split into training and dev prompts)."""
    data: str = ""
    """A dataset whose prompts are the training prompts (used when ``prompts`` is empty)."""
    tasks: tuple[str, ...] = ()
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
    prompt_format: str = "compact"
    """Used for a base model; a trained model is prompted in its own format."""
    shots: tuple[int, ...] = (0, 1, 2)
    learning_rate: float = 1e-4
    warmup_ratio: float = 0.0
    weight_decay: float = 0.0
    lora_r: int = 8
    lora_alpha: int = 16
    lora_dropout: float = 0.0
    target_modules: tuple[str, ...] = SFTConfig.target_modules
    seed: int = 0
    save_steps: int = 5
    save_total_limit: int = 2
    logging_steps: int = 1
    threads: int = 1
    device: str = "auto"
    qlora: bool = False
    dev_trees: int = 12
    dev_steps: int = 500
    dev_seeds: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        _check_common(self)
        for name in ("num_generations", "prompts_per_step", "max_steps", "max_tokens"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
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
        if not self.seeds:
            raise ConfigError("seeds must name at least one simulation seed")


def _check_common(cfg: Any) -> None:
    from minions.generation.prompts import FORMATS, MAX_SHOTS

    from .datasets import tasks as T

    for name in ("seeds", "dev_seeds"):
        if hasattr(cfg, name):
            T.check_seeds(getattr(cfg, name), what=name)
    if getattr(cfg, "tasks", ()):
        T.refuse_test(list(cfg.tasks))

    if cfg.prompt_format not in FORMATS:
        raise ConfigError(
            f"prompt_format must be one of {', '.join(FORMATS)}, got {cfg.prompt_format!r}"
        )
    if not cfg.shots or any(not 0 <= s <= MAX_SHOTS for s in cfg.shots):
        raise ConfigError(f"shots must be a non-empty list of 0..{MAX_SHOTS}, got {cfg.shots}")
    if cfg.device not in DEVICES:
        raise ConfigError(f"device must be one of {', '.join(DEVICES)}, got {cfg.device!r}")
    for name in ("batch_size", "grad_accum", "lora_r", "lora_alpha", "max_length", "threads"):
        if getattr(cfg, name, 1) < 1:
            raise ConfigError(f"{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.learning_rate <= 0:
        raise ConfigError(f"learning_rate must be positive, got {cfg.learning_rate}")
    if not cfg.target_modules:
        raise ConfigError("target_modules must name at least one module")


# ----- TOML and the command line --------------------------------------------------------------


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(cls: type, key: str, value: Any) -> Any:
    hint = _hints(cls)[key]
    origin = typing.get_origin(hint)
    try:
        if origin is tuple:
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
            f"config key {key!r}: expected {getattr(hint, '__name__', hint)}, got {value!r}"
        ) from None


def make_config(cls: type[C], values: Mapping[str, Any], *, source: str = "config") -> C:
    """``cls(**values)`` with types coerced; unknown keys are a :class:`ConfigError`."""
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ConfigError(f"{source}: unknown keys {unknown}; allowed: {', '.join(names)}")
    return cls(**{k: _coerce(cls, k, v) for k, v in values.items()})


def load_toml(path: str | Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(f"cannot read config file {str(path)!r}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path}: {exc}") from None


def add_config_args(
    parser: argparse.ArgumentParser, cls: type, *, skip: Sequence[str] = ()
) -> None:
    """One ``--flag`` per field (default: not given, so the TOML file or the field wins)."""
    for f in fields(cls):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        hint = _hints(cls)[f.name]
        default = f.default if f.default is not dataclasses.MISSING else None
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        help_text = f"(default: {shown})"
        if hint is bool:
            parser.add_argument(
                flag,
                dest=f.name,
                default=None,
                metavar="BOOL",
                help=help_text,
            )
        else:
            metavar = "A,B" if typing.get_origin(hint) is tuple else f.name.split("_")[-1].upper()
            parser.add_argument(flag, dest=f.name, default=None, metavar=metavar, help=help_text)


def config_from_args(cls: type[C], args: argparse.Namespace, **fixed: Any) -> C:
    """The TOML file of ``args.config`` (if any), then every flag given, then ``fixed``."""
    values: dict[str, Any] = load_toml(args.config) if getattr(args, "config", None) else {}
    for f in fields(cls):  # type: ignore[arg-type]
        given = getattr(args, f.name, None)
        if given is not None:
            values[f.name] = given
    values.update({k: v for k, v in fixed.items() if v is not None})
    return make_config(cls, values, source=getattr(args, "config", None) or "command line")


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as TOML-able data (tuples become lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(cfg).items()}


def dump_toml(cfg: Any) -> str:
    """A TOML file that :func:`load_toml` + :func:`make_config` read back to ``cfg``."""
    import json

    lines = []
    for key, value in to_dict(cfg).items():
        lines.append(f"{key} = {json.dumps(value)}")
    return "\n".join(lines) + "\n"
