"""Trainer configs: groups composed into each trainer's config, flat keys (TOML and flags), the
flat files written before the groups load, round trips, clear errors, RFT's explicit SFT."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from minions.core.errors import ConfigError
from trainers.config import (
    TARGET_MODULES,
    EvalSettings,
    GRPOConfig,
    LoraSettings,
    OptimSettings,
    RFTConfig,
    SFTConfig,
    TrainerConfig,
    config_from_args,
    dump_toml,
    flat,
    keys,
    load_toml,
    make_config,
)

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = (SFTConfig, RFTConfig, GRPOConfig)
SHIPPED = sorted(
    [*ROOT.glob("minions/data/adapters/*/config.toml"), *ROOT.glob("docs/training/**/*.toml")]
)
"""Flat config files in the repository, written before the groups existed."""


def _class_of(values: dict[str, Any]) -> type[TrainerConfig]:
    if "num_generations" in values:
        return GRPOConfig
    return RFTConfig if "iterations" in values or "k" in values else SFTConfig


def _same(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


# ----- structure ---------------------------------------------------------------------------------


def test_every_trainer_config_is_composed_of_the_shared_groups() -> None:
    for cls in CONFIGS:
        cfg = cls()
        assert isinstance(cfg, TrainerConfig)
        assert (type(cfg.lora), type(cfg.optim), type(cfg.dev)) == (
            LoraSettings,
            OptimSettings,
            EvalSettings,
        )
        assert cfg.lora == LoraSettings() and cfg.dev == EvalSettings()
        group_keys = [k.name for k in keys(cls).values() if k.group is not None]
        assert group_keys == [
            *("lora_r", "lora_alpha", "lora_dropout", "target_modules", "qlora"),
            *("learning_rate", "warmup_ratio", "weight_decay"),
            *("dev_trees", "dev_steps", "dev_seeds"),
        ]
    assert SFTConfig().optim == RFTConfig().optim == OptimSettings()
    # GRPO keeps its own defaults: a smaller learning rate, no warmup, frequent saves and logs
    grpo = GRPOConfig()
    assert grpo.optim == OptimSettings(learning_rate=1e-4, warmup_ratio=0.0)
    assert (grpo.max_steps, grpo.save_steps, grpo.logging_steps) == (40, 5, 1)
    assert LoraSettings().target_modules == TARGET_MODULES


def test_flat_keys_fill_a_group_over_the_configs_default_for_it() -> None:
    cfg = make_config(GRPOConfig, {"learning_rate": "3e-4", "lora_r": 4, "dev_seeds": "0,1"})
    assert cfg.optim == OptimSettings(learning_rate=3e-4, warmup_ratio=0.0)  # GRPO's warmup
    assert cfg.lora == LoraSettings(r=4) and cfg.dev == EvalSettings(seeds=(0, 1))
    assert flat(cfg)["learning_rate"] == 3e-4 and flat(cfg)["lora_r"] == 4


# ----- old flat files, round trips ---------------------------------------------------------------


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_flat_config_files_in_the_repository_load(path: Path) -> None:
    values = load_toml(path)
    cls = _class_of(values)
    # an RFT run's task list from before the held-out test tasks is refused by the leakage rule
    # (tests/test_leakage.py), not by the format this test is about
    values.pop("tasks", None)
    cfg = make_config(cls, values, source=str(path))
    got = flat(cfg)
    assert {k: _same(v) for k, v in values.items()} == {k: got[k] for k in values}


def test_the_shipped_adapters_config_is_its_groups() -> None:
    path = ROOT / "minions/data/adapters/foraging-smollm2/config.toml"
    cfg = make_config(SFTConfig, load_toml(path))
    assert cfg.lora == LoraSettings(r=8, alpha=16, dropout=0.0, target_modules=TARGET_MODULES)
    assert cfg.optim == OptimSettings(learning_rate=1e-3, warmup_ratio=0.05, weight_decay=0.0)
    assert cfg.dev == EvalSettings(trees=12, steps=1000, seeds=(0, 1))
    assert (cfg.epochs, cfg.shots, cfg.save_steps) == (1.0, (0,), 20)


def _changed(cls: type[TrainerConfig]) -> TrainerConfig:
    """A config of ``cls`` with every group and some fields of its own off their defaults."""
    values: dict[str, Any] = {
        "output_dir": "out",
        "shots": [0, 2],
        "lora_r": 4,
        "lora_alpha": 8,
        "lora_dropout": 0.05,
        "target_modules": ["q_proj", "v_proj"],
        "qlora": True,
        "learning_rate": 5e-4,
        "warmup_ratio": 0.1,
        "weight_decay": 0.01,
        "dev_trees": 3,
        "dev_steps": 200,
        "dev_seeds": [1, 2],
        "seed": 7,
    }
    own = {
        SFTConfig: {"data": "d.jsonl", "epochs": 1.5, "dev_fraction": 0.2},
        RFTConfig: {"tasks": ["find"], "k": 4, "restart_from_base": False},
        GRPOConfig: {"num_generations": 4, "loss_type": "grpo", "constrained": False},
    }[cls]
    return make_config(cls, {**values, **own})


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_a_saved_config_loads_back(cls: type[TrainerConfig], tmp_path: Path) -> None:
    for cfg in (cls(), _changed(cls)):
        path = tmp_path / "config.toml"
        path.write_text(dump_toml(cfg))
        values = load_toml(path)
        assert set(values) == set(keys(cls))  # flat: every key, no tables
        assert make_config(cls, values) == cfg
    text = dump_toml(_changed(cls))
    assert "# lora: LoraSettings\nlora_r = 4\n" in text
    assert not any(line.startswith("[") for line in text.splitlines())  # no tables: flat keys


def test_flags_override_the_file_and_name_the_same_keys(tmp_path: Path) -> None:
    """Every key of the shipped adapter's file is also a ``minions train sft`` flag; flags win."""
    from minions.cli import build_parser

    shipped = ROOT / "minions/data/adapters/foraging-smollm2/config.toml"
    values = load_toml(shipped)
    argv = ["train", "sft"]
    for key, value in values.items():
        text = ",".join(map(str, value)) if isinstance(value, list) else str(value)
        argv += [f"--{key.replace('_', '-')}", text.lower() if isinstance(value, bool) else text]
    args = build_parser("train").parse_args(argv)
    from_flags = config_from_args(SFTConfig, args, data=args.data, output_dir=args.output_dir)
    assert from_flags == make_config(SFTConfig, values)
    args = build_parser("train").parse_args(
        ["train", "sft", "--config", str(shipped), "--lora-r", "16", "--learning-rate", "2e-4"]
    )
    cfg = config_from_args(SFTConfig, args, data=args.data, output_dir=args.output_dir)
    assert cfg.lora.r == 16 and cfg.optim.learning_rate == 2e-4
    assert cfg.lora.alpha == 16 and cfg.dev.trees == 12 and cfg.epochs == 1.0  # the file's


# ----- errors ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("cls", "values", "message"),
    [
        (SFTConfig, {"lora_rank": 8}, r"unknown keys \['lora_rank'\]; allowed: .*lora_r"),
        (SFTConfig, {"lora": {"r": 8}}, r"unknown keys \['lora'\]"),
        (GRPOConfig, {"epochs": 2}, r"unknown keys \['epochs'\]"),
        (SFTConfig, {"lora_r": "eight"}, "config key 'lora_r': expected int, got 'eight'"),
        (RFTConfig, {"learning_rate": "fast"}, "config key 'learning_rate': expected float"),
        (GRPOConfig, {"dev_seeds": "a,b"}, "config key 'dev_seeds'"),
        (SFTConfig, {"lora_r": 0}, "lora_r must be >= 1, got 0"),
        (RFTConfig, {"lora_alpha": 0}, "lora_alpha must be >= 1"),
        (GRPOConfig, {"lora_dropout": 1.5}, r"lora_dropout must be in \[0, 1\)"),
        (SFTConfig, {"target_modules": []}, "target_modules must name at least one module"),
        (GRPOConfig, {"learning_rate": 0}, "learning_rate must be positive, got 0"),
        (RFTConfig, {"dev_trees": -1}, "dev_trees must be >= 0"),
        (SFTConfig, {"dev_steps": 0}, "dev_steps must be >= 1"),
        (SFTConfig, {"batch_size": 0}, "batch_size must be >= 1"),
        (RFTConfig, {"seeds": []}, "seeds must name at least one simulation seed"),
    ],
)
def test_a_bad_key_or_value_is_a_clear_error(
    cls: type[TrainerConfig], values: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        make_config(cls, values)


# ----- RFT's SFT ---------------------------------------------------------------------------------


def test_rfts_sft_config_is_built_field_by_field() -> None:
    from trainers.rft import sft_config

    cfg = make_config(
        RFTConfig,
        {
            "prompt_format": "chat",
            "shots": [1],
            "seed": 3,
            "epochs": 1.0,
            "max_steps": 9,
            "batch_size": 2,
            "grad_accum": 3,
            "max_length": 512,
            "save_steps": 4,
            "save_total_limit": 1,
            "logging_steps": 2,
            "threads": 2,
            "device": "cpu",
            "lora_r": 4,
            "lora_alpha": 32,
            "lora_dropout": 0.1,
            "target_modules": ["q_proj"],
            "learning_rate": 3e-4,
            "warmup_ratio": 0.0,
            "weight_decay": 0.1,
            "dev_trees": 9,
            "dev_steps": 1000,
            "data": "seed-rows.jsonl",
            "env": "Zones-v0",
            "loss_on": "choices",
        },
    )
    sft = sft_config(cfg, Path("run/iter-1/model"), "smollm2-135m", "run/iter-0/model")
    assert sft.lora == cfg.lora and sft.optim == cfg.optim
    assert (sft.output_dir, sft.model, sft.init_adapter) == (
        "run/iter-1/model",
        "smollm2-135m",
        "run/iter-0/model",
    )
    # the loop gives the rows and evaluates on its own dev prompts
    assert sft.data == "" and sft.dev_fraction == 0.0 and sft.dev.trees == 0
    # every other setting the two configs share is passed on: a field added to both and
    # forgotten in sft_config fails here
    ours, theirs = flat(cfg), flat(sft)
    dev = {name for name, key in keys(RFTConfig).items() if key.group == "dev"}
    passed = set(ours) & set(theirs) - {"output_dir", "model", "data"} - dev
    assert len(passed) == 23  # env and loss_on among them: each iteration trains as the loop does
    assert {k: theirs[k] for k in passed} == {k: ours[k] for k in passed}
