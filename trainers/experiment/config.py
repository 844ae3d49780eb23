"""What an experiment runs: the prompt file, the models and conditions, the grid settings.

Everything here is checked before any model is loaded or any tree generated, so a bad prompt
file, an unknown model or condition, or an impossible setting fails at once with a message that
says what was found and what is allowed.

A model entry is ``NAME`` or ``NAME@CONDITION``: ``NAME`` is any name ``--model`` takes
(``smollm2-135m``, ``default``, ``gemma3-270m``, a ``.gguf`` file, a transformers directory,
``hf:owner/name``) or an OpenAI-compatible server ``http://host:port/v1`` with an optional
served model name after ``#`` (``http://127.0.0.1:8080/v1#gemma-3-12b``). An entry without
``@CONDITION`` runs under every condition of ``conditions``; one with it runs only there.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from minions import ConfigError
from minions.generation.backends import DecodingParams
from minions.generation.generate import GENERATION_PARAMS
from minions.generation.prompts import MAX_SHOTS, STYLES

CONDITIONS: dict[str, dict[str, Any]] = {
    "constrained": {"constrain": True},
    "unconstrained": {"constrain": False},
}
"""Condition name → :class:`minions.TreeGenerator` options. ``constrained``: the grammar compiled
from the agent's primitives is enforced while decoding (ours). ``unconstrained``: the paper's
baseline, free generation, the first ``<BehaviorTree>`` extracted and validated afterwards."""

DEFAULT_TEMPERATURE = 0.7
"""Sampling temperature when ``trials > 1`` and none is given (one greedy trial otherwise)."""


@dataclass(frozen=True)
class TaskPrompts:
    """One task of a prompt file: its success metrics (the paper's rule) and a prompt per style."""

    name: str
    success: tuple[str, ...]
    prompts: Mapping[str, str]


@dataclass(frozen=True)
class PromptFile:
    """A prompt file: ``{"tasks": {NAME: {"success": [metric...], "prompts": {style: text}}}}``."""

    path: str
    tasks: Mapping[str, TaskPrompts]

    @classmethod
    def load(cls, path: str | Path | None = None) -> PromptFile:
        """Read and check a prompt file (default: the paper's nine prompts)."""
        if path is None:
            ref = resources.files("minions") / "data" / "paper_prompts.json"
            text, where = ref.read_text(encoding="utf-8"), "paper_prompts.json (shipped)"
        else:
            where = str(path)
            try:
                text = Path(path).read_text(encoding="utf-8")
            except OSError as exc:
                raise ConfigError(f"cannot read prompt file {where!r}: {exc}") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(
                f"prompt file {where!r} is not JSON: line {exc.lineno}, column {exc.colno}: "
                f"{exc.msg}"
            ) from None
        return cls(where, _parse_tasks(data, where))


def _parse_tasks(data: Any, where: str) -> dict[str, TaskPrompts]:
    shape = (
        '{"tasks": {"find": {"success": ["good_parts_picked_up"], '
        '"prompts": {"layman": "...", "technical": "...", "spoonfed": "..."}}}}'
    )
    if not isinstance(data, dict) or not isinstance(data.get("tasks"), dict) or not data["tasks"]:
        raise ConfigError(f"prompt file {where!r} needs a non-empty 'tasks' object, like {shape}")
    tasks: dict[str, TaskPrompts] = {}
    for name, entry in data["tasks"].items():
        at = f"prompt file {where!r}, task {name!r}"
        if not isinstance(entry, dict):
            raise ConfigError(f"{at}: expected an object with 'success' and 'prompts'")
        unknown = set(entry) - {"success", "prompts", "description"}
        if unknown:
            raise ConfigError(
                f"{at}: unknown keys {sorted(unknown)}; allowed: success, prompts, description"
            )
        success = entry.get("success")
        if (
            not isinstance(success, list)
            or not success
            or not all(isinstance(m, str) and m for m in success)
        ):
            raise ConfigError(f"{at}: 'success' must be a non-empty list of metric names")
        prompts = entry.get("prompts")
        if not isinstance(prompts, dict) or not prompts:
            raise ConfigError(f"{at}: 'prompts' must map styles ({', '.join(STYLES)}) to text")
        for style, text in prompts.items():
            if style not in STYLES:
                raise ConfigError(f"{at}: unknown style {style!r}; styles: {', '.join(STYLES)}")
            if not isinstance(text, str) or not text.strip():
                raise ConfigError(f"{at}: the {style} prompt must be non-empty text")
        tasks[str(name)] = TaskPrompts(str(name), tuple(success), dict(prompts))
    return tasks


@dataclass(frozen=True)
class ModelSpec:
    """One model of the grid: the name as given, how to load it, the conditions it runs under."""

    name: str
    backend: str
    model: str
    base_url: str | None = None
    conditions: tuple[str, ...] = ()

    @classmethod
    def parse(
        cls,
        entry: str,
        conditions: Sequence[str],
        backend: str | None = None,
        env: str | None = None,
    ) -> ModelSpec:
        """``NAME[@CONDITION]`` or a server URL; ``default`` in an ``env`` that ships its own
        model stands for that model (as ``minions generate --env`` does), under its name."""
        entry = entry.strip()
        if not entry:
            raise ConfigError("an empty model name in --models")
        conds = tuple(conditions)
        head, sep, tail = entry.rpartition("@")
        if sep and tail in CONDITIONS:
            entry, conds = head, (tail,)
        elif sep and not entry.startswith(("http://", "https://")):
            raise ConfigError(
                f"unknown condition {tail!r} in model entry {entry!r}; "
                f"conditions: {', '.join(CONDITIONS)}"
            )
        if entry.startswith(("http://", "https://")):
            url, _, served = entry.partition("#")
            return cls(entry, "openai", served or "default", url, conds)
        from minions.generation.backends import backend_name
        from minions.generation.models import resolve_model

        model = entry
        if entry == "default" and env is not None:
            from minions.generation.models import env_default

            own = env_default(env)
            model = str(own) if own is not None else entry
        ref = resolve_model(model)  # ConfigError for a name it does not know
        local = "hf" if ref.kind in ("hf_dir", "hub") else "llama"
        name = backend_name(backend) if backend else local
        return cls(entry, name, model, None, conds)

    def check_installed(self) -> None:
        """Fail now, not after an hour of other models, when this backend cannot load."""
        import importlib.util

        from minions import MissingDependency

        needed = {"llama": ("llama_cpp", "llama"), "hf": ("transformers", "hf")}
        need = needed.get(self.backend)
        if need and importlib.util.find_spec(need[0]) is None:
            raise MissingDependency(need[0].replace("_", "-"), need[1])
        if self.backend == "openai" and importlib.util.find_spec("httpx") is None:
            raise MissingDependency("httpx", "server")
        if self.backend == "llama":
            self._check_files()

    def _check_files(self) -> None:
        """A broken GGUF (the model, or the adapter over it) fails the plan, before any trial
        of an earlier model runs (reads headers only; writes nothing)."""
        from minions.generation.gguf_check import check_llama_files
        from minions.generation.models import resolve_model

        ref = resolve_model(self.model)
        if ref.kind != "gguf":
            return
        adapter = Path(ref.adapter) / "adapter.gguf" if ref.adapter else None
        check_llama_files(ref.path, adapter if adapter is not None and adapter.exists() else None)

    def fingerprint(self) -> str:
        """What identifies this model's weights: a changed file is a new model, not a done cell.

        Content, not names or times: the size and first/last MiB of the model file (or of
        every file of a model directory), and of every file of the adapter over it, so a
        retrained adapter or a rebuilt GGUF reruns and a reinstall of the same file does not.
        """
        if self.backend == "openai":
            return f"{self.base_url}#{self.model}"
        import hashlib

        from minions.generation.models import resolve_model

        ref = resolve_model(self.model)
        path = Path(ref.path)
        adapter = getattr(ref, "adapter", None)
        if path.is_file() and not adapter:
            return f"{path.name}:{_content_id(path)}"
        parts = _stats(path) if path.exists() else [ref.path]
        if adapter:
            parts += ["adapter", *_stats(Path(adapter))]
        digest = hashlib.sha1("|".join(parts).encode()).hexdigest()[:16]
        return f"{path.name}{'+adapter' if adapter else ''}:{digest}"


def _content_id(path: Path, chunk: int = 1 << 20) -> str:
    """Size and a hash of the first and last MiB: the same weights in any install."""
    import hashlib

    size = path.stat().st_size
    digest = hashlib.sha1(str(size).encode())
    with path.open("rb") as f:
        digest.update(f.read(chunk))
        f.seek(max(0, size - chunk))
        digest.update(f.read(chunk))
    return f"{size}:{digest.hexdigest()[:16]}"


def _stats(path: Path) -> list[str]:
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    return [f"{p.relative_to(path.parent)}:{_content_id(p)}" for p in files[:200]]


def _split(values: str | Sequence[str]) -> list[str]:
    """A list option: split on ';' when the text has one (compositions hold commas), else ','."""
    if isinstance(values, str):
        items = values.split(";") if ";" in values else values.split(",")
    else:
        items = list(values)
    return [v.strip() for v in items if v.strip()]


@dataclass(frozen=True)
class ExperimentConfig:
    """The whole grid: shots × styles × tasks × models × conditions, trials and seeds per cell."""

    out: Path
    models: tuple[str, ...] = ("smollm2-135m",)
    conditions: tuple[str, ...] = ("constrained", "unconstrained")
    prompts: str | None = None
    tasks: tuple[str, ...] | None = None
    shots: tuple[int, ...] = (0, 1, 2)
    styles: tuple[str, ...] = STYLES
    trials: int = 1
    seeds: int = 3
    steps: int = 1000
    env: str = "Foraging-v1"
    agent: str = "sim.robot:RobotAgent"
    grammar: str | None = None
    backend: str | None = None
    temperature: float | None = None
    top_p: float = 1.0
    top_k: int = 0
    max_tokens: int = 384
    repetition_penalty: float | None = None
    """None: each model's own (1.0 for a trained adapter, whose trees repeat conditions on
    purpose; 1.3 otherwise)."""
    prompt_format: str | None = None
    """None: each model's own (compact for a trained adapter, chat otherwise)."""
    sample_seed: int = 0
    workers: int | None = None
    executor: str = "process"
    """where the simulations run: ``process`` (a local pool of ``workers``), ``serial`` or
    ``ray`` (the cluster at ``RAY_ADDRESS``, else a local one); the results are the same, so
    it is no setting a resumed run must share"""
    progress: bool = True
    suite: str | None = None
    """A benchmark suite (``foraging-v1``): its tasks of ``split`` with their hand-written
    prompts replace the prompt file; ``registers`` picks prompt registers (None: all)."""
    split: str = "test"
    registers: tuple[str, ...] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        for name in ("models", "conditions", "styles"):
            object.__setattr__(self, name, tuple(_split(getattr(self, name))))
        if self.tasks is not None:
            object.__setattr__(self, "tasks", tuple(_split(self.tasks)))
        if not self.models:
            raise ConfigError("no models given")
        if not self.conditions:
            raise ConfigError("no conditions given")
        bad = [c for c in self.conditions if c not in CONDITIONS]
        if bad:
            raise ConfigError(f"unknown conditions {bad}; conditions: {', '.join(CONDITIONS)}")
        bad = [s for s in self.styles if s not in STYLES]
        if bad or not self.styles:
            raise ConfigError(f"unknown styles {bad or '(none)'}; styles: {', '.join(STYLES)}")
        shots = tuple(int(s) for s in self.shots)
        if not shots or any(not 0 <= s <= MAX_SHOTS for s in shots):
            raise ConfigError(f"shots must be between 0 and {MAX_SHOTS}, got {list(shots)}")
        object.__setattr__(self, "shots", tuple(dict.fromkeys(shots)))
        for name, low in (("trials", 1), ("seeds", 1), ("steps", 1), ("max_tokens", 1)):
            value = getattr(self, name)
            if not isinstance(value, int) or value < low:
                raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
        if self.temperature is not None and not (
            self.temperature >= 0 and math.isfinite(self.temperature)
        ):
            raise ConfigError(f"temperature must be >= 0, got {self.temperature}")
        if self.prompt_format not in (None, "chat", "modular", "compact"):
            raise ConfigError(
                f"prompt format must be chat, modular or compact, got {self.prompt_format!r}"
            )
        self.params(0)  # DecodingParams checks the rest
        from sim.batch import check_executor

        check_executor(self.executor)
        if self.registers is not None:
            object.__setattr__(self, "registers", tuple(_split(self.registers)))
        if self.suite is not None:
            from sim.suites import SPLITS, get_suite

            if self.prompts is not None:
                raise ConfigError("--suite brings its own prompts; drop --prompts")
            if self.split not in SPLITS:
                raise ConfigError(f"unknown split {self.split!r}; splits: {', '.join(SPLITS)}")
            suite = get_suite(self.suite)
            if self.env != suite.env:
                raise ConfigError(f"suite {suite.name} is for {suite.env}, not {self.env}")
            from trainers.datasets.templates import STYLES as TEMPLATE_STYLES

            # the train split has no hand-written prompts: the templates phrase it, one prompt
            # per template style (trainers.experiment.runner.train_split_prompts)
            known = set(suite.registers) if self.split == "test" else set(TEMPLATE_STYLES)
            bad = [r for r in self.registers or () if r not in known]
            if bad:
                raise ConfigError(
                    f"unknown registers {bad}; suite {suite.name}'s {self.split} split has "
                    f"{', '.join(sorted(known))}"
                )

    @property
    def seed_list(self) -> tuple[int, ...]:
        """The simulation seeds of every trial (the same for all: common random numbers), from
        the evaluation range (10^6 up) that no dataset or trainer may use."""
        from sim.suites import EVAL_SEED_START, get_suite

        if self.suite is not None:
            return get_suite(self.suite).seeds(self.seeds)
        return tuple(range(EVAL_SEED_START, EVAL_SEED_START + self.seeds))

    def params(self, trial: int, model_penalty: float | None = None) -> DecodingParams:
        """The decoding policy of one trial: greedy for one trial, sampled and seeded for more
        (``model_penalty``: the model's own repetition penalty, used unless one is set)."""
        temperature = self.temperature
        if temperature is None:
            temperature = 0.0 if self.trials == 1 else DEFAULT_TEMPERATURE
        return DecodingParams(
            temperature=temperature,
            top_p=self.top_p,
            top_k=self.top_k,
            seed=self.sample_seed + trial,
            max_tokens=self.max_tokens,
            repetition_penalty=self.repetition_penalty
            if self.repetition_penalty is not None
            else (
                model_penalty if model_penalty is not None else GENERATION_PARAMS.repetition_penalty
            ),
        )

    def settings(self) -> dict[str, Any]:
        """The settings every row of one run directory shares (checked on resume)."""
        p = self.params(0)
        settings: dict[str, Any] = {
            "seeds": list(self.seed_list),
            "steps": self.steps,
            "env": self.env,
            "agent": self.agent,
            "grammar": self.grammar,
            "temperature": p.temperature,
            "top_p": p.top_p,
            "top_k": p.top_k,
            "max_tokens": p.max_tokens,
            "sample_seed": self.sample_seed,
        }
        # None: each model's own (a trained adapter decodes with its own), recorded per row
        if self.repetition_penalty is not None:
            settings["repetition_penalty"] = self.repetition_penalty
        if self.prompt_format is not None:
            settings["prompt_format"] = self.prompt_format
        if self.suite is not None:
            settings["suite"] = self.suite
            settings["split"] = self.split
        return settings
