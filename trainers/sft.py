"""Supervised LoRA fine-tuning: peft adapter + trl's ``SFTTrainer``, loss on the tree only.

``train_sft(config)`` writes into ``config.output_dir``:

* ``adapter_config.json`` + ``adapter_model.safetensors`` (peft) and ``adapter.gguf`` (the same
  adapter for llama.cpp over the shipped quantised base), ``minions.json`` (base model, prompt
  format, version) — so ``--model DIR`` works with both backends;
* ``checkpoints/checkpoint-N`` (``resume=True`` continues from the last after a kill);
* ``config.toml`` (the run's config), ``history.json`` + ``loss.png`` (the loss curve),
  ``dev.json`` (validity and simulator score of trees the trained model writes for dev prompts).

The base weights of an embedded model are its GGUF file dequantised into transformers, so the
adapter is trained on exactly the weights llama.cpp runs. CPU trains in float32 (trl's configs
default to bf16, which this CPU lacks); a GPU trains in bf16, optionally over a 4-bit base
(QLoRA through bitsandbytes).

Under ``accelerate launch`` (or ``torchrun``) each process trains on its share of every batch
(``batch_size`` rows per process, data-parallel); the first process converts the base first,
and only it writes files and prints (:func:`main_process`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

import minions
from minions.core.errors import ConfigError, MissingDependency
from minions.generation.backends.lora import GGUF_ARCHS, GGUF_FILE, AdapterInfo, export_peft_dir
from minions.generation.goals import LIBRARY_FILE

from .config import LoraSettings, SFTConfig, TrainerConfig, dump_toml
from .data import Row, RowEncoder, check_not_evaluation, read_rows, split_dev


@dataclass(frozen=True)
class SFTResult:
    output_dir: Path
    rows: int
    tokens: int
    """Tokens per epoch (prompt + completion)."""
    train_seconds: float
    tokens_per_second: float
    steps: int
    first_loss: float | None
    last_loss: float | None
    dev: dict[str, Any] | None


def _import_train() -> tuple[Any, Any, Any, Any]:
    try:
        import datasets
        import peft
        import torch
        import trl
    except ImportError as exc:
        raise MissingDependency(getattr(exc, "name", None) or "peft, trl", "train") from exc
    return torch, peft, trl, datasets


def main_process() -> bool:
    """Whether this process writes the run's files and prints: always, except in a
    distributed run (``accelerate launch``, ``torchrun``), where only rank 0 does."""
    import torch.distributed as dist

    return not (dist.is_available() and dist.is_initialized()) or dist.get_rank() == 0


def resolve_device(device: str) -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device cuda asked for, but torch sees no GPU")
    return device


def load_base(cfg: TrainerConfig, device: str) -> tuple[Any, Any]:
    """Tokenizer and base model for training (float32 on CPU, bf16 on a GPU, 4-bit for QLoRA)."""
    import torch

    from minions.generation.backends.hf import load_pretrained
    from minions.generation.models import resolve_model

    ref = resolve_model(cfg.model)
    if ref.adapter is not None:
        raise ConfigError(
            f"--model {cfg.model!r} is a trained adapter; train from its base ({ref.base_name})"
        )
    if cfg.lora.qlora:
        if device != "cuda":
            raise ConfigError("qlora needs a GPU (bitsandbytes 4-bit); use device cuda")
        return _load_qlora(ref)  # pragma: no cover - GPU only
    dtype = torch.float32 if device == "cpu" else torch.bfloat16
    tok, lm = load_pretrained(ref, dtype=dtype)
    lm.to(device)
    return tok, lm


def _load_qlora(ref: Any) -> tuple[Any, Any]:  # pragma: no cover - GPU only
    import torch
    import transformers

    from minions.generation.backends.hf import load_pretrained

    try:
        import bitsandbytes  # noqa: F401
    except ImportError as exc:
        raise MissingDependency("bitsandbytes", "train") from exc
    tok, lm = load_pretrained(ref, dtype=torch.bfloat16)  # dequantised GGUF or a directory
    path = Path(getattr(lm, "name_or_path", "") or ref.path)
    quant = transformers.BitsAndBytesConfig(  # type: ignore[no-untyped-call]
        load_in_4bit=True,
        bnb_4bit_quant_type="nf4",
        bnb_4bit_compute_dtype=torch.bfloat16,
        bnb_4bit_use_double_quant=True,
    )
    lm = transformers.AutoModelForCausalLM.from_pretrained(
        path,
        quantization_config=quant,
        dtype=torch.bfloat16,
        device_map={"": torch.cuda.current_device()},  # this process's GPU under a launcher
    )
    import peft

    return tok, peft.prepare_model_for_kbit_training(lm)  # type: ignore[no-untyped-call]


def _heads(lm: Any) -> list[int]:
    config = lm.config
    n_head = int(config.num_attention_heads)
    return [n_head, int(getattr(config, "num_key_value_heads", None) or n_head)]


def save_adapter(model: Any, out: Path, cfg: TrainerConfig, base_model: Any, **extra: Any) -> Path:
    """peft files + minions.json + adapter.gguf into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(str(out))
    AdapterInfo(
        base=cfg.model,
        prompt_format=cfg.prompt_format,
        version=minions.__version__,
        extra={
            "heads": _heads(base_model),
            "arch": GGUF_ARCHS.get(str(base_model.config.model_type)),
            "lora_r": cfg.lora.r,
            "lora_alpha": cfg.lora.alpha,
            "shots": list(cfg.shots),
            "sampling": {"repetition_penalty": 1.0},
            **extra,
        },
    ).save(out)
    if GGUF_ARCHS.get(str(base_model.config.model_type)):  # else: transformers backend only
        export_peft_dir(out, out / GGUF_FILE)
    return out


def adapter_from_checkpoint(checkpoint: str | Path, out: str | Path, cfg: TrainerConfig) -> Path:
    """A trained model directory from a checkpoint of a run (e.g. one stopped early)."""
    import shutil

    from minions.generation.models import resolve_model

    checkpoint, out = Path(checkpoint), Path(out)
    for name in ("adapter_config.json", "adapter_model.safetensors"):
        if not (checkpoint / name).is_file():
            raise ConfigError(f"{checkpoint} has no {name} (not a LoRA checkpoint)")
    out.mkdir(parents=True, exist_ok=True)
    for name in ("adapter_config.json", "adapter_model.safetensors"):
        shutil.copyfile(checkpoint / name, out / name)
    ref = resolve_model(cfg.model)
    from transformers import AutoConfig

    from minions.generation.backends.hf import _converted_dir

    source = _converted_dir(Path(ref.path)) if ref.kind == "gguf" else Path(ref.path)
    config = AutoConfig.from_pretrained(source, local_files_only=True)
    state = json.loads((checkpoint / "trainer_state.json").read_text())
    AdapterInfo(
        base=cfg.model,
        prompt_format=cfg.prompt_format,
        version=minions.__version__,
        extra={
            "heads": _heads(type("M", (), {"config": config})()),
            "arch": GGUF_ARCHS.get(str(config.model_type)),
            "lora_r": cfg.lora.r,
            "lora_alpha": cfg.lora.alpha,
            "shots": list(cfg.shots),
            "sampling": {"repetition_penalty": 1.0},
            "checkpoint": checkpoint.name,
            "global_step": state.get("global_step"),
        },
    ).save(out)
    if GGUF_ARCHS.get(str(config.model_type)):
        export_peft_dir(out, out / GGUF_FILE)
    history = state.get("log_history", [])
    (out / "history.json").write_text(json.dumps({"log": history}, indent=2))
    plot_loss(history, out / "loss.png", title=f"SFT {cfg.model} ({checkpoint.name})")
    return out


def _last_checkpoint(path: Path) -> str | None:
    """The newest checkpoint written whole (a kill during a save leaves one without its state)."""
    points = sorted(
        (
            p
            for p in path.glob("checkpoint-*")
            if p.name.split("-")[-1].isdigit() and (p / "trainer_state.json").is_file()
        ),
        key=lambda p: int(p.name.split("-")[-1]),
    )
    return str(points[-1]) if points else None


def train_sft(
    cfg: SFTConfig,
    *,
    rows: Sequence[Row] | None = None,
    dev_rows: Sequence[Row] | None = None,
    resume: bool = False,
    evaluate: bool = True,
    progress: bool = True,
    specs: Sequence[str] = (),
) -> SFTResult:
    """Fine-tune ``cfg.model`` with LoRA on ``rows`` (default: ``cfg.data``); see the module doc.

    Rows of a benchmark's test task are refused unless the task is among ``specs`` (the
    task-adaptive loop's own rows for the specs it was given); its test prompts always are."""
    if not cfg.output_dir:
        raise ConfigError("an output directory is needed (-o DIR)")
    torch, _peft, trl, datasets = _import_train()
    import transformers

    out = Path(cfg.output_dir)
    if rows is None:
        if not cfg.data:
            raise ConfigError("no training data: give --data FILE")
        rows = read_rows(cfg.data)
    if dev_rows is None:
        if cfg.dev_data:
            dev_rows = read_rows(cfg.dev_data)
            train_rows = list(rows)
        else:
            train_rows, dev_rows = split_dev(rows, cfg.dev_fraction, cfg.seed)
    else:
        train_rows = list(rows)
    check_not_evaluation([*train_rows, *dev_rows], specs=specs, env=cfg.env)
    if not train_rows:
        raise ConfigError("no training rows left after the dev split")
    start: Path | None = None
    if cfg.init_adapter:
        start, cfg = trained_adapter(cfg.init_adapter, cfg)
    out.mkdir(parents=True, exist_ok=True)

    device = resolve_device(cfg.device)
    if device == "cpu":
        torch.set_num_threads(cfg.threads)
    # made first: under a launcher it joins the process group and picks this process's GPU
    args = trl.SFTConfig(
        **trainer_args(cfg, out, device, progress),
        num_train_epochs=cfg.epochs,
        max_steps=cfg.max_steps,
        per_device_train_batch_size=cfg.batch_size,
        gradient_accumulation_steps=cfg.grad_accum,
        lr_scheduler_type="cosine",
        completion_only_loss=True,
        max_length=cfg.max_length,
        train_sampling_strategy="group_by_length",
        save_only_model=False,
    )
    main = main_process()
    if main:
        (out / "config.toml").write_text(dump_toml(cfg))
    transformers.set_seed(cfg.seed)
    with args.main_process_first(local=True, desc="load the base"):  # one GGUF conversion
        tok, base = load_base(cfg, device)
    from .datasets.tasks import agent_of

    encoder = RowEncoder(
        tok, prompt_format=cfg.prompt_format, agent=agent_of(cfg.env), loss_on=cfg.loss_on
    )
    encoded = encoder.encode_all(train_rows, cfg.shots, cfg.seed)
    too_long = sum(len(e["input_ids"]) > cfg.max_length for e in encoded)
    if too_long:
        raise ConfigError(f"{too_long} rows are longer than max_length={cfg.max_length} tokens")
    tokens = sum(len(e["input_ids"]) for e in encoded)
    dataset = datasets.Dataset.from_list(encoded)

    model = adapter_model(base, cfg.lora, start)
    trainer = trl.SFTTrainer(model=model, args=args, train_dataset=dataset, processing_class=tok)
    checkpoint = _last_checkpoint(out / "checkpoints") if resume else None
    if resume and checkpoint is None and progress and main:
        print(f"no checkpoint under {out / 'checkpoints'}: starting from the beginning")
    started = time.perf_counter()
    trainer.train(resume_from_checkpoint=checkpoint)
    seconds = time.perf_counter() - started
    history = [dict(h) for h in trainer.state.log_history]
    steps = int(trainer.state.global_step)
    done_epochs = float(trainer.state.epoch or 0.0)
    start_epoch = _checkpoint_epoch(checkpoint)
    trained_tokens = tokens * max(0.0, done_epochs - start_epoch)
    rate = trained_tokens / seconds if seconds > 0 else 0.0
    losses = [float(h["loss"]) for h in history if "loss" in h]
    result = SFTResult(
        output_dir=out,
        rows=len(train_rows),
        tokens=tokens,
        train_seconds=seconds,
        tokens_per_second=rate,
        steps=steps,
        first_loss=losses[0] if losses else None,
        last_loss=losses[-1] if losses else None,
        dev=None,
    )
    if not main:  # the model is the same in every process: rank 0 writes it
        return result
    save_adapter(
        model,
        out,
        cfg,
        base,
        rows=len(train_rows),
        tokens_per_epoch=tokens,
        train_tokens_per_second=round(rate, 1),
    )
    (out / "history.json").write_text(
        json.dumps(
            {
                "log": history,
                "rows": len(train_rows),
                "dev_rows": len(dev_rows),
                "tokens_per_epoch": tokens,
                "train_seconds": round(seconds, 2),
                "tokens_per_second": round(rate, 2),
                "device": device,
                "threads": cfg.threads,
                "processes": int(args.world_size),
            },
            indent=2,
        )
    )
    plot_loss(history, out / "loss.png", title=f"SFT {cfg.model}: {len(train_rows)} rows")
    dev = None
    if evaluate and dev_rows and cfg.dev.trees > 0:
        from .evaluate import evaluate_rows

        dev = evaluate_rows(
            str(out),
            dev_rows[: cfg.dev.trees],
            shots=cfg.shots,
            steps=cfg.dev.steps,
            seeds=cfg.dev.seeds,
            progress=progress,
            env=cfg.env,
        )
        (out / "dev.json").write_text(json.dumps(dev, indent=2))
    return replace(result, dev=dev)


def adapter_model(base: Any, lora: LoraSettings, start: Path | None = None) -> Any:
    """A trainable peft model over ``base``: the LoRA weights of the trained directory
    ``start``, or a fresh adapter with ``lora``'s rank, alpha, dropout and target modules."""
    if start is not None:
        from minions.generation.backends.hf import lora_model

        return lora_model(base, start, trainable=True)
    import peft

    config = peft.LoraConfig(
        r=lora.r,
        lora_alpha=lora.alpha,
        lora_dropout=lora.dropout,
        target_modules=list(lora.target_modules),
        task_type="CAUSAL_LM",
        bias="none",
    )
    return peft.get_peft_model(base, config)


def trainer_args(cfg: TrainerConfig, out: Path, device: str, progress: bool) -> dict[str, Any]:
    """The arguments trl's SFT and GRPO configs share: checkpoints under ``out``, optimiser,
    logging and saving from ``cfg``, seeded, fp32 on CPU and bf16 on a GPU, no reporting."""
    gpu = device != "cpu"
    return {
        "output_dir": str(out / "checkpoints"),
        "learning_rate": cfg.optim.learning_rate,
        "warmup_steps": cfg.optim.warmup_ratio,  # below 1: a share of the steps
        "weight_decay": cfg.optim.weight_decay,
        "logging_steps": cfg.logging_steps,
        "save_strategy": "steps",
        "save_steps": cfg.save_steps,
        "save_total_limit": cfg.save_total_limit,
        "seed": cfg.seed,
        "data_seed": cfg.seed,
        "bf16": gpu,
        "fp16": False,
        "use_cpu": not gpu,
        "report_to": "none",
        "dataloader_num_workers": 0,
        "ddp_find_unused_parameters": False,  # every LoRA weight is used (launcher runs only)
        "disable_tqdm": not progress,
    }


C = TypeVar("C", bound=TrainerConfig)


def trained_adapter(name: str, cfg: C) -> tuple[Path, C]:
    """The peft directory of the trained model ``name``, and ``cfg`` (a training config whose
    ``model`` is the base) with that adapter's rank, alpha and target modules; an adapter of
    another base is a ConfigError."""
    from minions.generation.models import resolve_model

    model = cfg.model
    ref = resolve_model(name)
    if ref.adapter is None:
        raise ConfigError(f"{name!r} is not a trained model")
    directory = Path(ref.adapter)
    if (directory / LIBRARY_FILE).is_file():
        raise ConfigError(
            f"{name!r} is a goals-first model (it names goals; its trees are {LIBRARY_FILE}'s): "
            "it cannot be trained on as a tree writer; `minions train goals` builds a new one"
        )
    config_file = directory / "adapter_config.json"
    if not config_file.is_file():
        raise ConfigError(f"{name!r}: {config_file} is missing")
    if ref.base_name != model and resolve_model(model).path != ref.path:
        raise ConfigError(f"{name!r} was trained on {ref.base_name!r}, not on {model!r}")
    peft_cfg = json.loads(config_file.read_text(encoding="utf-8"))
    modules = peft_cfg.get("target_modules") or cfg.lora.target_modules
    lora = replace(
        cfg.lora,
        r=int(peft_cfg.get("r", cfg.lora.r)),
        alpha=int(peft_cfg.get("lora_alpha", cfg.lora.alpha)),
        target_modules=tuple(sorted(modules)),
    )
    return directory, replace(cfg, lora=lora)


def checkpoint_state(checkpoint: str | None) -> dict[str, Any]:
    """A checkpoint's ``trainer_state.json`` (empty for none or an unreadable one)."""
    if checkpoint is None:
        return {}
    try:
        state = json.loads((Path(checkpoint) / "trainer_state.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return state if isinstance(state, dict) else {}


def _checkpoint_epoch(checkpoint: str | None) -> float:
    try:
        return float(checkpoint_state(checkpoint).get("epoch") or 0.0)
    except (TypeError, ValueError):
        return 0.0


def plot_loss(history: Sequence[dict[str, Any]], out: Path, *, title: str = "") -> Path | None:
    """The training loss per step as a PNG (matplotlib, headless); None without points."""
    points = [(h["step"], h["loss"]) for h in history if "loss" in h and "step" in h]
    if not points:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=110)
    ax.plot([p[0] for p in points], [p[1] for p in points], marker="o", markersize=3)
    ax.set_xlabel("step")
    ax.set_ylabel("training loss (tree tokens)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
